//! Bases sampled at light directions: Relight's `rbf` and `bilinear` (PCA) maps.
//!
//! These maps store, for each of a set of sample lights, the weights of every coefficient plane
//! for each colour channel. Under any other light the weights are interpolated from the
//! samples: by radial basis functions over the capture's own lights (`rbf`) or bilinearly over
//! an octahedral grid of light directions (`bilinear`). The weights depend on this per-map data,
//! so they live with the map ([`crate::ReflectanceMap::weights`]), not in [`crate::Basis`].
//! Once interpolated they are ordinary per-channel weights: renderers fold them with the
//! per-plane scale and bias and run the same loops as for PTM and HSH maps.

use serde::{Deserialize, Serialize};

use crate::{Light, MAX_TERMS, ModelError, Weights};

/// How the weights at the sample lights are blended for another light.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Interpolation {
    /// Relight's renderer (`Rti::lightWeightsRbf`): w_i = exp(−|l − l_i|² / σ²), normalised,
    /// weights below 0.001 dropped and the rest normalised again. The default, because it is
    /// the rule the map's own `sigma` was chosen for.
    Gaussian {
        /// The width σ from `info.json`.
        sigma: f32,
    },
    /// Current OpenLIME's `AdaptiveRBF` (α = 8): ε = α / d̄ with d̄ = Σ d_i e^(−2 d_i) / Σ
    /// e^(−2 d_i) over the distances d_i = |l − l_i|, then w_i = exp(−ε d_i²), normalised. It
    /// ignores σ and adapts to how densely the capture's lights lie.
    Adaptive,
    /// Relight's `bilinear`: the light is mapped onto an octahedral `resolution` ×
    /// `resolution` grid (x = (lx + ly)/s, y = (ly − lx)/s with s = |lx| + |ly| + |lz|, each
    /// from −1..1 to 0..resolution − 1) and the four surrounding grid samples are blended
    /// bilinearly.
    Bilinear {
        /// Samples per grid side.
        resolution: u32,
    },
}

/// The light weights of a sampled basis: one row of per-channel, per-term weights for each
/// sample light, and how to interpolate between them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampledBasis {
    interpolation: Interpolation,
    /// The sample light directions (x, y, z) of an RBF basis; empty for bilinear.
    lights: Vec<[f32; 3]>,
    terms: usize,
    /// `[(sample · 3 + channel) · terms + term]`.
    table: Vec<f32>,
}

/// The adaptive RBF's smoothness (OpenLIME's `new AdaptiveRBF(samples, 8, …)`).
const ADAPTIVE_ALPHA: f64 = 8.0;
/// The adaptive RBF's distance filter (OpenLIME's `beta`).
const ADAPTIVE_BETA: f64 = 2.0;
/// Relight drops Gaussian weights below this after the first normalisation.
const GAUSSIAN_CUT: f64 = 0.001;

impl SampledBasis {
    /// An RBF basis over the capture's `lights`, `terms` terms per channel, `table` as
    /// [`Self::table`] describes; interpolated by Relight's Gaussian of width `sigma`.
    pub fn rbf(lights: Vec<[f32; 3]>, sigma: f32, terms: usize, table: Vec<f32>) -> Result<Self, ModelError> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(ModelError::Sampled(format!("sigma {sigma} is not a positive number")));
        }
        if lights.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ModelError::Sampled("a sample light is not a finite direction".into()));
        }
        Self::checked(Interpolation::Gaussian { sigma }, lights.len(), lights, terms, table)
    }

    /// A bilinear basis over a `resolution` × `resolution` octahedral grid.
    pub fn bilinear(resolution: u32, terms: usize, table: Vec<f32>) -> Result<Self, ModelError> {
        if !(2..=1024).contains(&resolution) {
            return Err(ModelError::Sampled(format!("a grid of resolution {resolution} (2 to 1024 are used)")));
        }
        let samples = resolution as usize * resolution as usize;
        Self::checked(Interpolation::Bilinear { resolution }, samples, Vec::new(), terms, table)
    }

    fn checked(
        interpolation: Interpolation,
        samples: usize,
        lights: Vec<[f32; 3]>,
        terms: usize,
        table: Vec<f32>,
    ) -> Result<Self, ModelError> {
        if samples == 0 {
            return Err(ModelError::Sampled("no sample lights".into()));
        }
        if !(1..=MAX_TERMS).contains(&terms) {
            return Err(ModelError::Sampled(format!("{terms} terms (1 to {MAX_TERMS} are supported)")));
        }
        if table.len() != samples * 3 * terms {
            return Err(ModelError::Sampled(format!(
                "{} weights for {samples} samples × 3 channels × {terms} terms",
                table.len()
            )));
        }
        if table.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Sampled("a weight is not a finite number".into()));
        }
        Ok(Self { interpolation, lights, terms, table })
    }

    /// The same basis blended by another RBF rule (bilinear bases keep theirs).
    pub fn with_interpolation(mut self, interpolation: Interpolation) -> Self {
        let rbf = !matches!(self.interpolation, Interpolation::Bilinear { .. });
        if rbf && !matches!(interpolation, Interpolation::Bilinear { .. }) {
            self.interpolation = interpolation;
        }
        self
    }

    /// How the samples are blended.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The RBF sample lights (empty for bilinear).
    pub fn lights(&self) -> &[[f32; 3]] {
        &self.lights
    }

    /// Terms per channel.
    pub fn terms(&self) -> usize {
        self.terms
    }

    /// How many sample lights there are.
    pub fn samples(&self) -> usize {
        self.table.len() / (3 * self.terms)
    }

    /// The weights at the samples, `[(sample · 3 + channel) · terms + term]`.
    pub fn table(&self) -> &[f32] {
        &self.table
    }

    /// The sample lights that take part for `light`, with their blend factors (summing to 1).
    pub fn blend(&self, light: Light) -> Vec<(usize, f32)> {
        let [x, y, z] = light.direction().map(f64::from);
        match self.interpolation {
            Interpolation::Gaussian { sigma } => {
                let radius = 1.0 / (f64::from(sigma) * f64::from(sigma));
                let w: Vec<f64> = self.lights.iter().map(|l| (-radius * distance2(l, [x, y, z])).exp()).collect();
                let total: f64 = w.iter().sum();
                if total <= 0.0 || !total.is_finite() {
                    return self.nearest(x, y, z);
                }
                let kept: Vec<(usize, f64)> =
                    w.iter().enumerate().map(|(i, w)| (i, w / total)).filter(|(_, w)| *w > GAUSSIAN_CUT).collect();
                let again: f64 = kept.iter().map(|(_, w)| w).sum();
                if again <= 0.0 {
                    return self.nearest(x, y, z);
                }
                kept.into_iter().map(|(i, w)| (i, (w / again) as f32)).collect()
            }
            Interpolation::Adaptive => {
                let d: Vec<f64> = self.lights.iter().map(|l| distance2(l, [x, y, z]).sqrt()).collect();
                let (num, den) = d.iter().fold((0.0, 0.0), |(n, m), &d| {
                    let w = (-ADAPTIVE_BETA * d).exp();
                    (n + d * w, m + w)
                });
                let mean = num / den;
                if mean.is_nan() || mean <= 0.0 {
                    // The light is on a sample: that sample alone.
                    return self.nearest(x, y, z);
                }
                let epsilon = ADAPTIVE_ALPHA / mean;
                let w: Vec<f64> = d.iter().map(|d| (-epsilon * d * d).exp()).collect();
                let total: f64 = w.iter().sum();
                if total <= 0.0 || !total.is_finite() {
                    return self.nearest(x, y, z);
                }
                w.iter().enumerate().map(|(i, w)| (i, (w / total) as f32)).filter(|(_, w)| *w > 0.0).collect()
            }
            Interpolation::Bilinear { resolution } => {
                let res = f64::from(resolution);
                let s = x.abs() + y.abs() + z.abs();
                let gx = ((x + y) / s + 1.0) / 2.0 * (res - 1.0);
                let gy = ((y - x) / s + 1.0) / 2.0 * (res - 1.0);
                let sx = gx.floor().clamp(0.0, res - 2.0);
                let sy = gy.floor().clamp(0.0, res - 2.0);
                let (dx, dy) = (gx - sx, gy - sy);
                let at = |i: f64, j: f64| (i as usize) + (j as usize) * resolution as usize;
                vec![
                    (at(sx, sy), ((1.0 - dx) * (1.0 - dy)) as f32),
                    (at(sx + 1.0, sy), (dx * (1.0 - dy)) as f32),
                    (at(sx, sy + 1.0), ((1.0 - dx) * dy) as f32),
                    (at(sx + 1.0, sy + 1.0), (dx * dy) as f32),
                ]
            }
        }
    }

    fn nearest(&self, x: f64, y: f64, z: f64) -> Vec<(usize, f32)> {
        let best = (0..self.lights.len())
            .min_by(|&a, &b| distance2(&self.lights[a], [x, y, z]).total_cmp(&distance2(&self.lights[b], [x, y, z])));
        best.map(|i| vec![(i, 1.0)]).unwrap_or_default()
    }

    /// The weights of every term for each colour channel under `light`.
    pub fn weights(&self, light: Light) -> [Weights; 3] {
        let mut out = [Weights::zero(self.terms); 3];
        for (sample, f) in self.blend(light) {
            for (c, w) in out.iter_mut().enumerate() {
                let row = &self.table[(sample * 3 + c) * self.terms..][..self.terms];
                w.accumulate(row, f);
            }
        }
        out
    }
}

fn distance2(l: &[f32; 3], p: [f64; 3]) -> f64 {
    l.iter().zip(p).map(|(a, b)| (f64::from(*a) - b).powi(2)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(n: usize) -> Vec<[f32; 3]> {
        (0..n)
            .map(|i| {
                let a = i as f32 * std::f32::consts::TAU / n as f32;
                let (r, z) = (0.6f32, 0.8f32);
                [r * a.cos(), r * a.sin(), z]
            })
            .collect()
    }

    #[test]
    fn at_a_sample_light_the_gaussian_gives_that_sample() {
        // Term 0 of channel c at sample i is i + 10c: the blend must pick sample 3 alone.
        let lights = ring(12);
        let table: Vec<f32> = (0..12).flat_map(|i| (0..3).map(move |c| (i + 10 * c) as f32)).collect();
        let basis = SampledBasis::rbf(lights.clone(), 0.05, 1, table).unwrap();
        let [x, y, z] = lights[3];
        let w = basis.weights(Light::from_direction(x, y, z));
        for (c, w) in w.iter().enumerate() {
            assert!((w.as_slice()[0] - (3 + 10 * c) as f32).abs() < 1e-3, "channel {c}: {:?}", w.as_slice());
        }
    }

    #[test]
    fn blends_sum_to_one() {
        let lights = ring(20);
        let table = vec![1.0; 20 * 3 * 2];
        let gaussian = SampledBasis::rbf(lights, 0.3, 2, table).unwrap();
        let adaptive = gaussian.clone().with_interpolation(Interpolation::Adaptive);
        let grid = SampledBasis::bilinear(8, 2, vec![1.0; 64 * 3 * 2]).unwrap();
        for light in [Light::new(0.1, 0.2), Light::new(-0.7, 0.1), Light::OVERHEAD, Light::new(0.0, -0.99)] {
            for b in [&gaussian, &adaptive, &grid] {
                let sum: f32 = b.blend(light).iter().map(|(_, w)| w).sum();
                assert!((sum - 1.0).abs() < 1e-4, "{:?}: {sum}", b.interpolation());
                assert!(b.blend(light).iter().all(|(i, _)| *i < b.samples()));
            }
        }
    }

    #[test]
    fn bilinear_overhead_is_the_grid_centre() {
        // Overhead (0, 0, 1) maps to the middle of the grid: with resolution 3 that is sample 4.
        let table: Vec<f32> = (0..9).flat_map(|i| [i as f32; 3]).collect();
        let grid = SampledBasis::bilinear(3, 1, table).unwrap();
        let w = grid.weights(Light::OVERHEAD);
        assert!((w[0].as_slice()[0] - 4.0).abs() < 1e-5, "{:?}", w[0].as_slice());
    }

    #[test]
    fn bad_tables_are_refused() {
        assert!(SampledBasis::rbf(ring(4), 0.1, 2, vec![0.0; 5]).is_err());
        assert!(SampledBasis::rbf(ring(4), -1.0, 1, vec![0.0; 12]).is_err());
        assert!(SampledBasis::bilinear(1, 1, vec![0.0; 3]).is_err());
        assert!(SampledBasis::rbf(ring(4), 0.1, 1, vec![f32::NAN; 12]).is_err());
    }
}
