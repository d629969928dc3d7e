//! Coefficient unsharp masking: sharpens every coefficient plane, then relights (RTIViewer's
//! coefficient USM, `coeffenhanc.cpp`, docs/peer-viewers.md §3.5).

use std::sync::Arc;

use ptm_core::{Basis, Layout, ReflectanceMap};

use super::highpass::{Combine, Sharpened, usm_params};
use super::shared::ambient_param;
use crate::{Effect, EffectError, EffectInfo, Locality, Params, Prepared};

/// a_k' = a_k + g·(a_k − blur(a_k)) for every term and channel, evaluated under the light.
/// The sharpened coefficients are never stored: by linearity the frame adds g·Σ w_k d_k.
pub struct CoefficientUsm {
    info: EffectInfo,
}

impl CoefficientUsm {
    pub(crate) fn new() -> Self {
        let mut params = vec![ambient_param()];
        params.extend(usm_params(6.0, 1));
        Self {
            info: EffectInfo {
                name: "coefficient-usm".into(),
                label: "Coefficient unsharp masking".into(),
                description: "Sharpens every coefficient plane of a PTM, a + g·(a − blur(a)), then relights.".into(),
                params,
                follows_light: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for CoefficientUsm {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn supports(&self, basis: Basis, _layout: Layout) -> Result<(), String> {
        match basis {
            Basis::Ptm => Ok(()),
            _ => Err("coefficient unsharp masking is defined on the six PTM coefficient planes (RTIViewer's \
                 mode); for HSH maps use image-usm or normal-usm"
                .into()),
        }
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        // RTIViewer: radius 1, two passes.
        Ok(Sharpened::prepare(map, params, Combine::PerChannel, 2))
    }
}
