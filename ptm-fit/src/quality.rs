//! How well a map predicts the photographs: RMSE and PSNR of the map rendered under each
//! photograph's light, per photograph, over the fitted ones and over the held-out ones.
//!
//! Predictions are clamped to 0..=255, as a display would clamp them, and compared in floating
//! point with the photograph's bytes over all three channels. PSNR = 20 · log10(255 / RMSE).
//! [`float_ceiling`] scores the unquantised least-squares fit the same way: the best any
//! quantisation of that model can do, so the gap to it is what the bytes cost.

use ptm_core::{Basis, Layout, ReflectanceMap};
use rayon::prelude::*;

use crate::fit::{band_rows, for_each_block, prepare};
use crate::kernel::{Block, Fitter};
use crate::synthetic::predict;
use crate::{Capture, FitError, FitOptions};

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
    fn from_errors(capture: &Capture, held_out: &[usize], squared: &[f64]) -> Self {
        let samples = capture.pixel_count() as f64 * 3.0;
        let images = capture
            .photos()
            .iter()
            .zip(squared)
            .enumerate()
            .map(|(i, (p, &sse))| {
                let rmse = (sse / samples).sqrt();
                ImageQuality { name: p.name.clone(), held_out: held_out.contains(&i), rmse, psnr: psnr(rmse) }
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
    let folded: Vec<_> =
        capture.photos().iter().map(|p| map.quantisation().fold_channels(&map.weights(p.light))).collect();
    let squared = (0..pixels.div_ceil(band))
        .into_par_iter()
        .map(|b| {
            let range = b * band..(b * band + band).min(pixels);
            let mut sse = vec![0.0f64; capture.photos().len()];
            for (photo, (fold, out)) in capture.photos().iter().zip(folded.iter().zip(&mut sse)) {
                let mut sum = 0.0f64;
                for i in range.clone() {
                    let observed = &photo.pixels[i * 3..i * 3 + 3];
                    let predicted = predict(map, fold, i);
                    sum += f64::from(squared_error(predicted, observed));
                }
                *out += sum;
            }
            sse
        })
        .reduce(|| vec![0.0; capture.photos().len()], add_vectors);
    QualityReport::from_errors(capture, held_out, &squared)
}

/// Scores the unquantised least-squares fit of `options` (no bytes, no map; fitted band by band,
/// so it needs no more memory than the fit).
pub fn float_ceiling(capture: &Capture, options: &FitOptions) -> Result<QualityReport, FitError> {
    let (design, photos, lights) = prepare(capture, options)?;
    let fitter = Fitter::new(&design, options.layout, photos, options.rejection.map(|r| (r, lights.as_slice())));
    let width = capture.width() as usize;
    let pixels = capture.pixel_count();
    let band = band_rows(capture.width()) * width;
    let basis: Basis = options.basis;
    let terms = basis.term_count();
    let weights: Vec<_> = capture.photos().iter().map(|p| basis.weights(p.light)).collect();
    let squared = (0..pixels.div_ceil(band))
        .into_par_iter()
        .map(|b| {
            let first = b * band;
            let mut sse = vec![0.0f64; capture.photos().len()];
            let mut block = Block::new();
            for_each_block(&fitter, width, first, band.min(pixels - first), &mut block, |at, block| {
                for ((photo, w), out) in capture.photos().iter().zip(&weights).zip(&mut sse) {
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
                        sum += f64::from(squared_error(predicted, &photo.pixels[i * 3..i * 3 + 3]));
                    }
                    *out += sum;
                }
            });
            sse
        })
        .reduce(|| vec![0.0; capture.photos().len()], add_vectors);
    Ok(QualityReport::from_errors(capture, &options.held_out, &squared))
}

#[inline]
fn squared_error(predicted: [f32; 3], observed: &[u8]) -> f32 {
    predicted.iter().zip(observed).map(|(p, &o)| (p.clamp(0.0, 255.0) - f32::from(o)).powi(2)).sum()
}

fn add_vectors(mut a: Vec<f64>, b: Vec<f64>) -> Vec<f64> {
    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
    a
}
