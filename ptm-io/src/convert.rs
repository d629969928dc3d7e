//! Conversions between the colour layouts of PTM maps, for writers that store one layout.
//!
//! | from → to | how | exact? |
//! |---|---|---|
//! | same layout, PTM scale/bias | unchanged | yes |
//! | LUM → RGB | the luminance planes copied to R, G and B | yes |
//! | LUM → LRGB | the luminance planes kept, RGB = 255 (rgb·L/255 = L) | yes |
//! | LRGB → RGB | a_ck = a_k · rgb_c / 255, requantised | to half a quantisation step per term |
//! | RGB → LRGB | luminance split (below), requantised | where channels are proportional |
//! | HSH → PTM | refused | — |
//!
//! Luminance split: per pixel, the colour is the channels' shares of their value with the light
//! overhead (the constant term a5): t_c = a5_c / max_c a5_c, rgb_c = round(255 · t_c). The
//! luminance coefficients are the least-squares fit of the channels by t·L:
//! L_k = Σ_c t_c · a_ck / Σ_c t_c², using the rounded t. The result is exact under the
//! overhead light, and under every light when the three channel polynomials are multiples of
//! one another (a grey or uniformly coloured material); otherwise it is the closest LRGB pixel
//! in the least-squares sense. A pixel black overhead gets grey (t = 1) and the channel mean.
//!
//! Requantising picks, per term, the range of the new values over all pixels and channels
//! widened to include 0, then scale = range / 254 and the integer bias that maps the range
//! into 0..=255. Biases are thus whole numbers in 0..=254, as the PTM spec has them
//! (docs/formats.md §1.3), and the error per coefficient is at most half a step.

use std::borrow::Cow;

use ptm_core::{Basis, Layout, MapParts, ModelError, QuantConvention, Quantisation, ReflectanceMap, zeroed_planes};
use thiserror::Error;

/// Coefficients per channel of the PTM basis.
const TERMS: usize = 6;

/// Why a map cannot be converted.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConvertError {
    /// The map's basis is not the PTM biquadratic.
    #[error("{0} functions have no PTM (biquadratic) equivalent; refitting is not implemented")]
    Basis(String),
    /// The target layout is not offered.
    #[error("converting {from} to {to} is not offered (it would throw away colour)")]
    Layout {
        /// The map's layout.
        from: &'static str,
        /// The layout asked for.
        to: &'static str,
    },
    /// The converted parts do not make a valid map (an internal error).
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// The map in `target` layout with PTM scale and bias (value = (byte − bias) · scale):
/// borrowed when it already is, else converted as the module documentation says.
pub fn to_ptm_layout(map: &ReflectanceMap, target: Layout) -> Result<Cow<'_, ReflectanceMap>, ConvertError> {
    if map.basis() != Basis::Ptm {
        return Err(ConvertError::Basis(map.basis().label()));
    }
    let from = map.layout();
    // Per-plane scale and bias (a Relight map) take the requantising path: PTMs share one per term.
    let ptm_scale_bias =
        map.quantisation().convention == QuantConvention::PtmScaleBias && map.quantisation().is_shared();
    if from == target && ptm_scale_bias {
        return Ok(Cow::Borrowed(map));
    }
    let n = map.pixel_count();
    let value = |channel: usize, term: usize, pixel: usize| {
        map.quantisation().affine(channel, term).apply(map.plane(channel, term)[pixel])
    };
    let (quantisation, coefficients, albedo) = match (from, target) {
        (Layout::Lum, Layout::Rgb) if ptm_scale_bias => {
            let planes = map.planes();
            (map.quantisation().clone(), [planes, planes, planes].concat(), Vec::new())
        }
        (Layout::Lum, Layout::Lrgb) if ptm_scale_bias => {
            (map.quantisation().clone(), map.planes().to_vec(), vec![vec![255u8; n]; 3])
        }
        (Layout::Lum | Layout::Rgb, Layout::Rgb) => {
            let channel_of = |c: usize| if from == Layout::Lum { 0 } else { c };
            let (q, planes) = requantise(n, 3, |p, c| std::array::from_fn(|k| value(channel_of(c), k, p)));
            (q, planes, Vec::new())
        }
        (Layout::Lrgb, Layout::Rgb) => {
            let albedo = map.albedo();
            let (q, planes) = requantise(n, 3, |p, c| {
                let t = f32::from(albedo[c][p]) / 255.0;
                std::array::from_fn(|k| value(0, k, p) * t)
            });
            (q, planes, Vec::new())
        }
        (Layout::Lum | Layout::Lrgb, Layout::Lrgb) => {
            let (q, planes) = requantise(n, 1, |p, _| std::array::from_fn(|k| value(0, k, p)));
            let albedo = if from == Layout::Lrgb { map.albedo().to_vec() } else { vec![vec![255u8; n]; 3] };
            (q, planes, albedo)
        }
        (Layout::Rgb, Layout::Lrgb) => {
            let split = |p: usize| luminance_split(std::array::from_fn(|c| std::array::from_fn(|k| value(c, k, p))));
            let (q, planes) = requantise(n, 1, |p, _| split(p).1);
            let mut albedo = zeroed_planes::<u8>(3, n);
            for p in 0..n {
                let (rgb, _) = split(p);
                for (plane, v) in albedo.iter_mut().zip(rgb) {
                    plane[p] = v;
                }
            }
            (q, planes, albedo)
        }
        (Layout::Lum, Layout::Lum) => {
            let (q, planes) = requantise(n, 1, |p, _| std::array::from_fn(|k| value(0, k, p)));
            (q, planes, Vec::new())
        }
        (from, to) => return Err(ConvertError::Layout { from: from.name(), to: to.name() }),
    };
    let mut source = map.source().clone();
    source.details.push(("converted".into(), format!("from {} to {}", from.name(), target.name())));
    let converted = ReflectanceMap::new(MapParts {
        width: map.width(),
        height: map.height(),
        basis: Basis::Ptm,
        layout: target,
        quantisation,
        coefficients,
        albedo,
        source,
    })?;
    Ok(Cow::Owned(converted))
}

/// Splits one RGB pixel (coefficient values per channel) into an RGB colour and a luminance
/// polynomial, as the module documentation says.
pub fn luminance_split(channels: [[f32; TERMS]; 3]) -> ([u8; 3], [f32; TERMS]) {
    let overhead = channels.map(|a| a[TERMS - 1]);
    let brightest = overhead.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let rgb: [u8; 3] = if brightest > 1e-3 {
        overhead.map(|v| (255.0 * (v / brightest).clamp(0.0, 1.0)).round() as u8)
    } else {
        [255; 3]
    };
    let t = rgb.map(|c| f32::from(c) / 255.0);
    // The brightest channel has t = 1, so the denominator is at least 1.
    let norm: f32 = t.iter().map(|x| x * x).sum();
    let luminance = std::array::from_fn(|k| (0..3).map(|c| t[c] * channels[c][k]).sum::<f32>() / norm);
    (rgb, luminance)
}

/// Quantises per-pixel values (`value(pixel, channel)` gives the six coefficient values) into
/// byte planes with one PTM scale and integer bias per term shared by all channels.
fn requantise(
    pixels: usize,
    channels: usize,
    value: impl Fn(usize, usize) -> [f32; TERMS],
) -> (Quantisation, Vec<Vec<u8>>) {
    let mut lo = [0f32; TERMS];
    let mut hi = [0f32; TERMS];
    for p in 0..pixels {
        for c in 0..channels {
            for (k, v) in value(p, c).into_iter().enumerate() {
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
    }
    let mut scale = [1f32; TERMS];
    let mut bias = [0f32; TERMS];
    for k in 0..TERMS {
        let span = hi[k] - lo[k];
        if span > 0.0 {
            scale[k] = span / 254.0;
            bias[k] = (-lo[k] / scale[k]).ceil().clamp(0.0, 254.0);
        }
    }
    let mut planes = zeroed_planes::<u8>(channels * TERMS, pixels);
    for p in 0..pixels {
        for (c, channel_planes) in planes.chunks_mut(TERMS).enumerate() {
            for ((plane, v), (s, b)) in channel_planes.iter_mut().zip(value(p, c)).zip(scale.iter().zip(&bias)) {
                plane[p] = (v / s + b).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    (Quantisation::ptm(scale.to_vec(), bias.to_vec()), planes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_core::{Light, synthetic};

    const LIGHTS: [(f32, f32); 5] = [(0.0, 0.0), (0.6, 0.2), (-0.5, -0.5), (0.0, 0.95), (-0.9, 0.1)];

    /// The largest per-term quantisation step of a map (the error bound of one requantisation).
    fn step_sum(map: &ReflectanceMap) -> f32 {
        map.quantisation().scale(0).iter().sum()
    }

    fn max_difference(a: &ReflectanceMap, b: &ReflectanceMap) -> f32 {
        let mut worst = 0f32;
        for (lu, lv) in LIGHTS {
            for y in 0..a.height() {
                for x in 0..a.width() {
                    let (p, q) = (a.evaluate(x, y, Light::new(lu, lv)), b.evaluate(x, y, Light::new(lu, lv)));
                    for c in 0..3 {
                        worst = worst.max((p[c] - q[c]).abs());
                    }
                }
            }
        }
        worst
    }

    #[test]
    fn same_layout_is_borrowed() {
        let map = synthetic::noise(4, 3, Basis::Ptm, Layout::Rgb, 3).unwrap();
        assert!(matches!(to_ptm_layout(&map, Layout::Rgb).unwrap(), Cow::Borrowed(_)));
    }

    #[test]
    fn lum_converts_exactly() {
        let lum = synthetic::noise(5, 4, Basis::Ptm, Layout::Lum, 4).unwrap();
        for target in [Layout::Rgb, Layout::Lrgb] {
            let converted = to_ptm_layout(&lum, target).unwrap();
            assert_eq!(converted.layout(), target);
            assert_eq!(max_difference(&lum, &converted), 0.0, "{target:?}");
        }
    }

    #[test]
    fn lrgb_to_rgb_is_within_half_a_step_per_term() {
        let lrgb = synthetic::noise(16, 9, Basis::Ptm, Layout::Lrgb, 5).unwrap();
        let rgb = to_ptm_layout(&lrgb, Layout::Rgb).unwrap();
        let bound = step_sum(&rgb) / 2.0 + 1e-3;
        let worst = max_difference(&lrgb, &rgb);
        assert!(worst <= bound, "worst {worst} > bound {bound}");
        assert!(rgb.quantisation().bias(0).iter().all(|b| b.fract() == 0.0 && (0.0..=254.0).contains(b)));
    }

    #[test]
    fn rgb_with_proportional_channels_splits_exactly_up_to_quantisation() {
        // Every pixel's channels are one polynomial times a colour: the split is exact.
        let lrgb = synthetic::from_normals(
            12,
            8,
            |x, y| {
                let (u, v) = (x as f32 / 24.0 - 0.25, y as f32 / 16.0 - 0.25);
                let z = (1.0 - u * u - v * v).sqrt();
                [u, v, z]
            },
            |x, y| [255, (x * 20) as u8, (y * 30) as u8],
        )
        .unwrap();
        let rgb = to_ptm_layout(&lrgb, Layout::Rgb).unwrap();
        let back = to_ptm_layout(&rgb, Layout::Lrgb).unwrap();
        let bound = step_sum(&rgb) / 2.0 + step_sum(&back) / 2.0 + 1.0;
        let worst = max_difference(&lrgb, &back);
        assert!(worst <= bound, "worst {worst} > bound {bound}");
    }

    #[test]
    fn split_of_a_coloured_polynomial() {
        let l = [-10.0, -20.0, 3.0, 40.0, -50.0, 200.0];
        let colour = [1.0, 0.5, 0.0];
        let channels = colour.map(|t| l.map(|a| a * t));
        let (rgb, lum) = luminance_split(channels);
        assert_eq!(rgb, [255, 128, 0]);
        // Rounding 127.5 to 128 makes the fit a least-squares compromise of a few thousandths.
        for (a, b) in lum.iter().zip(l) {
            assert!((a - b).abs() < 0.01 * b.abs().max(1.0), "{lum:?}");
        }
        let (rgb, lum) = luminance_split([[0.0; 6], [6.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0; 6]]);
        assert_eq!(rgb, [255; 3]);
        assert_eq!(lum[0], 2.0);
    }

    #[test]
    fn hsh_is_refused() {
        let hsh = synthetic::noise(2, 2, Basis::Hsh { order: 2 }, Layout::Rgb, 1).unwrap();
        let e = to_ptm_layout(&hsh, Layout::Lrgb).unwrap_err();
        assert!(e.to_string().contains("HSH order 2"), "{e}");
    }
}
