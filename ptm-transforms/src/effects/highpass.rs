//! The machinery of the linear unsharp-masking modes (image, luminance and coefficient USM).
//!
//! Each of them adds g · (x − blur(x)) to something linear in the coefficients: the luminance
//! L = Σ a_k w_k, each coefficient a_k, or the luma Y of the lit colour. Because blurring and
//! lighting are both linear, x − blur(x) = Σ_k w_k (a_k − blur(a_k)) for the light's weights
//! w_k. So `prepare` blurs once per parameter change and keeps the high-pass planes
//! d_k = y_k − blur(y_k) (8 bits with a scale per row, two terms to a pixel so that the sum
//! runs as integer multiply-adds: `kernels::PairedPlanes`), and a frame costs one more weighted
//! sum per pixel: a light move never blurs. (RTIViewer blurs the lit image per frame instead.)

use std::ops::Range;
use std::sync::Arc;

use ptm_core::{FoldedWeights, Layout, ReflectanceMap, Weights};

use super::shared::light_weights;
use crate::kernels::{
    CHUNK, DetailMix, MAX_PAIRS, PairWeights, PairedPlanes, PerPixel, Scratch, Span, SpanKernel, pixels, render_spans,
    rgba, sum_pairs,
};
use crate::{EffectError, Frame, ParamDesc, Params, Prepared, blur};

/// The ITU-R BT.601 luma weights (0.114 for blue, not RTIViewer's 0.144 typo, docs/peer-viewers.md §3.5).
pub const LUMA: [f32; 3] = [0.299, 0.587, 0.114];

/// Name of the gain parameter of every USM mode.
pub const GAIN: &str = "gain";
/// Name of the blur-radius parameter of every USM mode.
pub const RADIUS: &str = "radius";

/// The gain and radius controls of an unsharp-masking mode.
pub fn usm_params(max_gain: f32, radius: i64) -> Vec<ParamDesc> {
    vec![
        ParamDesc::float(
            GAIN,
            "Gain",
            "g in x + g·(x − blur(x)): how much the detail is boosted.",
            0.01,
            max_gain,
            0.01,
            1.0,
        ),
        ParamDesc::int(
            RADIUS,
            "Radius",
            "Half the side of the box filter, in pixels (iterated, so close to a Gaussian).",
            1,
            10,
            radius,
        ),
    ]
}

/// What the high-pass planes hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// Each coefficient of each channel: the sharpened value is per channel.
    Coefficients,
    /// The luma's coefficients (one set): LRGB a_k · Y(colour) / 255, RGB Σ_c luma_c a_{c,k}, LUM a_k.
    Luma,
}

/// High-pass planes, one set per channel.
pub struct HighPass {
    channels: Vec<PairedPlanes>,
}

impl HighPass {
    /// Blurs and keeps y − blur(y) for every plane of `source`.
    pub fn build(map: &ReflectanceMap, source: Source, radius: usize, passes: usize) -> Self {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let terms = map.basis().term_count();
        let channels = match source {
            Source::Coefficients => map.layout().coefficient_channels(),
            Source::Luma => 1,
        };
        let luma_of_colour: Option<Vec<f32>> = (source == Source::Luma && map.layout() == Layout::Lrgb).then(|| {
            let a = map.albedo();
            (0..map.pixel_count())
                .map(|i| {
                    (LUMA[0] * f32::from(a[0][i]) + LUMA[1] * f32::from(a[1][i]) + LUMA[2] * f32::from(a[2][i])) / 255.0
                })
                .collect()
        });
        let mut out = Vec::with_capacity(channels);
        for ch in 0..channels {
            let mut planes = Vec::with_capacity(terms);
            for k in 0..terms {
                let q = map.quantisation();
                let affine = q.affine(ch, k);
                let mut values: Vec<f32> = match (source, map.layout()) {
                    (Source::Luma, Layout::Rgb) => (0..map.pixel_count())
                        .map(|i| (0..3).map(|c| LUMA[c] * q.affine(c, k).apply(map.plane(c, k)[i])).sum())
                        .collect(),
                    _ => map.plane(ch, k).iter().map(|&b| affine.apply(b)).collect(),
                };
                if let Some(y) = &luma_of_colour {
                    values.iter_mut().zip(y).for_each(|(v, y)| *v *= y);
                }
                let mut low = values.clone();
                blur::box_blur(&mut low, w, h, radius, passes);
                values.iter_mut().zip(&low).for_each(|(v, l)| *v -= l);
                planes.push(values);
            }
            out.push(PairedPlanes::quantise(&planes, w));
        }
        Self { channels: out }
    }
}

/// How the sharpened term enters the output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Combine {
    /// Every coefficient channel's value gets its own g·d_c (for LRGB: the luminance, then
    /// colour · L' / 255).
    PerChannel,
    /// The luma's g·d is added to every channel of the lit colour.
    Luma,
}

/// A linear USM mode bound to a map.
pub struct Sharpened {
    map: Arc<ReflectanceMap>,
    params: Params,
    highpass: HighPass,
    combine: Combine,
    gain: f32,
}

impl Sharpened {
    /// Builds the high-pass planes (the expensive part, once per parameter change).
    pub fn prepare(map: &Arc<ReflectanceMap>, params: &Params, combine: Combine, passes: usize) -> Box<dyn Prepared> {
        let source = if combine == Combine::Luma { Source::Luma } else { Source::Coefficients };
        let radius = params.int(RADIUS).max(1) as usize;
        Box::new(Self {
            map: Arc::clone(map),
            params: params.clone(),
            highpass: HighPass::build(map, source, radius, passes),
            combine,
            gain: params.float(GAIN),
        })
    }
}

impl Prepared for Sharpened {
    fn render(&self, frame: &Frame, rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let map = &*self.map;
        let weights = light_weights(map, frame.light, &self.params);
        let kernel = SharpenKernel {
            map,
            highpass: &self.highpass,
            combine: self.combine,
            gain: self.gain,
            weights: map.quantisation().fold_channels(&weights),
            light_weights: weights,
            row_weights: [None; 3],
            scratch: Scratch::default(),
            gather: [[[0; 2]; CHUNK]; MAX_PAIRS],
            detail: [[0.0; CHUNK]; 3],
            colour: [[0; CHUNK]; 3],
        };
        render_spans(map.width(), &frame.region, rows, out, kernel);
        Ok(())
    }

    fn bytes_in_memory(&self) -> usize {
        self.highpass.channels.iter().map(PairedPlanes::bytes_in_memory).sum()
    }
}

struct SharpenKernel<'a> {
    map: &'a ReflectanceMap,
    highpass: &'a HighPass,
    combine: Combine,
    gain: f32,
    weights: [FoldedWeights; 3],
    /// The basis weights (with ambient) per channel, for the high-pass planes.
    light_weights: [Weights; 3],
    /// Per channel, the high-pass planes' integer weights of the last row.
    row_weights: [Option<(u32, PairWeights)>; 3],
    scratch: Scratch,
    gather: [[[i8; 2]; CHUNK]; MAX_PAIRS],
    detail: [[f32; CHUNK]; 3],
    colour: [[u8; CHUNK]; 3],
}

impl SpanKernel for SharpenKernel<'_> {
    #[inline(always)]
    fn span(&mut self, span: Span, px: &mut [u8]) {
        let map = self.map;
        let n = span.len;
        let g = self.gain;
        let channels = self.highpass.channels.iter().zip(&mut self.detail).zip(&mut self.row_weights);
        for (ch, ((planes, detail), row)) in channels.enumerate() {
            sum_pairs(span, (planes, self.light_weights[ch].as_slice()), row, &mut self.gather, detail);
        }
        if self.highpass.channels.len() == 1 {
            let mix = match self.combine {
                Combine::PerChannel => DetailMix { into_luminance: g, added: 0.0 },
                Combine::Luma => DetailMix { into_luminance: 0.0, added: g },
            };
            if self.scratch.relight_lrgb(map, &self.weights, PerPixel::Detail(&self.detail[0][..n], mix), span, px) {
                return;
            }
        }
        self.scratch.light(map, &self.weights, span);
        let lit = &mut self.scratch.lit;
        match (self.combine, map.layout()) {
            (Combine::Luma, Layout::Lrgb) => {
                let rgb = Scratch::colour(&mut self.colour, map, span);
                let (l, d) = (&lit[0][..n], &self.detail[0][..n]);
                let [r, gr, b] = rgb.map(|c| &c[..n]);
                for (i, p) in pixels(px).iter_mut().enumerate() {
                    let (li, di) = (l[i] * (1.0 / 255.0), g * d[i]);
                    *p = rgba(f32::from(r[i]) * li + di, f32::from(gr[i]) * li + di, f32::from(b[i]) * li + di);
                }
                return;
            }
            (Combine::Luma, _) => {
                for l in lit.iter_mut().take(map.layout().coefficient_channels()) {
                    for (l, d) in l[..n].iter_mut().zip(&self.detail[0][..n]) {
                        *l += g * d;
                    }
                }
            }
            (Combine::PerChannel, _) => {
                for (l, detail) in lit.iter_mut().zip(&self.detail).take(map.layout().coefficient_channels()) {
                    for (l, d) in l[..n].iter_mut().zip(&detail[..n]) {
                        *l += g * d;
                    }
                }
            }
        }
        self.scratch.store_lit(map, span, px);
    }
}
