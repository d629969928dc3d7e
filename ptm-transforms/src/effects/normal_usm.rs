//! Normal unsharp masking: sharpens the recovered normals and shades with them (RTIViewer's
//! `normalenhanc.cpp`, docs/peer-viewers.md §3.5).

use std::ops::Range;
use std::sync::Arc;

use ptm_core::{FoldedWeights, NORMAL_ONE, ReflectanceMap};

use super::highpass::{GAIN, RADIUS, usm_params};
use super::shared::{ambient_param, lit_weights};
use crate::kernels::{CHUNK, PerPixel, Scratch, Span, SpanKernel, read_normals, render_spans};
use crate::{Effect, EffectError, EffectInfo, Frame, Locality, ParamDesc, Params, Prepared, blur};

const KD: &str = "kd";
const ENVIRONMENT: &str = "environment";

/// n_s = normalise(blur(n)), n_e = normalise(n + g·(n − n_s)) (precomputed), then per frame
/// d = (k_d · clamp(n_e·l, 0, 1) + env) / (k_d + env) multiplies the PTM lighting.
pub struct NormalUsm {
    info: EffectInfo,
}

impl NormalUsm {
    pub(crate) fn new() -> Self {
        let mut params = vec![ambient_param()];
        params.extend(usm_params(4.0, 2));
        params.push(ParamDesc::float(
            KD,
            "Diffuse",
            "k_d: weight of the shading by the sharpened normal.",
            0.5,
            1.5,
            0.01,
            1.0,
        ));
        params.push(ParamDesc::float(
            ENVIRONMENT,
            "Environment",
            "Light from all around that the sharpened shading does not change.",
            0.1,
            2.0,
            0.01,
            0.5,
        ));
        Self {
            info: EffectInfo {
                name: "normal-usm".into(),
                label: "Normal unsharp masking".into(),
                description: "Shades the PTM lighting with sharpened normals, n + g·(n − blur(n)).".into(),
                params,
                follows_light: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for NormalUsm {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let planes = map.normals().planes();
        let normal: [Vec<f32>; 3] = planes.map(|p| p.iter().map(|&v| f32::from(v) / NORMAL_ONE).collect());
        let smooth = normal.clone().map(|mut p| {
            blur::box_blur(&mut p, w, h, params.int(RADIUS).max(1) as usize, 5);
            p
        });
        let g = params.float(GAIN);
        let mut sharp = [vec![0i16; w * h], vec![0i16; w * h], vec![0i16; w * h]];
        for i in 0..w * h {
            let n = [normal[0][i], normal[1][i], normal[2][i]];
            let s = unit([smooth[0][i], smooth[1][i], smooth[2][i]]);
            let e = unit([0, 1, 2].map(|c| n[c] + g * (n[c] - s[c])));
            for c in 0..3 {
                sharp[c][i] = (e[c] * NORMAL_ONE).round() as i16;
            }
        }
        Ok(Box::new(PreparedNormalUsm { map: Arc::clone(map), params: params.clone(), sharp }))
    }
}

fn unit([x, y, z]: [f32; 3]) -> [f32; 3] {
    let len = (x * x + y * y + z * z).sqrt();
    if len > 1e-12 && len.is_finite() { [x / len, y / len, z / len] } else { [0.0, 0.0, 1.0] }
}

struct PreparedNormalUsm {
    map: Arc<ReflectanceMap>,
    params: Params,
    sharp: [Vec<i16>; 3],
}

impl Prepared for PreparedNormalUsm {
    fn render(&self, frame: &Frame, rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let map = &*self.map;
        let (kd, env) = (self.params.float(KD), self.params.float(ENVIRONMENT));
        let kernel = NormalUsmKernel {
            map,
            weights: lit_weights(map, frame.light, &self.params),
            kd,
            env,
            light: frame.light.direction(),
            planes: [&self.sharp[0][..], &self.sharp[1][..], &self.sharp[2][..]],
            scratch: Scratch::default(),
            gather: [[0; CHUNK]; 3],
            n: [[0.0; CHUNK]; 3],
            shade: [0.0; CHUNK],
        };
        render_spans(map.width(), &frame.region, rows, out, kernel);
        Ok(())
    }

    fn bytes_in_memory(&self) -> usize {
        self.sharp.iter().map(|p| p.len() * 2).sum()
    }
}

struct NormalUsmKernel<'a> {
    map: &'a ReflectanceMap,
    weights: [FoldedWeights; 3],
    kd: f32,
    env: f32,
    light: [f32; 3],
    planes: [&'a [i16]; 3],
    scratch: Scratch,
    gather: [[i16; CHUNK]; 3],
    n: [[f32; CHUNK]; 3],
    shade: [f32; CHUNK],
}

impl SpanKernel for NormalUsmKernel<'_> {
    #[inline(always)]
    fn span(&mut self, span: Span, px: &mut [u8]) {
        let map = self.map;
        let len = span.len;
        let (kd, env, l) = (self.kd, self.env, self.light);
        let norm = 1.0 / (kd + env);
        read_normals(self.planes, span, &mut self.gather, &mut self.n);
        let n = &self.n;
        for (i, s) in self.shade[..len].iter_mut().enumerate() {
            let d = (n[0][i] * l[0] + n[1][i] * l[1] + n[2][i] * l[2]).clamp(0.0, 1.0);
            *s = (kd * d + env) * norm;
        }
        if self.scratch.relight_lrgb(map, &self.weights, PerPixel::Shade(&self.shade[..len]), span, px) {
            return;
        }
        self.scratch.light(map, &self.weights, span);
        for ch in 0..map.layout().coefficient_channels() {
            for (v, s) in self.scratch.lit[ch][..len].iter_mut().zip(&self.shade[..len]) {
                *v *= s;
            }
        }
        self.scratch.store_lit(map, span, px);
    }
}
