//! The names Python uses for bases, layouts and lights, and their parsing.

use ptm_core::{Basis, Layout, Light};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// "ptm", or "hsh1" to "hsh4": the names `ptm fit --basis` takes.
pub fn basis_name(basis: Basis) -> String {
    match basis {
        Basis::Ptm => "ptm".to_owned(),
        Basis::Hsh { order } => format!("hsh{order}"),
        other => other.label(),
    }
}

/// Parses a basis name (case-insensitive).
pub fn parse_basis(text: &str) -> PyResult<Basis> {
    let lower = text.to_ascii_lowercase();
    let basis = match lower.as_str() {
        "ptm" => Some(Basis::Ptm),
        s => s.strip_prefix("hsh").and_then(|o| o.parse::<u8>().ok()).map(|order| Basis::Hsh { order }),
    };
    basis
        .filter(|b| b.is_valid())
        .ok_or_else(|| PyValueError::new_err(format!("'{text}' is not a basis: use 'ptm' or 'hsh1' to 'hsh4'")))
}

/// Parses "LRGB", "RGB" or "LUM" (case-insensitive).
pub fn parse_layout(text: &str) -> PyResult<Layout> {
    [Layout::Lrgb, Layout::Rgb, Layout::Lum]
        .into_iter()
        .find(|l| l.name().eq_ignore_ascii_case(text))
        .ok_or_else(|| PyValueError::new_err(format!("'{text}' is not a layout: use 'LRGB', 'RGB' or 'LUM'")))
}

/// A light from Python: (lu, lv) on the texture plane (inside the unit disc), or a direction
/// (x, y, z) that is normalised.
pub fn parse_light(values: &[f64]) -> PyResult<Light> {
    let finite = values.iter().all(|v| v.is_finite());
    match *values {
        [u, v] if finite && u * u + v * v <= 1.0 + 1e-6 => Ok(Light::new(u as f32, v as f32)),
        [u, v] if finite => {
            Err(PyValueError::new_err(format!("the light ({u}, {v}) must lie inside the unit circle (lu² + lv² ≤ 1)")))
        }
        [x, y, z] if finite && (x != 0.0 || y != 0.0 || z != 0.0) => {
            Ok(Light::from_direction(x as f32, y as f32, z as f32))
        }
        _ => Err(PyValueError::new_err(format!(
            "a light is (lu, lv) inside the unit circle or a non-zero direction (x, y, z), not {values:?}"
        ))),
    }
}

/// (lu, lv, lw) of a light.
pub fn light_tuple(light: Light) -> (f32, f32, f32) {
    let [u, v, w] = light.direction();
    (u, v, w)
}
