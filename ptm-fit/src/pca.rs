//! Fitting Relight's PCA bases, `rbf` and `bilinear`, as RelightLab builds them.
//!
//! Each pixel's photographs form one vector: R, G, B under every sample light. The mean of these
//! vectors over the image and their principal components (the eigenvectors of their covariance
//! with the largest eigenvalues) become the light weights of a [`SampledBasis`]; each pixel keeps
//! only its projections onto the components, one byte plane per component. Under a new light
//! the weights are interpolated over the sample lights, so rendering stays a weighted sum of
//! planes and every effect's kernel runs these maps unchanged.
//!
//! - `rbf`: the samples are the capture's own lights (those not held out); renders blend them
//!   by Relight's Gaussian of width σ.
//! - `bilinear`: the photographs are first resampled onto an octahedral grid of resolution²
//!   light directions (each grid light a Gaussian blend of the nearby photographs), and the PCA
//!   runs on the grid; renders blend the four surrounding grid lights.

use nalgebra::{DMatrix, SymmetricEigen};
use ptm_core::{
    Basis, Layout, Light, MAX_TERMS, MapParts, QuantConvention, Quantisation, ReflectanceMap, SampledBasis, SourceInfo,
    zeroed_planes,
};
use rayon::prelude::*;

use crate::{Capture, FitError, Fitted};

/// Which sampled basis to fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PcaKind {
    /// Radial basis functions over the capture's lights, blended with width `sigma`.
    Rbf {
        /// The Gaussian's width (Relight's `sigma`). `None` chooses it from the capture by
        /// leave-one-out (each photograph predicted from the others): RelightLab's fixed 0.125
        /// is meant for about 100 lights and blocks sparser captures into patches.
        sigma: Option<f32>,
    },
    /// An rbf map whose sample rows are not the photographs themselves but the rows whose
    /// Gaussian blend reproduces the photographs at their lights (docs/rti-formats.md): the
    /// same file format, rendered exactly by Relight's renderer (and by OpenLIME's shader
    /// with the Gaussian), far better between lights; OpenLIME's adaptive RBF, which ignores
    /// σ, does not render such rows faithfully.
    RbfInterpolating {
        /// The Gaussian's width; `None` chooses it by 8-fold cross-validation.
        sigma: Option<f32>,
    },
    /// An octahedral grid of `resolution` × `resolution` sample lights.
    Bilinear {
        /// Grid side (RelightLab's default is 8).
        resolution: u32,
    },
}

/// What [`fit_pca`] builds.
#[derive(Clone, Debug, PartialEq)]
pub struct PcaOptions {
    /// rbf or bilinear.
    pub kind: PcaKind,
    /// Principal components kept, one byte plane each (RelightLab's default is 9 for rbf).
    pub planes: usize,
    /// Indices of photographs left out of the fit.
    pub held_out: Vec<usize>,
}

impl Default for PcaOptions {
    /// An rbf map of 9 planes with σ chosen from the capture.
    fn default() -> Self {
        Self { kind: PcaKind::Rbf { sigma: None }, planes: 9, held_out: Vec::new() }
    }
}

/// Photographs (by index among those used) and their factors, summing to 1.
type Blend = Vec<(usize, f32)>;

/// The most pixels whose vectors enter the covariance; larger images are sampled evenly.
const COVARIANCE_PIXELS: usize = 1 << 16;

/// Fits a PCA map to the capture (the photographs not in `held_out`).
pub fn fit_pca(capture: &Capture, options: &PcaOptions) -> Result<Fitted, FitError> {
    let used: Vec<usize> = (0..capture.photos().len()).filter(|i| !options.held_out.contains(i)).collect();
    let name = match options.kind {
        PcaKind::Rbf { .. } | PcaKind::RbfInterpolating { .. } => "rbf",
        PcaKind::Bilinear { .. } => "bilinear",
    };
    if options.planes == 0 || options.planes >= MAX_TERMS {
        return Err(FitError::UnsupportedBasis(format!(
            "{name} with {} planes (1 to {})",
            options.planes,
            MAX_TERMS - 1
        )));
    }
    let needed = options.planes.div_ceil(3).max(3);
    if used.len() < needed {
        return Err(FitError::TooFewLights { count: used.len(), needed, basis: name.into() });
    }
    let lights: Vec<[f32; 3]> = used.iter().map(|&i| capture.photos()[i].light.direction()).collect();
    let photos: Vec<&[u8]> = used.iter().map(|&i| capture.photos()[i].pixels.as_slice()).collect();
    // The Gaussian's width: the rbf map's own σ, and for bilinear the prior of the grid's
    // resampling (as in RelightLab, where both are the builder's `sigma`).
    let sigma = match options.kind {
        PcaKind::Rbf { sigma: Some(s) } | PcaKind::RbfInterpolating { sigma: Some(s) } => s,
        PcaKind::RbfInterpolating { sigma: None } => choose_interpolating_sigma(&photos, &lights),
        _ => choose_sigma(&photos, &lights),
    };
    // The sample lights and, for each, its blend of the used photographs.
    let (samples, resample): (Vec<[f32; 3]>, Option<Vec<Blend>>) = match options.kind {
        PcaKind::Rbf { .. } => (lights.clone(), None),
        PcaKind::RbfInterpolating { .. } => {
            let map = interpolating_map(&lights, &lights, sigma, RIDGE);
            let blends = (0..lights.len())
                .map(|r| {
                    (0..lights.len()).filter(|&c| map[(r, c)].abs() > 1e-7).map(|c| (c, map[(r, c)] as f32)).collect()
                })
                .collect();
            (lights.clone(), Some(blends))
        }
        PcaKind::Bilinear { resolution } => {
            let grid = octahedral_grid(resolution);
            let blends = resample_map(&lights, &grid, resolution, sigma, REGULARISATION);
            (grid, Some(blends))
        }
    };
    let dims = samples.len() * 3;
    let pixels = capture.pixel_count();
    // One pixel's vector: R, G, B under every sample light, on the 0..255 scale.
    let vector = |i: usize, out: &mut [f64]| match &resample {
        None => {
            for (s, photo) in photos.iter().enumerate() {
                for c in 0..3 {
                    out[s * 3 + c] = f64::from(photo[i * 3 + c]);
                }
            }
        }
        Some(blends) => {
            for (s, blend) in blends.iter().enumerate() {
                for c in 0..3 {
                    out[s * 3 + c] = blend.iter().map(|&(p, w)| f64::from(w) * f64::from(photos[p][i * 3 + c])).sum();
                }
            }
        }
    };
    let stride = pixels.div_ceil(COVARIANCE_PIXELS).max(1);
    let chosen: Vec<usize> = (0..pixels).step_by(stride).collect();
    let (sum, outer) = chosen
        .par_chunks(1024)
        .map(|chunk| {
            let mut v = vec![0.0; dims];
            let mut sum = vec![0.0; dims];
            let mut outer = DMatrix::<f64>::zeros(dims, dims);
            for &i in chunk {
                vector(i, &mut v);
                let col = nalgebra::DVector::from_column_slice(&v);
                outer.ger(1.0, &col, &col, 1.0);
                for (s, x) in sum.iter_mut().zip(&v) {
                    *s += x;
                }
            }
            (sum, outer)
        })
        .reduce(
            || (vec![0.0; dims], DMatrix::zeros(dims, dims)),
            |(mut s1, o1), (s2, o2)| {
                for (a, b) in s1.iter_mut().zip(&s2) {
                    *a += b;
                }
                (s1, o1 + o2)
            },
        );
    let count = chosen.len() as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
    let m = nalgebra::DVector::from_column_slice(&mean);
    let covariance = outer / count - &m * m.transpose();
    let eigen = SymmetricEigen::new(covariance);
    let mut order: Vec<usize> = (0..dims).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let planes = options.planes.min(dims);
    let components: Vec<Vec<f64>> =
        order[..planes].iter().map(|&k| eigen.eigenvectors.column(k).iter().copied().collect()).collect();
    // Project every pixel: one value per component.
    let mut values = zeroed_planes::<f32>(planes, pixels);
    let rows: Vec<Vec<f32>> = (0..pixels)
        .into_par_iter()
        .map_init(
            || vec![0.0; dims],
            |v, i| {
                vector(i, v);
                components
                    .iter()
                    .map(|e| e.iter().zip(v.iter()).zip(&mean).map(|((e, x), m)| e * (x - m)).sum::<f64>() as f32)
                    .collect()
            },
        )
        .collect();
    for (i, row) in rows.into_iter().enumerate() {
        for (p, v) in row.into_iter().enumerate() {
            values[p][i] = v;
        }
    }
    // Quantise each plane over its own range (value = byte · scale + 255 · bias).
    let terms = planes + 1;
    let (mut scale, mut bias) = (vec![0.0], vec![1.0 / 255.0]);
    let mut coefficients = vec![vec![0u8; pixels]];
    for plane in &values {
        let (lo, hi) = plane.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
        let step = ((hi - lo) / 255.0).max(1e-6);
        scale.push(step);
        bias.push(lo / 255.0);
        coefficients.push(plane.iter().map(|&v| ((v - lo) / step).round().clamp(0.0, 255.0) as u8).collect());
    }
    let mut table = vec![0.0f32; samples.len() * 3 * terms];
    for s in 0..samples.len() {
        for c in 0..3 {
            let row = &mut table[(s * 3 + c) * terms..][..terms];
            row[0] = mean[s * 3 + c] as f32;
            for (p, e) in components.iter().enumerate() {
                row[p + 1] = e[s * 3 + c] as f32;
            }
        }
    }
    let sampled = match options.kind {
        PcaKind::Rbf { .. } | PcaKind::RbfInterpolating { .. } => SampledBasis::rbf(samples, sigma, terms, table)?,
        PcaKind::Bilinear { resolution } => SampledBasis::bilinear(resolution, terms, table)?,
    };
    let map = ReflectanceMap::new_sampled(
        MapParts {
            width: capture.width(),
            height: capture.height(),
            basis: Basis::Sampled { terms: terms as u8 },
            layout: Layout::Rgb,
            quantisation: Quantisation::per_plane(QuantConvention::UnitScaleBias, 1, scale, bias),
            coefficients,
            albedo: Vec::new(),
            source: SourceInfo {
                format: format!("fitted {name} ({planes} PCA planes)"),
                version: String::new(),
                details: vec![
                    ("sample lights".into(), samples_text(&sampled)),
                    ("sigma".into(), sigma_text(sigma, options.kind)),
                ],
            },
        },
        sampled,
    )?;
    Ok(Fitted { map, condition: 1.0, kept_floats: true, warnings: Vec::new(), rejected: Default::default() })
}

fn samples_text(s: &SampledBasis) -> String {
    format!("{} ({:?})", s.samples(), s.interpolation())
}

fn sigma_text(sigma: f32, kind: PcaKind) -> String {
    match kind {
        PcaKind::Rbf { sigma: Some(_) } => format!("{sigma} (given)"),
        PcaKind::Rbf { sigma: None } => format!("{sigma:.3} (chosen by leave-one-out)"),
        PcaKind::Bilinear { .. } => format!("{sigma:.3} (the resampling's prior, chosen by leave-one-out)"),
        PcaKind::RbfInterpolating { sigma: Some(_) } => format!("{sigma} (given; interpolating rows)"),
        PcaKind::RbfInterpolating { sigma: None } => {
            format!("{sigma:.3} (chosen by cross-validation; interpolating rows)")
        }
    }
}

/// RelightLab's weight of the prior in the bilinear resampling (`regularization`; its comment
/// gives 0.1 as the original value).
const REGULARISATION: f64 = 0.1;

/// The most pixels [`choose_sigma`] predicts per photograph.
const SIGMA_PIXELS: usize = 1024;

/// The widths [`choose_sigma`] tries: 0.03 to about 1.2, each 1.2 times the last.
fn sigma_candidates() -> impl Iterator<Item = f32> {
    (0..21).map(|k| 0.03 * 1.2f32.powi(k))
}

/// Relight's Gaussian blend of `lights` for `target` (`Rti::lightWeightsRbf`): normalised
/// exp(−d²/σ²), factors at or below `cut` dropped and the rest normalised again; the nearest
/// light alone when every factor underflows (far from all lights with a small σ).
fn relight_gaussian(lights: &[[f32; 3]], target: [f32; 3], sigma: f32, cut: f64, skip: Option<usize>) -> Blend {
    let d2 = |l: &[f32; 3]| l.iter().zip(target).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>();
    let radius = 1.0 / f64::from(sigma).powi(2);
    let w: Vec<f64> =
        lights.iter().enumerate().map(|(i, l)| if Some(i) == skip { 0.0 } else { (-radius * d2(l)).exp() }).collect();
    let total: f64 = w.iter().sum();
    if total > 0.0 && total.is_finite() {
        let kept: Vec<(usize, f64)> =
            w.iter().enumerate().map(|(i, w)| (i, w / total)).filter(|(_, w)| *w > cut).collect();
        let again: f64 = kept.iter().map(|(_, w)| w).sum();
        if again > 0.0 {
            return kept.into_iter().map(|(i, w)| (i, (w / again) as f32)).collect();
        }
    }
    let nearest = (0..lights.len())
        .filter(|&i| Some(i) != skip)
        .min_by(|&a, &b| d2(&lights[a]).total_cmp(&d2(&lights[b])))
        .unwrap_or(0);
    vec![(nearest, 1.0)]
}

/// The Gaussian width that best predicts each photograph from the others: for every candidate
/// σ, each photograph is rendered by Relight's Gaussian blend of the remaining ones (on up to
/// [`SIGMA_PIXELS`] pixels) and the σ of least squared error wins. Leaving one light out
/// doubles the gap around it, so the choice leans a little wide, which costs less than a σ
/// that makes renders jump from one photograph to the next.
pub(crate) fn choose_sigma(photos: &[&[u8]], lights: &[[f32; 3]]) -> f32 {
    let pixels = photos.first().map_or(0, |p| p.len() / 3);
    let stride = pixels.div_ceil(SIGMA_PIXELS).max(1);
    let values: Vec<Vec<f32>> =
        photos.iter().map(|p| p.chunks_exact(3).step_by(stride).flatten().map(|&v| f32::from(v)).collect()).collect();
    let error = |sigma: f32| -> f64 {
        (0..lights.len())
            .into_par_iter()
            .map(|j| {
                let blend = relight_gaussian(lights, lights[j], sigma, GAUSSIAN_CUT, Some(j));
                let mut predicted = vec![0.0f32; values[j].len()];
                for &(i, w) in &blend {
                    for (p, v) in predicted.iter_mut().zip(&values[i]) {
                        *p += w * v;
                    }
                }
                predicted.iter().zip(&values[j]).map(|(p, v)| f64::from(p - v).powi(2)).sum::<f64>()
            })
            .sum()
    };
    if lights.len() < 2 {
        return 0.125;
    }
    sigma_candidates().map(|s| (s, error(s))).min_by(|a, b| a.1.total_cmp(&b.1)).map_or(0.125, |(s, _)| s)
}

/// The ridge of [`interpolating_map`]: small against the blend matrix's entries (up to 1), so
/// the rows interpolate, large enough to keep them bounded where lights crowd.
const RIDGE: f64 = 1e-3;

/// The rows of an rbf map that interpolate: with Λ the Gaussian blend (Relight's, with its
/// cut) of the `samples` at each of the `lights`, the rows T minimise |Λ·T − F|² + k·|T − F|²
/// for the photographs F at those lights, so T = (ΛᵀΛ + kI)⁻¹ (Λᵀ + kI) · F. The result maps
/// photographs to rows (row r = Σ_c map[r, c] · photograph c). For a σ near the lights'
/// spacing Relight's own blend of these rows at a photograph's light gives that photograph
/// back (up to the ridge; wider σ trade exactness for smoothness), and between lights it
/// follows the photographs smoothly instead of jumping from one to the next.
pub(crate) fn interpolating_map(lights: &[[f32; 3]], samples: &[[f32; 3]], sigma: f32, k: f64) -> DMatrix<f64> {
    let (n, s) = (lights.len(), samples.len());
    let mut lambda = DMatrix::<f64>::zeros(n, s);
    for (j, l) in lights.iter().enumerate() {
        for (i, w) in relight_gaussian(samples, *l, sigma, GAUSSIAN_CUT, None) {
            lambda[(j, i)] = f64::from(w);
        }
    }
    let mut prior = DMatrix::<f64>::zeros(s, n);
    for i in 0..s.min(n) {
        prior[(i, i)] = k;
    }
    let normal = lambda.transpose() * &lambda + DMatrix::<f64>::identity(s, s) * k;
    let rhs = lambda.transpose() + prior;
    normal.lu().solve(&rhs).unwrap_or_else(|| DMatrix::identity(s, n))
}

/// The σ for interpolating rows: 8-fold cross-validation (every 8th light left out in turn,
/// rows solved from the others, the left-out photographs predicted by their blend) over the
/// widths of [`sigma_candidates`] from 0.1 up, on up to [`SIGMA_PIXELS`] pixels.
fn choose_interpolating_sigma(photos: &[&[u8]], lights: &[[f32; 3]]) -> f32 {
    let pixels = photos.first().map_or(0, |p| p.len() / 3);
    let stride = pixels.div_ceil(SIGMA_PIXELS).max(1);
    let values: Vec<Vec<f64>> =
        photos.iter().map(|p| p.chunks_exact(3).step_by(stride).flatten().map(|&v| f64::from(v)).collect()).collect();
    let folds = 8.min(lights.len());
    if folds < 2 {
        return 0.3;
    }
    let error = |sigma: f32| -> f64 {
        (0..folds)
            .into_par_iter()
            .map(|f| {
                let train: Vec<usize> = (0..lights.len()).filter(|i| i % folds != f).collect();
                let ls: Vec<[f32; 3]> = train.iter().map(|&i| lights[i]).collect();
                let map = interpolating_map(&ls, &ls, sigma, RIDGE);
                let len = values[0].len();
                let rows: Vec<Vec<f64>> = (0..ls.len())
                    .map(|r| {
                        let mut row = vec![0.0; len];
                        for (c, &i) in train.iter().enumerate() {
                            let w = map[(r, c)];
                            for (o, v) in row.iter_mut().zip(&values[i]) {
                                *o += w * v;
                            }
                        }
                        row
                    })
                    .collect();
                (0..lights.len())
                    .filter(|i| i % folds == f)
                    .map(|j| {
                        let blend = relight_gaussian(&ls, lights[j], sigma, GAUSSIAN_CUT, None);
                        (0..len)
                            .map(|p| {
                                let predicted: f64 = blend.iter().map(|&(r, w)| f64::from(w) * rows[r][p]).sum();
                                (predicted.clamp(0.0, 255.0) - values[j][p]).powi(2)
                            })
                            .sum::<f64>()
                    })
                    .sum::<f64>()
            })
            .sum()
    };
    sigma_candidates()
        .filter(|&s| s >= 0.1)
        .map(|s| (s, error(s)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0.3, |(s, _)| s)
}

/// Relight's renderer drops Gaussian factors at or below this after the first normalisation.
const GAUSSIAN_CUT: f64 = 0.001;

/// RelightLab's resampling of the photographs onto the bilinear grid
/// (`RtiBuilder::buildResampleMap`): the grid values x are those whose bilinear interpolation
/// at the photographs' lights best matches the photographs b, held near the Gaussian blend
/// x₀ = B·b where no photograph decides them: minimise |A·x − b|² + k·|x − x₀|², so
/// x = (B + (AᵀA + kI)⁻¹ Aᵀ (I − A·B)) · b. A holds each light's four bilinear factors on the
/// grid, B the Gaussian blend of the photographs at each node (factors ≤ 0.005 dropped, as
/// RelightLab does); factors of the result at or below 0.005 in size are dropped too.
fn resample_map(lights: &[[f32; 3]], grid: &[[f32; 3]], resolution: u32, sigma: f32, k: f64) -> Vec<Blend> {
    let (g, n) = (grid.len(), lights.len());
    let mut b = DMatrix::<f64>::zeros(g, n);
    for (node, target) in grid.iter().enumerate() {
        for (i, w) in relight_gaussian(lights, *target, sigma, 0.005, None) {
            b[(node, i)] = f64::from(w);
        }
    }
    let grid_basis = SampledBasis::bilinear(resolution, 1, vec![0.0; g * 3]).expect("a grid of 2 or more");
    let mut a = DMatrix::<f64>::zeros(n, g);
    for (l, d) in lights.iter().enumerate() {
        for (node, w) in grid_basis.blend(Light::from_direction(d[0], d[1], d[2])) {
            a[(l, node)] += f64::from(w);
        }
    }
    let normal = a.transpose() * &a + DMatrix::<f64>::identity(g, g) * k;
    let inverse = normal.try_inverse().unwrap_or_else(|| DMatrix::identity(g, g) / k);
    let map = &b + inverse * (a.transpose() * (DMatrix::<f64>::identity(n, n) - &a * &b));
    (0..g)
        .map(|node| {
            let row: Blend =
                (0..n).filter(|&i| map[(node, i)].abs() > 0.005).map(|i| (i, map[(node, i)] as f32)).collect();
            if row.is_empty() { relight_gaussian(lights, grid[node], sigma, 0.005, None) } else { row }
        })
        .collect()
}

/// The grid lights of Relight's bilinear basis: node (i, j) at x = 2i/(res − 1) − 1,
/// y = 2j/(res − 1) − 1 of the 45°-rotated octahedral map, turned back into a direction
/// (lx = (x − y)/2, ly = (x + y)/2, lz = 1 − |lx| − |ly|, clamped to the horizon, normalised).
pub fn octahedral_grid(resolution: u32) -> Vec<[f32; 3]> {
    let last = (resolution as f32 - 1.0).max(1.0);
    let mut out = Vec::with_capacity(resolution as usize * resolution as usize);
    for j in 0..resolution {
        for i in 0..resolution {
            let (x, y) = (2.0 * i as f32 / last - 1.0, 2.0 * j as f32 / last - 1.0);
            let (lx, ly) = ((x - y) / 2.0, (x + y) / 2.0);
            let lz = (1.0 - lx.abs() - ly.abs()).max(0.0);
            let light = Light::from_direction(lx, ly, lz);
            out.push(light.direction());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{render_capture, spread_lights};
    use crate::{FitOptions, assess, fit};

    /// A shiny-ish surface: a PTM-like diffuse part plus a tight highlight that PTMs cannot hold.
    fn capture(lights: &[Light]) -> Capture {
        let map = ptm_core::synthetic::from_normals(
            24,
            16,
            |x, y| {
                let (u, v) = ((x as f32 - 12.0) / 20.0, (8.0 - y as f32) / 20.0);
                [u, v, (1.0 - u * u - v * v).sqrt()]
            },
            |x, y| [120 + x as u8 * 3, 90 + y as u8 * 4, 150],
        )
        .unwrap();
        render_capture(&map, lights)
    }

    #[test]
    fn rbf_fit_reproduces_its_capture() {
        let lights = spread_lights(36, 0.3);
        let capture = capture(&lights);
        let options = PcaOptions { kind: PcaKind::Rbf { sigma: Some(0.05) }, planes: 9, held_out: Vec::new() };
        let fitted = fit_pca(&capture, &options).unwrap();
        assert_eq!(fitted.map.basis(), Basis::Sampled { terms: 10 });
        assert!(fitted.map.sampled().is_some());
        // With a narrow Gaussian each capture light is rendered from its own sample: the PCA of
        // a smooth surface with 9 planes holds it within a few levels.
        let report = assess(&capture, &fitted.map, &[]);
        let rmse = report.fitted.unwrap().rmse;
        assert!(rmse < 3.0, "rmse {rmse}");
    }

    #[test]
    fn held_out_lights_are_predicted_by_both_bases() {
        let lights = spread_lights(40, 0.3);
        let capture = capture(&lights);
        let held: Vec<usize> = (0..40).step_by(5).collect();
        let rbf =
            fit_pca(&capture, &PcaOptions { kind: PcaKind::Rbf { sigma: None }, planes: 9, held_out: held.clone() })
                .unwrap();
        let bln = fit_pca(
            &capture,
            &PcaOptions { kind: PcaKind::Bilinear { resolution: 8 }, planes: 9, held_out: held.clone() },
        )
        .unwrap();
        let ptm = fit(&capture, &FitOptions { held_out: held.clone(), ..FitOptions::default() }, None).unwrap();
        for (name, map) in [("rbf", &rbf.map), ("bilinear", &bln.map), ("ptm", &ptm.map)] {
            let psnr = assess(&capture, map, &held).held_out.unwrap().psnr;
            // A smooth diffuse surface: every basis predicts unseen lights well (bilinear, whose
            // grid is resampled from the photographs, measured 28.0 dB here, the others more).
            assert!(psnr > 25.0, "{name}: held-out PSNR {psnr}");
        }
    }

    #[test]
    fn interpolating_rows_give_the_photographs_back_and_predict_better() {
        // At the capture's own lights Relight's blend of the solved rows is the photographs
        // (for a σ near the lights' spacing; wider ones trade exactness for smoothness) ...
        let lights = spread_lights(40, 0.3);
        let dirs: Vec<[f32; 3]> = lights.iter().map(|l| l.direction()).collect();
        let map = interpolating_map(&dirs, &dirs, 0.2, RIDGE);
        for (j, d) in dirs.iter().enumerate() {
            let blend = relight_gaussian(&dirs, *d, 0.2, GAUSSIAN_CUT, None);
            // Σ_r λ_r(l_j) · map[r, c] is the factor of photograph c in the render at l_j.
            for c in 0..dirs.len() {
                let f: f64 = blend.iter().map(|&(r, w)| f64::from(w) * map[(r, c)]).sum();
                let want = if c == j { 1.0 } else { 0.0 };
                assert!((f - want).abs() < 0.02, "light {j}, photograph {c}: {f}");
            }
        }
        // ... and on held-out lights it beats the photographs as rows.
        let capture = capture(&lights);
        let held: Vec<usize> = (0..40).step_by(5).collect();
        let score = |kind| {
            let fitted = fit_pca(&capture, &PcaOptions { kind, planes: 9, held_out: held.clone() }).unwrap();
            assess(&capture, &fitted.map, &held).held_out.unwrap().psnr
        };
        let (plain, solved) = (score(PcaKind::Rbf { sigma: None }), score(PcaKind::RbfInterpolating { sigma: None }));
        assert!(solved > plain + 3.0, "interpolating {solved:.1} dB, photographs as rows {plain:.1} dB");
    }

    #[test]
    fn the_grid_covers_the_hemisphere_and_its_centre_is_overhead() {
        let grid = octahedral_grid(9);
        assert_eq!(grid.len(), 81);
        assert!(grid.iter().all(|d| d[2] >= 0.0 && (d.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-4));
        assert!((grid[40][2] - 1.0).abs() < 1e-5, "{:?}", grid[40]);
    }

    #[test]
    fn too_few_lights_or_planes_are_refused() {
        let capture = capture(&spread_lights(4, 0.3));
        let many = PcaOptions { planes: 40, ..PcaOptions::default() };
        assert!(matches!(fit_pca(&capture, &many), Err(FitError::UnsupportedBasis(_))));
        let held = PcaOptions { held_out: vec![0, 1, 2], ..PcaOptions::default() };
        assert!(matches!(fit_pca(&capture, &held), Err(FitError::TooFewLights { .. })));
    }
}
