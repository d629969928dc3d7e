//! Pieces that several lighting effects share.

use std::borrow::Cow;
use std::ops::Range;

use ptm_core::{FoldedWeights, Light, NormalMap, ReflectanceMap, Weights};

use crate::kernels::CHUNK;
use crate::{ParamDesc, Params};

/// Threads that build bands at once (for the memory a preparation's bands in flight hold).
pub fn band_threads() -> usize {
    #[cfg(feature = "parallel")]
    return rayon::current_num_threads();
    #[cfg(not(feature = "parallel"))]
    1
}

/// The normals of `rows` (x, y, z Q15 planes of those rows, row-major) for a preparation that
/// streams them: borrowed from `cached` (the map's cached planes, when it has them), otherwise
/// computed for those rows alone ([`NormalMap::compute_rows`]) and not kept on the map, so that
/// the effect never holds the whole set beside its own buffers.
pub fn normal_rows<'a>(
    map: &ReflectanceMap,
    cached: Option<[&'a [i16]; 3]>,
    rows: Range<usize>,
) -> [Cow<'a, [i16]>; 3] {
    let w = map.width() as usize;
    match cached {
        Some(planes) => planes.map(|p| Cow::Borrowed(&p[rows.start * w..rows.end * w])),
        None => NormalMap::compute_rows(map, rows.start as u32..rows.end as u32).map(Cow::Owned),
    }
}

/// The name of the ambient-light parameter that every effect lighting the surface has.
pub const AMBIENT: &str = "ambient";

/// The ambient-light control (the seed's "light" slider, the I_a·k_a term of its eq. (1)).
pub fn ambient_param() -> ParamDesc {
    ParamDesc::float(
        AMBIENT,
        "Ambient light",
        "Light that reaches every point alike: adds this fraction of the surface's response to an overhead light.",
        0.0,
        1.0,
        0.01,
        0.0,
    )
}

/// The basis weights (per coefficient channel) for a light plus ambient: the ambient term is the surface's response to an
/// overhead light times `ambient`. Both are linear in the coefficients, so the sum costs
/// nothing per pixel.
pub fn light_weights(map: &ReflectanceMap, light: Light, params: &Params) -> [Weights; 3] {
    let w = map.weights(light);
    let ambient = params.float(AMBIENT);
    if ambient > 0.0 {
        let overhead = map.weights(Light::OVERHEAD);
        [0, 1, 2].map(|c| w[c].add_scaled(&overhead[c], ambient))
    } else {
        w
    }
}

/// [`light_weights`] with the map's scale and bias folded in, one set per coefficient channel
/// (a Relight map has its own scale and bias per channel), for the per-pixel loops.
pub fn lit_weights(map: &ReflectanceMap, light: Light, params: &Params) -> [FoldedWeights; 3] {
    map.quantisation().fold_channels(&light_weights(map, light, params))
}

pub use crate::kernels::to_byte;

/// Names of the Phong controls shared by specular highlights and environment mapping.
pub const KD: &str = "kd";
/// Specular coefficient.
pub const KS: &str = "ks";
/// Highlight exponent.
pub const EXPONENT: &str = "exponent";

/// The diffuse, specular and exponent controls, with RTIViewer's defaults and ranges
/// (docs/formats.md §2.5: kd 0.4, ks 0.7, n 75 in 1..150).
pub fn phong_params(kd: f32, ks: f32, exponent: f32) -> Vec<ParamDesc> {
    vec![
        ParamDesc::float(
            KD,
            "Diffuse",
            "k_d: how much of the PTM lighting (the diffuse term) shows.",
            0.0,
            1.0,
            0.01,
            kd,
        ),
        ParamDesc::float(KS, "Specularity", "k_s: the strength of the highlights.", 0.0, 1.0, 0.01, ks),
        ParamDesc::float(
            EXPONENT,
            "Highlight size",
            "n in (N·H)^n: higher values give smaller, sharper highlights.",
            1.0,
            150.0,
            1.0,
            exponent,
        ),
    ]
}

/// The Phong/Blinn terms of the seed's eq. (1) with the diffuse term taken from the PTM
/// lighting: out = L · (k_d · colour / 255 + k_s · (N·H)^n).
pub struct Phong {
    /// k_d.
    pub kd: f32,
    /// k_s.
    pub ks: f32,
    /// n.
    pub exponent: f32,
}

impl Phong {
    /// From resolved parameters (see [`phong_params`]).
    pub fn new(params: &Params) -> Self {
        Self { kd: params.float(KD), ks: params.float(KS), exponent: params.float(EXPONENT) }
    }

    /// The Blinn half vector between the light and the viewer on +z.
    pub fn half_vector(light: Light) -> [f32; 3] {
        let [x, y, z] = light.direction();
        let (x, y, z) = (x, y, z + 1.0);
        let len = (x * x + y * y + z * z).sqrt().max(f32::MIN_POSITIVE);
        [x / len, y / len, z / len]
    }

    /// `highlight[i] = clamp(N·H, 0, 1)^n` for the span's normals.
    #[inline(always)]
    pub fn highlights(&self, normals: &[[f32; CHUNK]; 3], h: [f32; 3], highlight: &mut [f32]) {
        let n = highlight.len();
        let (nx, ny, nz) = (&normals[0][..n], &normals[1][..n], &normals[2][..n]);
        for (i, s) in highlight.iter_mut().enumerate() {
            *s = unit_power(nx[i] * h[0] + ny[i] * h[1] + nz[i] * h[2], self.exponent);
        }
    }

    /// One output channel: L · (k_d · colour / 255 + k_s · highlight), times `env` (1 without an
    /// environment). For RGB maps `colour` is 255 and L is the channel's own value for the
    /// diffuse part and the mean of the channels for the highlight.
    #[inline(always)]
    pub fn shade(&self, diffuse: f32, colour: f32, highlight_light: f32, highlight: f32, env: f32) -> f32 {
        env * (self.kd * diffuse * colour * (1.0 / 255.0) + self.ks * highlight * highlight_light)
    }
}

/// clamp(d, 0, 1)^n for n ≥ 1, as 2^(n · log2 d) with both functions by short polynomials, so
/// that it is vector code (a table of powers needs a gather per pixel, and `powf` is a library
/// call per lane). The relative error is below 2·10⁻⁴ for n ≤ 150 (tested against `powf`;
/// 1.4·10⁻⁴ at worst): under 0.05 of a level on a 255 highlight. The polynomials are no longer
/// than that needs, because this one chain of dependent operations per pixel is what bounds
/// the highlight loops. Powers below 2⁻⁶⁴ come out as 2⁻⁶⁴.
#[inline(always)]
pub fn unit_power(d: f32, n: f32) -> f32 {
    use std::f32::consts::{LOG2_E, SQRT_2};
    let positive = d > 0.0;
    // d = m · 2^e with m in [√½, √2): log2 m = 2 log2(e) · atanh(t), t = (m − 1) / (m + 1),
    // |t| ≤ 0.172, by the series to t⁵: its first left-out term is below 1.9·10⁻⁶, which n =
    // 150 makes a relative error of 2·10⁻⁴ in the power.
    let d = d.clamp(1e-30, 1.0);
    let bits = d.to_bits();
    let mut e = ((bits >> 23) as i32 - 127) as f32;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    if m > SQRT_2 {
        m *= 0.5;
        e += 1.0;
    }
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    // Summed as two independent halves (Estrin's scheme) rather than nested (Horner's): the
    // loops are bound by the length of this chain, not by the number of operations.
    let series = (1.0 + t2 * (1.0 / 3.0)) + (t2 * t2) * (1.0 / 5.0);
    let log2 = e + (2.0 * LOG2_E) * t * series;
    // 2^x for x in [−64, 0]. Not lower: 2⁻⁶⁴ is nothing a byte sees, while the products of a
    // power near 2⁻¹²⁶ are subnormal, and each subnormal lane costs a microcode assist (those
    // made specular 13 directional frames). x = k + f with k = round(x) by `round_to_i32`
    // (vector code, where a float-to-integer conversion is scalar per lane) and f in [−½, ½],
    // where the cubic below (a least-maximum-relative-error fit through 2⁰ = 1, so that a
    // highlight's peak is whole) is within 1.1·10⁻⁴ of 2^f.
    let x = (n * log2).max(-64.0);
    let k = ptm_core::round_to_i32(x);
    let f = x - k as f32;
    let p = (1.0 + 0.693_283 * f) + (f * f) * (0.242_211 + 0.055_008_9 * f);
    let scale = f32::from_bits(((k + 127) as u32) << 23);
    if positive { p * scale } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_power_matches_powf() {
        let mut worst_relative = 0f32;
        for n in [1.0f32, 2.0, 7.5, 30.0, 75.0, 149.0, 150.0] {
            let mut worst = 0f32;
            for k in 0..=200_000 {
                let d = k as f32 / 200_000.0;
                let want = f64::from(d).powf(f64::from(n)) as f32;
                let got = unit_power(d, n);
                let err = (got - want).abs();
                assert!(err <= 2e-4 * want + 1e-12, "{d}^{n}: {got} vs {want}");
                worst = worst.max(err);
                if want > 1e-6 {
                    worst_relative = worst_relative.max(err / want);
                }
            }
            // Half a level of a 255 highlight is 2·10⁻³.
            assert!(worst * 255.0 < 0.05, "n {n}: worst {worst}");
        }
        println!("unit_power: worst relative error {worst_relative:e} where the power exceeds 10⁻⁶");
        assert_eq!(unit_power(-0.3, 5.0), 0.0);
        assert_eq!(unit_power(f32::NAN, 5.0), 0.0);
        assert!((unit_power(1.7, 5.0) - 1.0).abs() < 1e-6);
        // Tiny powers stay normal numbers: their products must not be subnormal (slow lanes).
        for d in [1e-30f32, 1e-6, 0.01, 0.5] {
            assert!(unit_power(d, 150.0).is_normal() && unit_power(d, 150.0) * 1e-3 > f32::MIN_POSITIVE, "{d}");
        }
    }
}
