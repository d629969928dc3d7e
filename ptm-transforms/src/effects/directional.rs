//! Directional light: the default relighting (docs/formats.md §2.2).

use std::ops::Range;
use std::sync::Arc;

use ptm_core::{ColorLayout, ReflectanceMap};

use super::shared::{ambient_param, lit_weights, to_byte};
use crate::{Effect, EffectError, EffectInfo, Frame, Locality, Params, Prepared};

/// A light infinitely far away: the basis weights are the same for every pixel.
pub struct Directional {
    info: EffectInfo,
}

impl Directional {
    pub(crate) fn new() -> Self {
        Self {
            info: EffectInfo {
                name: "directional".into(),
                label: "Directional light".into(),
                description:
                    "Relights the surface with a distant light: LRGB colour × luminance, RGB per channel, LUM grey."
                        .into(),
                params: vec![ambient_param()],
                follows_light: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for Directional {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        Ok(Box::new(PreparedDirectional { map: Arc::clone(map), params: params.clone() }))
    }
}

struct PreparedDirectional {
    map: Arc<ReflectanceMap>,
    params: Params,
}

impl Prepared for PreparedDirectional {
    fn render(&self, frame: &Frame, rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let map = &*self.map;
        let region = frame.region;
        let weights = lit_weights(map, frame.light, &self.params);
        let terms = map.basis().term_count();
        let out_width = region.output_width() as usize;
        let mut bytes = [0u8; ptm_core::MAX_TERMS];
        for (row_out, j) in out.chunks_exact_mut(out_width * 4).zip(rows) {
            let y = region.source_row(j);
            for (i, px) in row_out.chunks_exact_mut(4).enumerate() {
                let idx = map.index(region.source_column(i as u32), y);
                let mut channel = |c: usize| {
                    for (k, b) in bytes[..terms].iter_mut().enumerate() {
                        *b = map.plane(c, k)[idx];
                    }
                    weights.evaluate(bytes[..terms].iter().copied())
                };
                let rgb = match map.layout() {
                    ColorLayout::Rgb => [channel(0), channel(1), channel(2)],
                    ColorLayout::Lum => [channel(0); 3],
                    ColorLayout::Lrgb => {
                        let l = channel(0) / 255.0;
                        let a = map.albedo();
                        [f32::from(a[0][idx]) * l, f32::from(a[1][idx]) * l, f32::from(a[2][idx]) * l]
                    }
                };
                px.copy_from_slice(&[to_byte(rgb[0]), to_byte(rgb[1]), to_byte(rgb[2]), 255]);
            }
        }
        Ok(())
    }
}
