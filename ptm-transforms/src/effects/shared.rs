//! Pieces that several lighting effects share.

use ptm_core::{FoldedWeights, Light, ReflectanceMap, Weights};

use crate::kernels::CHUNK;
use crate::{ParamDesc, Params};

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

/// Entries of the (N·H)^n table; with linear interpolation the error stays below 10⁻⁴ for n ≤ 150.
const POWER_TABLE: usize = 2048;

/// The Phong/Blinn terms of the seed's eq. (1) with the diffuse term taken from the PTM
/// lighting: out = L · (k_d · colour / 255 + k_s · (N·H)^n).
pub struct Phong {
    kd: f32,
    ks: f32,
    /// (i / (POWER_TABLE − 1))^n, one spare entry for the interpolation.
    power: Vec<f32>,
}

impl Phong {
    /// From resolved parameters (see [`phong_params`]); built once per parameter change.
    pub fn new(params: &Params) -> Self {
        let n = params.float(EXPONENT);
        let last = (POWER_TABLE - 1) as f32;
        let mut power: Vec<f32> = (0..POWER_TABLE).map(|i| (i as f32 / last).powf(n)).collect();
        power.push(1.0);
        Self { kd: params.float(KD), ks: params.float(KS), power }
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
        let last = (POWER_TABLE - 1) as f32;
        for (i, s) in highlight.iter_mut().enumerate() {
            let d = (nx[i] * h[0] + ny[i] * h[1] + nz[i] * h[2]).clamp(0.0, 1.0) * last;
            let k = d as usize;
            let frac = d - k as f32;
            let (a, b) = (self.power[k.min(POWER_TABLE - 1)], self.power[(k + 1).min(POWER_TABLE)]);
            *s = a + (b - a) * frac;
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
