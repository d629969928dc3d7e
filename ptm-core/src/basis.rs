//! Bases of the per-pixel reflectance functions, and their weights for a light.
//!
//! Every basis here is linear in its coefficients: the value under a light is the dot product
//! of the pixel's coefficients with weights that depend only on the light. Renderers compute
//! the weights once per frame ([`Basis::weights`]) and the per-pixel work is a short dot product.

use serde::{Deserialize, Serialize};

use crate::Light;

/// The most terms any basis has: a Relight PCA map with up to 31 planes plus its mean (HSH order
/// 4 has 16).
pub const MAX_TERMS: usize = 32;

/// θ is clamped to π/2 − this in the HSH basis, as RTIViewer does (docs/formats.md §3.2), because
/// the basis is ill-conditioned at grazing light.
pub const HSH_GRAZING_MARGIN: f32 = 0.04;

/// The function family each pixel's coefficients belong to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Basis {
    /// HP's biquadratic: a0·lu² + a1·lv² + a2·lu·lv + a3·lu + a4·lv + a5 (6 terms).
    Ptm,
    /// Hemispherical harmonics of order 1..=4 (1, 4, 9 or 16 terms), docs/formats.md §3.3.
    Hsh {
        /// The order; the number of terms is its square.
        order: u8,
    },
    /// Real spherical harmonics of order 1..=3 (1, 4 or 9 terms) in OpenLIME's term order and
    /// signs (docs/rti-formats.md), Relight's type `sh`.
    Sh {
        /// The order; the number of terms is its square.
        order: u8,
    },
    /// A basis sampled at light directions (Relight's `rbf` and `bilinear` PCA maps): term 0 is
    /// the mean, terms 1.. the principal components. Its weights under a light are interpolated
    /// from data that the map holds ([`crate::SampledBasis`], [`crate::ReflectanceMap::weights`]);
    /// [`Basis::weights`] alone cannot give them and returns zeros.
    Sampled {
        /// Terms per channel: the mean plus the planes.
        terms: u8,
    },
}

impl Basis {
    /// The number of coefficients per colour channel.
    pub const fn term_count(self) -> usize {
        match self {
            Basis::Ptm => 6,
            Basis::Hsh { order } | Basis::Sh { order } => (order as usize) * (order as usize),
            Basis::Sampled { terms } => terms as usize,
        }
    }

    /// Whether this basis value is one that exists (HSH orders 1 to 4).
    pub const fn is_valid(self) -> bool {
        match self {
            Basis::Ptm => true,
            Basis::Hsh { order } => order >= 1 && order <= 4,
            Basis::Sh { order } => order >= 1 && order <= 3,
            Basis::Sampled { terms } => terms >= 1 && terms as usize <= MAX_TERMS,
        }
    }

    /// A short human name: "PTM" or "HSH order N".
    pub fn label(self) -> String {
        match self {
            Basis::Ptm => "PTM biquadratic".to_owned(),
            Basis::Hsh { order } => format!("HSH order {order}"),
            Basis::Sh { order } => format!("SH order {order}"),
            Basis::Sampled { terms } => format!("sampled PCA ({} planes + mean)", terms.saturating_sub(1)),
        }
    }

    /// Whether the weights follow from the light alone (false for [`Basis::Sampled`], whose
    /// weights come from the map).
    pub const fn is_formula(self) -> bool {
        !matches!(self, Basis::Sampled { .. })
    }

    /// The weights of each term for a light: value = Σ coefficient_k · weight_k. Zero for
    /// [`Basis::Sampled`]: use [`crate::ReflectanceMap::weights`], which works for every basis.
    pub fn weights(self, light: Light) -> Weights {
        let mut w = Weights { values: [0.0; MAX_TERMS], len: self.term_count() };
        match self {
            Basis::Ptm => {
                let (u, v) = (light.lu(), light.lv());
                w.values[..6].copy_from_slice(&[u * u, v * v, u * v, u, v, 1.0]);
            }
            Basis::Hsh { .. } => hsh_weights(light, &mut w.values[..w.len]),
            Basis::Sh { .. } => sh_weights(light, &mut w.values[..w.len]),
            Basis::Sampled { .. } => {}
        }
        w
    }
}

/// The weights of a basis for one light; `as_slice` has exactly `term_count` entries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    values: [f32; MAX_TERMS],
    len: usize,
}

impl Weights {
    /// `len` zero weights.
    pub(crate) fn zero(len: usize) -> Weights {
        Weights { values: [0.0; MAX_TERMS], len: len.min(MAX_TERMS) }
    }

    /// Adds `factor · row` (one value per term).
    pub(crate) fn accumulate(&mut self, row: &[f32], factor: f32) {
        for (w, r) in self.values[..self.len].iter_mut().zip(row) {
            *w += r * factor;
        }
    }

    /// These weights plus `factor` times `other` (same basis): the weights of two lights added.
    pub fn add_scaled(mut self, other: &Weights, factor: f32) -> Weights {
        for (w, o) in self.values[..self.len].iter_mut().zip(other.as_slice()) {
            *w += o * factor;
        }
        self
    }

    /// The weights, one per term.
    pub fn as_slice(&self) -> &[f32] {
        &self.values[..self.len]
    }
}

/// Fills `out` (1, 4 or 9 entries) with real spherical harmonics of the light direction in
/// OpenLIME's order (`SH.lightWeights`): 1/(2√π); A·x, A·z, A·y; B·xy, B·xz, √(5/π)/2 ·
/// (3z² − 1), B·yz, B/2 · (y² − x²), with A = √(3/π)/2 and B = √(15/π)/2.
fn sh_weights(light: Light, out: &mut [f32]) {
    use std::f64::consts::PI;
    let [x, y, z] = light.direction().map(f64::from);
    let a = 0.5 * (3.0 / PI).sqrt();
    let b = 0.5 * (15.0 / PI).sqrt();
    let all = [
        0.5 / PI.sqrt(),
        a * x,
        a * z,
        a * y,
        b * x * y,
        b * x * z,
        0.5 * (5.0 / PI).sqrt() * (3.0 * z * z - 1.0),
        b * y * z,
        0.5 * b * (y * y - x * x),
    ];
    for (o, v) in out.iter_mut().zip(all) {
        *o = v as f32;
    }
}

/// Fills `out` (1, 4, 9 or 16 entries) with the HSH basis for the light.
fn hsh_weights(light: Light, out: &mut [f32]) {
    use std::f64::consts::PI;
    let [x, y, z] = light.direction().map(f64::from);
    let mut phi = y.atan2(x);
    if phi < 0.0 {
        phi += 2.0 * PI;
    }
    let theta = z.clamp(-1.0, 1.0).acos().min(PI / 2.0 - f64::from(HSH_GRAZING_MARGIN));
    let c = theta.cos();
    let s = (c - c * c).max(0.0).sqrt();
    let mut all = [0.0f64; MAX_TERMS];
    all[0] = 1.0 / (2.0 * PI).sqrt();
    all[1] = (6.0 / PI).sqrt() * phi.cos() * s;
    all[2] = (3.0 / (2.0 * PI)).sqrt() * (2.0 * c - 1.0);
    all[3] = (6.0 / PI).sqrt() * phi.sin() * s;
    all[4] = (30.0 / PI).sqrt() * (2.0 * phi).cos() * (c * c - c);
    all[5] = (30.0 / PI).sqrt() * phi.cos() * (2.0 * c - 1.0) * s;
    all[6] = (5.0 / (2.0 * PI)).sqrt() * (6.0 * c * c - 6.0 * c + 1.0);
    all[7] = (30.0 / PI).sqrt() * phi.sin() * (2.0 * c - 1.0) * s;
    all[8] = (30.0 / PI).sqrt() * (2.0 * phi).sin() * (c * c - c);
    let s3 = (c - c * c).max(0.0).powf(1.5);
    all[9] = 2.0 * (35.0 / PI).sqrt() * (3.0 * phi).cos() * s3;
    all[10] = (210.0 / PI).sqrt() * (2.0 * phi).cos() * (2.0 * c - 1.0) * (c * c - c);
    all[11] = 2.0 * (21.0 / PI).sqrt() * phi.cos() * s * (1.0 - 5.0 * c + 5.0 * c * c);
    all[12] = (7.0 / (2.0 * PI)).sqrt() * (-1.0 + 12.0 * c - 30.0 * c * c + 20.0 * c * c * c);
    all[13] = 2.0 * (21.0 / PI).sqrt() * phi.sin() * s * (1.0 - 5.0 * c + 5.0 * c * c);
    all[14] = (210.0 / PI).sqrt() * (2.0 * phi).sin() * (2.0 * c - 1.0) * (c * c - c);
    all[15] = 2.0 * (35.0 / PI).sqrt() * (3.0 * phi).sin() * s3;
    for (o, a) in out.iter_mut().zip(all) {
        *o = a as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ptm_weights_are_the_biquadratic_monomials() {
        let w = Basis::Ptm.weights(Light::new(0.5, -0.25));
        assert_eq!(w.as_slice(), &[0.25, 0.0625, -0.125, 0.5, -0.25, 1.0]);
    }

    #[test]
    fn hsh_term_counts() {
        for order in 1..=4u8 {
            let b = Basis::Hsh { order };
            assert_eq!(b.weights(Light::OVERHEAD).as_slice().len(), usize::from(order * order));
        }
        assert!(!Basis::Hsh { order: 5 }.is_valid());
    }

    #[test]
    fn hsh_overhead_has_no_azimuthal_terms() {
        let w = Basis::Hsh { order: 3 }.weights(Light::OVERHEAD);
        let w = w.as_slice();
        // At θ = 0, c = 1 and s = 0: only the zonal terms 0, 2 and 6 survive.
        for k in [1, 3, 4, 5, 7, 8] {
            assert!(w[k].abs() < 1e-6, "term {k} = {}", w[k]);
        }
        assert!((w[2] - (3.0 / (2.0 * std::f32::consts::PI)).sqrt()).abs() < 1e-6);
    }

    #[test]
    fn hsh_order_3_matches_the_cartesian_form() {
        // Relight's trig-free form of the same basis (docs/formats.md §3.3), with k = √(lz/(1+lz)):
        // an independent derivation that catches a wrong sign or factor in any term.
        use std::f64::consts::PI;
        for (az, el) in [(0.3f32, 1.2f32), (2.0, 0.5), (4.0, 0.9), (5.5, 0.2), (1.0, 1.5)] {
            let light = Light::from_angles(az, el);
            let [x, y, z] = light.direction().map(f64::from);
            let k = (z / (1.0 + z)).sqrt();
            let want = [
                1.0 / (2.0 * PI).sqrt(),
                (6.0 / PI).sqrt() * x * k,
                (3.0 / (2.0 * PI)).sqrt() * (2.0 * z - 1.0),
                (6.0 / PI).sqrt() * y * k,
                -(30.0 / PI).sqrt() * (x * x - y * y) * z / (1.0 + z),
                (30.0 / PI).sqrt() * x * (2.0 * z - 1.0) * k,
                (5.0 / (2.0 * PI)).sqrt() * (6.0 * z * z - 6.0 * z + 1.0),
                (30.0 / PI).sqrt() * y * (2.0 * z - 1.0) * k,
                -2.0 * (30.0 / PI).sqrt() * x * y * z / (1.0 + z),
            ];
            let got = Basis::Hsh { order: 3 }.weights(light);
            for (t, (g, w)) in got.as_slice().iter().zip(want).enumerate() {
                assert!((f64::from(*g) - w).abs() < 1e-5, "term {t} at ({az}, {el}): {g} vs {w}");
            }
        }
    }

    #[test]
    fn hsh_grazing_light_is_clamped() {
        let a = Basis::Hsh { order: 2 }.weights(Light::new(1.0, 0.0));
        let b = Basis::Hsh { order: 2 }.weights(Light::from_angles(0.0, 0.04));
        for (x, y) in a.as_slice().iter().zip(b.as_slice()) {
            assert!((x - y).abs() < 1e-4);
        }
    }
}
