//! The machinery of the linear unsharp-masking modes (image, luminance and coefficient USM).
//!
//! Each of them adds g · (x − blur(x)) to something linear in the coefficients: the luminance
//! L = Σ a_k w_k, each coefficient a_k, or the luma Y of the lit colour. Because blurring and
//! lighting are both linear, x − blur(x) = Σ_k w_k (a_k − blur(a_k)) for the light's weights
//! w_k. So `prepare` blurs once per parameter change and keeps the high-pass planes
//! d_k = y_k − blur(y_k) (quantised to 16 bits), and a frame costs one more weighted sum per
//! pixel: a light move never blurs. (RTIViewer blurs the lit image per frame instead.)

use std::ops::Range;
use std::sync::Arc;

use ptm_core::{ColorLayout, FoldedWeights, MAX_TERMS, Quantisation, ReflectanceMap};

use super::shared::light_weights;
use crate::kernels::{CHUNK, Scratch, Span, SpanKernel, render_spans, to_byte};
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

/// High-pass planes, one set per channel, with their quantisation.
pub struct HighPass {
    channels: Vec<(Vec<Vec<u16>>, Quantisation)>,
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
        let luma_of_colour: Option<Vec<f32>> =
            (source == Source::Luma && map.layout() == ColorLayout::Lrgb).then(|| {
                let a = map.albedo();
                (0..map.pixel_count())
                    .map(|i| {
                        (LUMA[0] * f32::from(a[0][i]) + LUMA[1] * f32::from(a[1][i]) + LUMA[2] * f32::from(a[2][i]))
                            / 255.0
                    })
                    .collect()
            });
        let mut out = Vec::with_capacity(channels);
        for ch in 0..channels {
            let mut planes = Vec::with_capacity(terms);
            let (mut scale, mut bias) = (Vec::with_capacity(terms), Vec::with_capacity(terms));
            for k in 0..terms {
                let affine = map.quantisation().affine(k);
                let mut values: Vec<f32> = match (source, map.layout()) {
                    (Source::Luma, ColorLayout::Rgb) => (0..map.pixel_count())
                        .map(|i| (0..3).map(|c| LUMA[c] * affine.apply(map.plane(c, k)[i])).sum())
                        .collect(),
                    _ => map.plane(ch, k).iter().map(|&b| affine.apply(b)).collect(),
                };
                if let Some(y) = &luma_of_colour {
                    values.iter_mut().zip(y).for_each(|(v, y)| *v *= y);
                }
                let mut low = values.clone();
                blur::box_blur(&mut low, w, h, radius, passes);
                values.iter_mut().zip(&low).for_each(|(v, l)| *v -= l);
                let (q, s, b) = quantise(&values);
                planes.push(q);
                scale.push(s);
                bias.push(b);
            }
            out.push((planes, Quantisation::ptm(scale, bias)));
        }
        Self { channels: out }
    }
}

/// 16-bit quantisation of a plane: value = (q − bias) · scale.
fn quantise(values: &[f32]) -> (Vec<u16>, f32, f32) {
    let (lo, hi) = values.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let scale = if hi > lo { (hi - lo) / 65535.0 } else { 1.0 };
    let q = values.iter().map(|&v| ((v - lo) / scale).round().clamp(0.0, 65535.0) as u16).collect();
    (q, scale, -lo / scale)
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
        let detail_weights = self.highpass.channels.iter().map(|(_, q)| q.fold(&weights));
        let mut folded_detail = [map.quantisation().fold(&weights); 3];
        for (f, d) in folded_detail.iter_mut().zip(detail_weights) {
            *f = d;
        }
        let kernel = SharpenKernel {
            map,
            highpass: &self.highpass,
            combine: self.combine,
            gain: self.gain,
            weights: map.quantisation().fold(&weights),
            detail_weights: folded_detail,
            scratch: Scratch::default(),
            gather: [[0; CHUNK]; MAX_TERMS],
            detail: [[0.0; CHUNK]; 3],
            colour: [[0; CHUNK]; 3],
        };
        render_spans(map.width(), &frame.region, rows, out, kernel);
        Ok(())
    }
}

struct SharpenKernel<'a> {
    map: &'a ReflectanceMap,
    highpass: &'a HighPass,
    combine: Combine,
    gain: f32,
    weights: FoldedWeights,
    detail_weights: [FoldedWeights; 3],
    scratch: Scratch,
    gather: [[u16; CHUNK]; MAX_TERMS],
    detail: [[f32; CHUNK]; 3],
    colour: [[u8; CHUNK]; 3],
}

impl SpanKernel for SharpenKernel<'_> {
    #[inline(always)]
    fn span(&mut self, span: Span, px: &mut [u8]) {
        let map = self.map;
        let n = span.len;
        let g = self.gain;
        self.scratch.light(map, &self.weights, span);
        for (ch, (planes, _)) in self.highpass.channels.iter().enumerate() {
            let w = &self.detail_weights[ch];
            Scratch::sum_planes(span, planes, w.factors(), w.constant, &mut self.gather, &mut self.detail[ch][..n]);
        }
        let lit = &mut self.scratch.lit;
        match (self.combine, map.layout()) {
            (Combine::Luma, ColorLayout::Lrgb) => {
                let rgb = Scratch::colour(&mut self.colour, map, span);
                let (l, d) = (&lit[0][..n], &self.detail[0][..n]);
                let [r, gr, b] = rgb.map(|c| &c[..n]);
                for (i, p) in px.chunks_exact_mut(4).enumerate() {
                    let (li, di) = (l[i] * (1.0 / 255.0), g * d[i]);
                    p.copy_from_slice(&[
                        to_byte(f32::from(r[i]) * li + di),
                        to_byte(f32::from(gr[i]) * li + di),
                        to_byte(f32::from(b[i]) * li + di),
                        255,
                    ]);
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
