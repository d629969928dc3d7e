//! Image unsharp masking: sharpens the luma of the lit image (RTIViewer's image USM,
//! docs/peer-viewers.md §3.5, with the BT.601 luma 0.299/0.587/0.114).

use std::sync::Arc;

use ptm_core::ReflectanceMap;

use super::highpass::{Combine, Sharpened, usm_params};
use super::shared::ambient_param;
use crate::{Effect, EffectError, EffectInfo, Locality, Params, Prepared};

/// Y' = Y + g·(Y − blur(Y)) on the lit colour's luma; the change is added to R, G and B alike
/// (the inverse YUV transform gives every channel the luma with weight 1).
pub struct ImageUsm {
    info: EffectInfo,
}

impl ImageUsm {
    pub(crate) fn new() -> Self {
        let mut params = vec![ambient_param()];
        params.extend(usm_params(4.0, 2));
        Self {
            info: EffectInfo {
                name: "image-usm".into(),
                label: "Image unsharp masking".into(),
                description: "Sharpens the luma of the lit image: Y + g·(Y − blur(Y)), colour kept.".into(),
                params,
                follows_light: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for ImageUsm {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        // RTIViewer: radius 2, five passes.
        Ok(Sharpened::prepare(map, params, Combine::Luma, 5))
    }
}
