//! The design matrix of a capture's lights and its pseudo-inverse, computed once per fit.
//!
//! Row k of the design matrix A (lights × terms) is `Basis::weights(light_k)`, for any basis.
//! The least-squares coefficients of one pixel's observations o are a = A⁺·o; A⁺ comes from the
//! SVD of A (nalgebra), so rank deficiency shows up as a tiny singular value and is refused
//! before any pixel is touched.

use nalgebra::DMatrix;
use ptm_core::{Basis, Light};

use crate::FitError;

/// The largest condition number (σ_max / σ_min) accepted: beyond it the lights do not determine
/// every coefficient, and noise in the photographs is amplified more than a million times.
pub const MAX_CONDITION: f64 = 1e6;

/// The condition number above which a fit is allowed but a warning is given.
pub const WARN_CONDITION: f64 = 1e3;

/// The fewest lights accepted for any basis (a PTM has 6 terms, HSH order 3 has 9).
pub const MIN_LIGHTS: usize = 6;

/// The least-squares operator of a set of lights in a basis.
#[derive(Clone, Debug)]
pub struct Design {
    basis: Basis,
    lights: usize,
    /// A⁺ stored light-major: the `terms` factors of light k start at k · terms.
    columns: Vec<f32>,
    /// AᵀA (terms × terms, row-major): Σ_k w_k w_kᵀ.
    gram: Vec<f32>,
    condition: f64,
}

impl Design {
    /// The operator for `lights` in `basis`; fails when there are too few lights or when they do
    /// not span the basis.
    pub fn new(basis: Basis, lights: &[Light]) -> Result<Self, FitError> {
        if !basis.is_valid() {
            return Err(FitError::UnsupportedBasis(format!("{basis:?}")));
        }
        let terms = basis.term_count();
        let needed = MIN_LIGHTS.max(terms);
        if lights.len() < needed {
            return Err(FitError::TooFewLights { count: lights.len(), needed, basis: basis.label() });
        }
        let weights: Vec<_> = lights.iter().map(|&l| basis.weights(l)).collect();
        let a = DMatrix::from_fn(lights.len(), terms, |k, j| f64::from(weights[k].as_slice()[j]));
        let svd = a.clone().svd(true, true);
        let sigma = &svd.singular_values;
        let (max, min) = (sigma.max(), sigma.min());
        let condition = if min > 0.0 { max / min } else { f64::INFINITY };
        if condition > MAX_CONDITION || condition.is_nan() {
            let hint = match basis {
                Basis::Ptm => "the lights may be repeated, or lie on one line or circle of the (lu, lv) plane",
                _ => "the lights may be repeated or too few azimuths and elevations are covered",
            };
            return Err(FitError::Degenerate {
                basis: basis.label(),
                count: lights.len(),
                condition,
                limit: MAX_CONDITION,
                hint: hint.to_owned(),
            });
        }
        let pinv = svd.pseudo_inverse(0.0).expect("an SVD computed with U and Vᵀ");
        let columns = (0..lights.len()).flat_map(|k| (0..terms).map(move |j| (k, j))).map(|(k, j)| pinv[(j, k)] as f32);
        let gram = a.transpose() * &a;
        Ok(Self {
            basis,
            lights: lights.len(),
            columns: columns.collect(),
            gram: gram.transpose().iter().map(|&v| v as f32).collect(),
            condition,
        })
    }

    /// The basis fitted.
    pub fn basis(&self) -> Basis {
        self.basis
    }

    /// Terms per colour channel.
    pub fn terms(&self) -> usize {
        self.basis.term_count()
    }

    /// The number of lights.
    pub fn lights(&self) -> usize {
        self.lights
    }

    /// σ_max / σ_min of the design matrix.
    pub fn condition(&self) -> f64 {
        self.condition
    }

    /// The factors by which light k's observation enters each coefficient (column k of A⁺).
    #[inline]
    pub fn column(&self, k: usize) -> &[f32] {
        let t = self.terms();
        &self.columns[k * t..(k + 1) * t]
    }

    /// Every column of A⁺ as an array of the `T` terms, light by light; `T` must be
    /// [`Design::terms`]. For the fit's sums in registers, which only x86-64 has.
    #[cfg(target_arch = "x86_64")]
    #[inline]
    pub(crate) fn columns_of<const T: usize>(&self) -> &[[f32; T]] {
        assert_eq!(T, self.terms(), "columns of another term count");
        self.columns.as_chunks::<T>().0
    }

    /// AᵀA, row-major.
    pub fn gram(&self) -> &[f32] {
        &self.gram
    }

    /// A warning when the lights determine the coefficients only poorly.
    pub fn warning(&self) -> Option<String> {
        (self.condition > WARN_CONDITION).then(|| {
            format!(
                "the lights determine the {} coefficients poorly (condition number {:.0}): noise in the photographs is amplified up to that much; more varied light directions help",
                self.basis.label(),
                self.condition
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(n: usize, elevation: f32) -> Vec<Light> {
        (0..n).map(|i| Light::from_angles(i as f32 * std::f32::consts::TAU / n as f32, elevation)).collect()
    }

    #[test]
    fn pseudo_inverse_recovers_exact_coefficients() {
        let mut lights = ring(8, 0.4);
        lights.extend(ring(5, 1.0));
        let design = Design::new(Basis::Ptm, &lights).unwrap();
        let truth = [-30.0f32, 10.0, 5.0, 80.0, -40.0, 120.0];
        let obs: Vec<f32> = lights
            .iter()
            .map(|&l| Basis::Ptm.weights(l).as_slice().iter().zip(&truth).map(|(w, a)| w * a).sum())
            .collect();
        for (j, t) in truth.iter().enumerate() {
            let fitted: f32 = obs.iter().enumerate().map(|(k, o)| design.column(k)[j] * o).sum();
            assert!((fitted - t).abs() < 1e-3, "term {j}: {fitted} vs {t}");
        }
    }

    #[test]
    fn one_ring_of_lights_does_not_span_the_ptm_basis() {
        // On one circle lu² + lv² is constant, so a0 + a1 and a5 cannot be told apart.
        let e = Design::new(Basis::Ptm, &ring(12, 0.5)).unwrap_err();
        assert!(matches!(e, FitError::Degenerate { .. }), "{e}");
        assert!(e.to_string().contains("do not span"), "{e}");
    }

    #[test]
    fn too_few_lights() {
        let e = Design::new(Basis::Ptm, &ring(5, 0.5)).unwrap_err();
        assert_eq!(e.to_string(), "5 lights are used for the fit, but the PTM biquadratic basis needs at least 6");
        let e = Design::new(Basis::Hsh { order: 3 }, &ring(8, 0.5)).unwrap_err();
        assert!(matches!(e, FitError::TooFewLights { needed: 9, .. }), "{e}");
    }

    #[test]
    fn repeated_lights_are_degenerate() {
        let lights = vec![Light::new(0.3, 0.2); 10];
        assert!(matches!(Design::new(Basis::Ptm, &lights), Err(FitError::Degenerate { .. })));
    }
}
