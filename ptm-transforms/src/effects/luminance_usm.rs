//! Luminance unsharp masking: sharpens the PTM luminance L before it modulates the colour
//! (RTIViewer's luminance USM, LRGB only, docs/peer-viewers.md §3.5).

use std::sync::Arc;

use ptm_core::{Basis, Layout, ReflectanceMap};

use super::highpass::{Combine, Sharpened, usm_params};
use super::shared::ambient_param;
use crate::{Effect, EffectError, EffectInfo, Locality, Params, Prepared};

/// L' = L + g·(L − blur(L)), out = colour · L' / 255.
pub struct LuminanceUsm {
    info: EffectInfo,
}

impl LuminanceUsm {
    pub(crate) fn new() -> Self {
        let mut params = vec![ambient_param()];
        params.extend(usm_params(4.0, 2));
        Self {
            info: EffectInfo {
                name: "luminance-usm".into(),
                label: "Luminance unsharp masking".into(),
                description: "Sharpens the luminance of an LRGB map, L + g·(L − blur(L)), then applies the colour."
                    .into(),
                params,
                follows_light: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for LuminanceUsm {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn supports(&self, _basis: Basis, layout: Layout) -> Result<(), String> {
        match layout {
            Layout::Lrgb | Layout::Lum => Ok(()),
            Layout::Rgb => {
                Err("an RGB map has no separate luminance; use image-usm (luma) or coefficient-usm instead".into())
            }
        }
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        // RTIViewer: radius 2, five passes.
        Ok(Sharpened::prepare(map, params, Combine::PerChannel, 5))
    }
}
