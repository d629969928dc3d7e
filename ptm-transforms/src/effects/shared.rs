//! Pieces that several lighting effects share.

use ptm_core::{FoldedWeights, Light, ReflectanceMap};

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

/// The folded weights for a light plus ambient: the ambient term is the surface's response to
/// an overhead light times `ambient`. Both are linear in the coefficients, so the sum costs
/// nothing per pixel.
pub fn lit_weights(map: &ReflectanceMap, light: Light, params: &Params) -> FoldedWeights {
    let basis = map.basis();
    let mut w = basis.weights(light);
    let ambient = params.float(AMBIENT);
    if ambient > 0.0 {
        let overhead = basis.weights(Light::OVERHEAD);
        w = w.add_scaled(&overhead, ambient);
    }
    map.quantisation().fold(&w)
}

/// Rounds and clamps a 0..255 intensity to a byte.
#[inline]
pub fn to_byte(v: f32) -> u8 {
    // `as` saturates and maps NaN to 0.
    (v + 0.5) as u8
}
