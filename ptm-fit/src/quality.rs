//! How well a map predicts the photographs: RMSE and PSNR of the map rendered under each
//! photograph's light, per photograph, over the fitted ones and over the held-out ones.
//!
//! Predictions are clamped to 0..=255, as a display would clamp them, and compared in floating
//! point with the photograph's bytes over all three channels. PSNR = 20 · log10(255 / RMSE).
//! [`float_ceiling`] scores the unquantised least-squares fit the same way: the best any
//! quantisation of that model can do, so the gap to it is what the bytes cost.

use ptm_core::{Basis, FoldedWeights, Layout, Light, ReflectanceMap, for_term_count};
use rayon::prelude::*;

use crate::fit::{Rows, band_fitter, band_rows, design_of, for_each_block};
use crate::kernel::{BLOCK, Block, SPAN, prefetch, widen};
use crate::{Capture, FitError, FitOptions};
use ptm_core::simd::{Loops, Vectors, vectorised};

/// The error of one photograph.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageQuality {
    /// The photograph's name.
    pub name: String,
    /// Whether it was left out of the fit.
    pub held_out: bool,
    /// Root mean square error over all pixels and channels, 0..255 scale.
    pub rmse: f64,
    /// Peak signal-to-noise ratio in dB (infinite for a perfect prediction).
    pub psnr: f64,
}

/// The error over a group of photographs (all their pixels and channels together).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Photographs in the group.
    pub images: usize,
    /// Root mean square error.
    pub rmse: f64,
    /// PSNR in dB.
    pub psnr: f64,
}

/// The quality report of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct QualityReport {
    /// One entry per photograph, in light-file order.
    pub images: Vec<ImageQuality>,
    /// The photographs used in the fit.
    pub fitted: Option<Summary>,
    /// The photographs left out of it.
    pub held_out: Option<Summary>,
}

/// PSNR in dB of an RMSE on the 0..255 scale.
pub fn psnr(rmse: f64) -> f64 {
    20.0 * (255.0 / rmse).log10()
}

impl QualityReport {
    /// The report of the summed squared errors of each photograph (`names`, light-file order)
    /// over `pixels` pixels.
    pub(crate) fn from_errors(names: &[&str], pixels: usize, held_out: &[usize], squared: &[f64]) -> Self {
        let samples = pixels as f64 * 3.0;
        let images = names
            .iter()
            .zip(squared)
            .enumerate()
            .map(|(i, (name, &sse))| {
                let rmse = (sse / samples).sqrt();
                ImageQuality { name: (*name).to_owned(), held_out: held_out.contains(&i), rmse, psnr: psnr(rmse) }
            })
            .collect();
        let summary = |held: bool| {
            let group: Vec<f64> =
                squared.iter().enumerate().filter(|(i, _)| held_out.contains(i) == held).map(|(_, &s)| s).collect();
            (!group.is_empty()).then(|| {
                let rmse = (group.iter().sum::<f64>() / (samples * group.len() as f64)).sqrt();
                Summary { images: group.len(), rmse, psnr: psnr(rmse) }
            })
        };
        Self { images, fitted: summary(false), held_out: summary(true) }
    }

    /// A plain-text table: one line per photograph, then the groups.
    pub fn to_text(&self) -> String {
        let mut out = String::from("photograph                         RMSE    PSNR (dB)\n");
        for q in &self.images {
            let mark = if q.held_out { " (held out)" } else { "" };
            out += &format!("{:<32} {:>7.3} {:>8.2}{mark}\n", q.name, q.rmse, q.psnr);
        }
        for (label, s) in [("fitted", self.fitted), ("held out", self.held_out)] {
            if let Some(s) = s {
                out += &format!(
                    "{:<32} {:>7.3} {:>8.2}  ({} photographs)\n",
                    format!("all {label}"),
                    s.rmse,
                    s.psnr,
                    s.images
                );
            }
        }
        out
    }
}

/// Renders `map` under each photograph's light and compares; `held_out` marks the photographs
/// that were left out of the fit.
pub fn assess(capture: &Capture, map: &ReflectanceMap, held_out: &[usize]) -> QualityReport {
    assert_eq!((map.width(), map.height()), (capture.width(), capture.height()), "map and capture sizes differ");
    let pixels = capture.pixel_count();
    let band = band_rows(capture.width()) * capture.width() as usize;
    let folds: Vec<_> =
        capture.photos().iter().map(|p| map.quantisation().fold_channels(&map.weights(p.light))).collect();
    let terms = map.basis().term_count();
    let errors: Vec<Vec<f64>> = (0..pixels.div_ceil(band))
        .into_par_iter()
        .map(|b| {
            let range = b * band..(b * band + band).min(pixels);
            let planes: Vec<&[u8]> = map.planes().iter().map(|p| &p[range.clone()]).collect();
            let colour: Vec<&[u8]> = map.albedo().iter().map(|p| &p[range.clone()]).collect();
            let photos: Vec<&[u8]> =
                capture.photos().iter().map(|p| &p.pixels[range.start * 3..range.end * 3]).collect();
            band_squared_errors(map.layout(), terms, &planes, &colour, &photos, &folds)
        })
        .collect();
    // Summed in band order, as the fit's report (fit_and_assess) does, so both agree exactly.
    let mut squared = vec![0.0f64; capture.photos().len()];
    for band_errors in errors {
        squared.iter_mut().zip(band_errors).for_each(|(s, e)| *s += e);
    }
    let names: Vec<&str> = capture.photos().iter().map(|p| p.name.as_str()).collect();
    QualityReport::from_errors(&names, pixels, held_out, &squared)
}

/// The summed squared error of each photograph's pixels (`photos[k]`: interleaved RGB of one band
/// of pixels) against the map's prediction from its bytes of the same pixels (`planes`: channel ·
/// terms + term, or one set shared by every channel; `colour`: the LRGB colour planes) under
/// the photograph's folded light (`folds[k]`, one per coefficient channel).
///
/// The prediction is the one of [`crate::synthetic`]'s `predict` (the constant plus the terms'
/// bytes times their factors, in term order), computed a block of pixels at a time so the
/// per-term loop runs across pixels and vectorises.
pub(crate) fn band_squared_errors(
    layout: Layout,
    terms: usize,
    planes: &[&[u8]],
    colour: &[&[u8]],
    photos: &[&[u8]],
    folds: &[[FoldedWeights; 3]],
) -> Vec<f64> {
    vectorised(BandErrors { layout, terms, planes, colour, photos, folds })
}

/// The arguments of [`band_squared_errors`], run in the best vector context.
struct BandErrors<'a> {
    layout: Layout,
    terms: usize,
    planes: &'a [&'a [u8]],
    colour: &'a [&'a [u8]],
    photos: &'a [&'a [u8]],
    folds: &'a [[FoldedWeights; 3]],
}

impl Loops for BandErrors<'_> {
    type Output = Vec<f64>;

    #[inline(always)]
    fn run(self, vectors: Vectors) -> Vec<f64> {
        let Self { layout, terms, planes, colour, photos, folds } = self;
        let count = planes.first().map_or(0, |p| p.len());
        let shared = planes.len() == terms;
        let sets = if layout == Layout::Rgb { 3 } else { 1 };
        let mut squared = vec![0.0f64; photos.len()];
        // The map's bytes of a span of blocks are widened once; then each photograph's bytes of
        // the span are compared as one run (see `SPAN`), block by block, so every photograph's
        // sum still adds its blocks in order.
        let np = planes.len();
        let mut span_bytes = vec![[0.0f32; BLOCK]; np * SPAN];
        let mut span_albedo = [[[0.0f32; BLOCK]; 3]; SPAN];
        let mut predicted = [[0.0f32; BLOCK]; 3];
        let mut errors = [0.0f32; BLOCK];
        let mut observed = [[0.0f32; BLOCK]; 3];
        for span_start in (0..count).step_by(SPAN * BLOCK) {
            let blocks = (SPAN * BLOCK).min(count - span_start).div_ceil(BLOCK);
            for b in 0..blocks {
                let start = span_start + b * BLOCK;
                let len = BLOCK.min(count - start);
                for (out, plane) in span_bytes[b * np..(b + 1) * np].iter_mut().zip(planes) {
                    for (o, &v) in out.iter_mut().zip(&plane[start..start + len]) {
                        *o = f32::from(v);
                    }
                }
                if layout == Layout::Lrgb {
                    for (out, plane) in span_albedo[b].iter_mut().zip(colour) {
                        for (o, &v) in out.iter_mut().zip(&plane[start..start + len]) {
                            *o = f32::from(v);
                        }
                    }
                }
            }
            let span_bytes_of = span_start * 3..(span_start + (SPAN * BLOCK).min(count - span_start)) * 3;
            prefetch(vectors, photos, span_bytes_of.clone(), 1);
            for (k, ((photo, fold), total)) in photos.iter().zip(folds).zip(&mut squared).enumerate() {
                prefetch(vectors, &photos[(k + 1).min(photos.len())..], span_bytes_of.clone(), 1);
                for b in 0..blocks {
                    let start = span_start + b * BLOCK;
                    let len = BLOCK.min(count - start);
                    let bytes = &span_bytes[b * np..(b + 1) * np];
                    let albedo = &span_albedo[b];
                    for (s, (sum, fold)) in predicted.iter_mut().zip(fold).take(sets).enumerate() {
                        let first = if shared { 0 } else { s * terms };
                        predict(&bytes[first..first + terms], fold, sum);
                    }
                    // The photograph's bytes as planes, so that the comparison runs across pixels.
                    widen(&photo[start * 3..(start + len) * 3], &mut observed);
                    // One loop per layout, so that none decides the layout per pixel.
                    match layout {
                        Layout::Lrgb => compare(&mut errors, &observed, |x| {
                            let l = predicted[0][x] / 255.0;
                            [albedo[0][x] * l, albedo[1][x] * l, albedo[2][x] * l]
                        }),
                        Layout::Rgb => compare(&mut errors, &observed, |x| [0, 1, 2].map(|c| predicted[c][x])),
                        Layout::Lum => compare(&mut errors, &observed, |x| [predicted[0][x]; 3]),
                    }
                    // Eight running sums: one sum would be a chain of dependent additions. Whole
                    // chunks first, then the tail into the first lanes (the order of
                    // `chunks(8)`): a loop over `chunks(8)` kept the lanes on the stack with a
                    // masked store per chunk, which the next chunk's load must wait for.
                    let mut lanes = [0.0f64; 8];
                    let (chunks, tail) = errors[..len].as_chunks::<8>();
                    for chunk in chunks {
                        for (lane, &e) in lanes.iter_mut().zip(chunk) {
                            *lane += f64::from(e);
                        }
                    }
                    for (lane, &e) in lanes.iter_mut().zip(tail) {
                        *lane += f64::from(e);
                    }
                    *total += lanes.iter().sum::<f64>();
                }
            }
        }
        squared
    }
}

/// `errors[x]`: the squared error of pixel x's prediction `rgb(x)` against the photograph's
/// `observed` planes, for every pixel of the block.
#[inline(always)]
fn compare(errors: &mut [f32; BLOCK], observed: &[[f32; BLOCK]; 3], rgb: impl Fn(usize) -> [f32; 3]) {
    for (x, e) in errors.iter_mut().enumerate() {
        *e = squared_error(rgb(x), [observed[0][x], observed[1][x], observed[2][x]]);
    }
}

/// The prediction of a block of pixels from their bytes (`planes`: one per term) under a folded
/// light: the terms' bytes times their factors added in term order from zero, then the
/// constant. The basis' term counts get a loop of their own, whose terms are all added within
/// one pass over the pixels instead of one pass a term.
#[inline(always)]
fn predict(planes: &[[f32; BLOCK]], fold: &FoldedWeights, out: &mut [f32; BLOCK]) {
    // Other counts reach the 16-term loop, which refuses them.
    let done = for_term_count!(planes.len(), predict_terms::<K>(planes, fold, out));
    if !done {
        out.fill(0.0);
        for (plane, &factor) in planes.iter().zip(fold.factors()) {
            for (v, &b) in out.iter_mut().zip(plane) {
                *v += b * factor;
            }
        }
        out.iter_mut().for_each(|v| *v += fold.constant);
    }
}

/// [`predict`] for `T` terms; false (nothing done) when there are not `T` planes and factors.
#[inline(always)]
fn predict_terms<const T: usize>(planes: &[[f32; BLOCK]], fold: &FoldedWeights, out: &mut [f32; BLOCK]) -> bool {
    let factors = fold.factors().get(..T).and_then(|f| <[f32; T]>::try_from(f).ok());
    let (Ok(planes), Some(factors)) = (<&[[f32; BLOCK]; T]>::try_from(planes), factors) else {
        return false;
    };
    for (x, v) in out.iter_mut().enumerate() {
        let mut sum = 0.0f32;
        for (plane, factor) in planes.iter().zip(factors) {
            sum += plane[x] * factor;
        }
        *v = sum + fold.constant;
    }
    true
}

/// Scores the unquantised least-squares fit of `options` (no bytes, no map; fitted band by band,
/// so it needs no more memory than the fit).
pub fn float_ceiling(capture: &Capture, options: &FitOptions) -> Result<QualityReport, FitError> {
    let lights: Vec<Light> = capture.photos().iter().map(|p| p.light).collect();
    let squared = float_ceiling_rows(capture, capture.width(), &lights, options)?;
    let names: Vec<&str> = capture.photos().iter().map(|p| p.name.as_str()).collect();
    Ok(QualityReport::from_errors(&names, capture.pixel_count(), &options.held_out, &squared))
}

/// The squared errors of [`float_ceiling`] for photographs handed out by `rows`.
pub(crate) fn float_ceiling_rows(
    rows: &dyn Rows,
    width: u32,
    lights: &[Light],
    options: &FitOptions,
) -> Result<Vec<f64>, FitError> {
    let (design, fitted) = design_of(lights, options)?;
    let fitted_lights: Vec<Light> = fitted.iter().map(|&i| lights[i]).collect();
    let w = width as usize;
    let band = band_rows(width) * w;
    let basis: Basis = options.basis;
    let terms = basis.term_count();
    let weights: Vec<_> = lights.iter().map(|&l| basis.weights(l)).collect();
    let mut squared = vec![0.0f64; lights.len()];
    rows.bands(&mut |_, band_height, photos| {
        let fitter = band_fitter(&design, options, &fitted, &fitted_lights, photos);
        let pixels = band_height * w;
        let errors: Vec<Vec<f64>> = (0..pixels.div_ceil(band))
            .into_par_iter()
            .map(|b| {
                let first = b * band;
                let mut sse = vec![0.0f64; photos.len()];
                let mut blocks = Block::span();
                for_each_block(&fitter, w, first, band.min(pixels - first), &mut blocks, |at, block| {
                    for ((photo, w), out) in photos.iter().zip(&weights).zip(&mut sse) {
                        let w = w.as_slice();
                        let mut sum = 0.0f64;
                        for x in 0..block.len {
                            let value = |s: usize| (0..terms).map(|j| block.coef[s * terms + j][x] * w[j]).sum::<f32>();
                            let predicted = match options.layout {
                                Layout::Lrgb => {
                                    let l = value(0) / 255.0;
                                    [0, 1, 2].map(|c| block.colour[c][x] * l)
                                }
                                _ => [value(0), value(1), value(2)],
                            };
                            let i = first + at + x;
                            let o = &photo[i * 3..i * 3 + 3];
                            let observed = [f32::from(o[0]), f32::from(o[1]), f32::from(o[2])];
                            sum += f64::from(squared_error(predicted, observed));
                        }
                        *out += sum;
                    }
                });
                sse
            })
            .collect();
        for band_errors in errors {
            squared.iter_mut().zip(band_errors).for_each(|(s, e)| *s += e);
        }
    })?;
    Ok(squared)
}

/// The squared error of a prediction, clamped to 0..=255 as a display would, summed over the
/// channels in order.
#[inline(always)]
fn squared_error(predicted: [f32; 3], observed: [f32; 3]) -> f32 {
    predicted.iter().zip(observed).map(|(p, o)| (p.clamp(0.0, 255.0) - o).powi(2)).sum()
}

#[cfg(test)]
mod tests {
    use ptm_core::{Basis, Quantisation};

    use super::*;

    /// The loops for the bases' term counts add the terms in the same order as the general
    /// loop, so they give the same bits.
    #[test]
    fn predict_for_each_term_count_matches_the_general_loop() {
        let mut rng = ptm_core::synthetic::SeededRng::new(11);
        for basis in [Basis::Ptm, Basis::Hsh { order: 2 }, Basis::Hsh { order: 3 }, Basis::Hsh { order: 4 }] {
            let terms = basis.term_count();
            let planes: Vec<[f32; BLOCK]> =
                (0..terms).map(|_| std::array::from_fn(|_| (rng.next_u64() % 256) as f32)).collect();
            let scale: Vec<f32> = (0..terms).map(|_| rng.unit() * 3.0 + 0.01).collect();
            let bias: Vec<f32> = (0..terms).map(|_| rng.unit() * 0.5).collect();
            let fold = Quantisation::unit(scale, bias)
                .fold(0, &basis.weights(ptm_core::Light::from_direction(0.3, -0.2, 0.93)));
            let mut fast = [0.0f32; BLOCK];
            predict(&planes, &fold, &mut fast);
            let mut general = [0.0f32; BLOCK];
            for (plane, &factor) in planes.iter().zip(fold.factors()) {
                for (v, &b) in general.iter_mut().zip(plane) {
                    *v += b * factor;
                }
            }
            general.iter_mut().for_each(|v| *v += fold.constant);
            assert_eq!(fast.map(f32::to_bits), general.map(f32::to_bits), "{terms} terms");
        }
    }
}
