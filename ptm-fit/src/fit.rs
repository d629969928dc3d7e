//! The fit of a whole capture: row bands in parallel, then quantisation to bytes.
//!
//! Quantisation needs the range of every term over the whole image before the first byte can be
//! written. When the float coefficients fit in the memory allowance (a quarter of the decoded
//! photographs, less the output) they are kept between the two steps; otherwise the fit is run
//! twice, once for the ranges and once for the bytes, so memory never exceeds the photographs
//! plus 25%.
//!
//! The photographs come through [`Rows`]: all at once from memory, or a band of rows at a time
//! from the row-band store on disk (`store.rs`). Either way the same parallel tasks fit the same
//! pixels with the same code, so the bytes do not depend on where the photographs were. With the
//! quality report on, its squared errors are summed in the second pass, right after each task's
//! bytes are made, while the task's photograph rows are still in the cache.

use std::sync::atomic::{AtomicU64, Ordering};

use std::ops::Range;

use ptm_core::{
    Basis, Layout, Light, MAX_TERMS, MapParts, Quantisation, ReflectanceMap, SourceInfo, whole_byte, zeroed_planes,
};
use rayon::prelude::*;

use crate::kernel::{BLOCK, Block, Fitter};
use crate::quality::band_squared_errors;
use crate::{Capture, Design, FitError, Progress, QualityReport};
use ptm_core::simd::{Loops, Vectors, vectorised};

/// What to fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    /// The function family: PTM biquadratic or HSH.
    pub basis: Basis,
    /// LRGB (luminance function plus colour) or RGB (one function per channel).
    pub layout: Layout,
    /// Indices of photographs left out of the fit (to measure how well they are predicted).
    pub held_out: Vec<usize>,
    /// How fitted values become bytes.
    pub rounding: Rounding,
    /// Shadowed and saturated samples to leave out of each pixel's fit (none by default).
    pub rejection: Option<Rejection>,
}

/// Which samples of a pixel are left out of its fit: those whose luminance (Rec. 601, 0..255)
/// is below `dark` (shadows) or above `bright` (saturation, specular highlights). A pixel is
/// refitted on the rest when at least terms + 2 samples remain, and keeps its fit on every
/// sample otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rejection {
    /// Samples darker than this are left out.
    pub dark: u8,
    /// Samples brighter than this are left out.
    pub bright: u8,
}

/// How a pixel's fitted coefficients are rounded to bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Rounding {
    /// Each coefficient to its nearest byte: every coefficient within half a step.
    Nearest,
    /// The pixel's coefficients together to the nearest point of the byte lattice in the metric
    /// of the capture's lights (Babai's nearest plane on the Cholesky factor of AᵀA): the renders
    /// under the capture's lights move least, at the price of single coefficients moving by more
    /// than half a step when the basis' terms are correlated, as the PTM monomials are.
    #[default]
    Lattice,
}

impl Default for FitOptions {
    /// An LRGB PTM from every photograph, as HP's fitter makes by default.
    fn default() -> Self {
        Self {
            basis: Basis::Ptm,
            layout: Layout::Lrgb,
            held_out: Vec::new(),
            rounding: Rounding::default(),
            rejection: None,
        }
    }
}

/// A fitted map and what the fit had to say.
#[derive(Debug)]
pub struct Fitted {
    /// The quantised map, ready for a writer.
    pub map: ReflectanceMap,
    /// σ_max / σ_min of the lights' design matrix.
    pub condition: f64,
    /// Whether the float coefficients were kept between range and quantisation (else the fit ran
    /// twice).
    pub kept_floats: bool,
    /// Warnings (e.g. poorly conditioned lights).
    pub warnings: Vec<String>,
    /// With rejection: samples left out, pixels refitted on fewer samples, and pixels that
    /// kept every sample because too few would have been left.
    pub rejected: [u64; 3],
}

/// What [`Rows::bands`] calls for each band: (first row, rows, every photograph's rows).
pub(crate) type EachBand<'e> = dyn FnMut(usize, usize, &[&[u8]]) + 'e;

/// The rows of a capture's photographs, handed out band by band from the top: all rows at once
/// when the photographs are in memory ([`Capture`]), one band at a time from the row-band store
/// on disk ([`crate::StoredCapture`]).
pub(crate) trait Rows: Sync {
    /// Calls `each(first_row, rows, photos)` for consecutive bands covering the image, where
    /// `photos[k]` holds photograph k's rows of the band (every photograph, light-file order),
    /// interleaved RGB.
    fn bands(&self, each: &mut EachBand<'_>) -> Result<(), FitError>;
}

impl Rows for Capture {
    fn bands(&self, each: &mut EachBand<'_>) -> Result<(), FitError> {
        let photos: Vec<&[u8]> = self.photos().iter().map(|p| p.pixels.as_slice()).collect();
        each(0, self.height() as usize, &photos);
        Ok(())
    }
}

/// The design of the photographs that are not held out, and their indices.
pub(crate) fn design_of(lights: &[Light], options: &FitOptions) -> Result<(Design, Vec<usize>), FitError> {
    if !matches!(options.layout, Layout::Lrgb | Layout::Rgb) {
        return Err(FitError::UnsupportedLayout(options.layout.name()));
    }
    let fitted: Vec<usize> = (0..lights.len()).filter(|i| !options.held_out.contains(i)).collect();
    let fitted_lights: Vec<Light> = fitted.iter().map(|&i| lights[i]).collect();
    Ok((Design::new(options.basis, &fitted_lights)?, fitted))
}

/// A fitter of the fitted photographs' rows of one band (`photos`: every photograph's rows).
pub(crate) fn band_fitter<'a>(
    design: &'a Design,
    options: &FitOptions,
    fitted: &[usize],
    fitted_lights: &[Light],
    photos: &[&'a [u8]],
) -> Fitter<'a> {
    Fitter::new(
        design,
        options.layout,
        fitted.iter().map(|&i| photos[i]).collect(),
        options.rejection.map(|r| (r, fitted_lights)),
    )
}

/// Rows per parallel task: about 16 K pixels.
pub(crate) fn band_rows(width: u32) -> usize {
    (16_384 / width as usize).max(1)
}

/// Calls `each(pixel_index, block)` for every block of a band of pixels (whole rows), in
/// order; `blocks` ([`Block::span`]) are fitted a span at a time.
pub(crate) fn for_each_block(
    fitter: &Fitter<'_>,
    width: usize,
    first_pixel: usize,
    pixels: usize,
    blocks: &mut [Box<Block>],
    mut each: impl FnMut(usize, &Block),
) {
    let span = blocks.len() * BLOCK;
    for row_start in (first_pixel..first_pixel + pixels).step_by(width) {
        for x in (0..width).step_by(span) {
            let len = span.min(width - x);
            fitter.fit_blocks(row_start + x, len, blocks);
            for (b, block) in blocks[..len.div_ceil(BLOCK)].iter().enumerate() {
                each(row_start + x + b * BLOCK - first_pixel, block);
            }
        }
    }
}

/// Splits `range` of each plane into bands of `band` elements: result[b][plane]; as many
/// (empty) bands as the range holds when there are no planes.
pub(crate) fn bands_of<T>(planes: &mut [Vec<T>], range: Range<usize>, band: usize) -> Vec<Vec<&mut [T]>> {
    let count = range.len().div_ceil(band);
    let mut chunks: Vec<_> = planes.iter_mut().map(|p| p[range.clone()].chunks_mut(band)).collect();
    (0..count).map(|_| chunks.iter_mut().filter_map(Iterator::next).collect()).collect()
}

/// Fits a capture; `progress` is told (rows done, rows to do). The float coefficients are kept
/// between the passes when they fit in a quarter of the decoded photographs' size.
pub fn fit(capture: &Capture, options: &FitOptions, progress: Option<Progress<'_>>) -> Result<Fitted, FitError> {
    let keep = keep_floats_in_memory(capture, options);
    Ok(fit_in_memory(capture, options, keep, false, progress)?.0)
}

/// [`fit`], and the quality report of [`crate::assess`] with its sums taken while the bytes are
/// made, band by band, while each band's photographs are still in the cache (the same figures
/// as `assess(capture, &fitted.map, &options.held_out)`).
pub fn fit_and_assess(
    capture: &Capture,
    options: &FitOptions,
    progress: Option<Progress<'_>>,
) -> Result<(Fitted, QualityReport), FitError> {
    let keep = keep_floats_in_memory(capture, options);
    let (fitted, report) = fit_in_memory(capture, options, keep, true, progress)?;
    Ok((fitted, report.expect("asked for")))
}

/// [`fit`], and with `report` the report of [`fit_and_assess`], keeping the float coefficients
/// between the passes when `keep_floats` (else the second pass fits again: the same bytes), as a
/// [`crate::MemoryPlan`] with room for them says ([`crate::Residence::InMemory`]).
pub fn fit_in_memory(
    capture: &Capture,
    options: &FitOptions,
    keep_floats: bool,
    report: bool,
    progress: Option<Progress<'_>>,
) -> Result<(Fitted, Option<QualityReport>), FitError> {
    let lights: Vec<Light> = capture.photos().iter().map(|p| p.light).collect();
    let size = (capture.width(), capture.height());
    let (fitted, squared) = fit_rows(capture, size, &lights, options, keep_floats, report, progress)?;
    let report = report.then(|| {
        let names: Vec<&str> = capture.photos().iter().map(|p| p.name.as_str()).collect();
        QualityReport::from_errors(&names, capture.pixel_count(), &options.held_out, &squared)
    });
    Ok((fitted, report))
}

/// Whether the float coefficients of an in-memory fit fit in the allowance of a quarter of the
/// decoded photographs, with the output and some headroom (else the fit runs twice).
fn keep_floats_in_memory(capture: &Capture, options: &FitOptions) -> bool {
    let pixels = capture.pixel_count();
    let terms = options.basis.term_count();
    let sets = options.layout.coefficient_channels();
    let lrgb = options.layout == Layout::Lrgb;
    let output_bytes = pixels * (sets * terms + if lrgb { 3 } else { 0 });
    let float_bytes = pixels * sets * terms * 4;
    // Headroom for the blocks, thread stacks and allocator rounding.
    let slack = capture.decoded_bytes() / 50;
    float_bytes + output_bytes + slack <= capture.decoded_bytes() / 4
}

/// The fit of photographs handed out by `rows`, of `size` with `lights` (every photograph's, in
/// order). Pass 1 finds every term's range (and the colour bytes, and keeps the floats when
/// `keep_floats`); pass 2 makes the bytes, from the kept floats or by fitting again, and with
/// `report` also the squared error of every photograph (returned, else empty). Both passes go
/// through the same bands and sub-bands whatever the source, so the bytes do not depend on it.
pub(crate) fn fit_rows(
    rows: &dyn Rows,
    (width, height): (u32, u32),
    lights: &[Light],
    options: &FitOptions,
    keep_floats: bool,
    report: bool,
    progress: Option<Progress<'_>>,
) -> Result<(Fitted, Vec<f64>), FitError> {
    let (design, fitted) = design_of(lights, options)?;
    let fitted_lights: Vec<Light> = fitted.iter().map(|&i| lights[i]).collect();
    let (w, pixels) = (width as usize, width as usize * height as usize);
    let terms = design.terms();
    let sets = options.layout.coefficient_channels();
    let lrgb = options.layout == Layout::Lrgb;

    let band = band_rows(width) * w;
    let done = AtomicU64::new(0);
    let total = height as u64 * if keep_floats && !report { 1 } else { 2 };
    let report_rows = |rows: usize| {
        let n = done.fetch_add(rows as u64, Ordering::Relaxed) + rows as u64;
        if let Some(p) = progress {
            p(n, total);
        }
    };

    // Pass 1: ranges of every term, the colour bytes, and the floats when they are kept.
    let mut floats: Vec<Vec<f32>> = if keep_floats { zeroed_planes(sets * terms, pixels) } else { Vec::new() };
    let mut albedo: Vec<Vec<u8>> = if lrgb { zeroed_planes(3, pixels) } else { Vec::new() };
    let mut ranges = [(f32::INFINITY, f32::NEG_INFINITY); MAX_TERMS];
    let mut rejected = [0u64; 3];
    rows.bands(&mut |first_row, band_height, photos| {
        let fitter = band_fitter(&design, options, &fitted, &fitted_lights, photos);
        let span = first_row * w..(first_row + band_height) * w;
        let count = span.len();
        let float_bands = bands_of(&mut floats, span.clone(), band);
        let albedo_bands = bands_of(&mut albedo, span, band);
        let found = float_bands
            .into_par_iter()
            .zip(albedo_bands)
            .enumerate()
            // The blocks (about 130 KB) are made once per worker's run of bands, not per band:
            // freed per band, the allocator gave their pages back to the system and took new
            // ones, which interrupted the other core each time to flush its address cache.
            .map_init(Block::span, |blocks, (b, (mut float_out, mut albedo_out))| {
                let first = b * band;
                let count = band.min(count - first);
                let mut ranges = [(f32::INFINITY, f32::NEG_INFINITY); MAX_TERMS];
                for_each_block(&fitter, w, first, count, blocks, |at, block| {
                    let (floats, albedo) = (&mut float_out[..], &mut albedo_out[..]);
                    vectorised(KeepBlock { block, at, sets, terms, ranges: &mut ranges, floats, albedo });
                });
                report_rows(count / w);
                ranges
            })
            .reduce(|| [(f32::INFINITY, f32::NEG_INFINITY); MAX_TERMS], merge_ranges);
        ranges = merge_ranges(ranges, found);
        for (total, n) in rejected.iter_mut().zip(fitter.rejected()) {
            *total += n;
        }
    })?;
    let quantisation = choose_quantisation(options.basis, &ranges[..terms]);

    // Pass 2: the bytes, and the report's squared errors.
    let mut coefficients = zeroed_planes(sets * terms, pixels);
    let quantiser = Quantiser::new(&quantisation, design.gram(), terms, options.rounding);
    let quantise_floats = |first: usize, out: &mut [&mut [u8]], scratch: &mut Scratch| {
        let count = out.first().map_or(0, |o| o.len());
        for (s, out) in out.chunks_mut(terms).enumerate() {
            let values: Vec<&[f32]> =
                floats[s * terms..(s + 1) * terms].iter().map(|f| &f[first..first + count]).collect();
            quantiser.quantise(&values, out, 0, scratch);
        }
    };
    let mut squared = vec![0.0f64; if report { lights.len() } else { 0 }];
    if keep_floats && !report {
        bands_of(&mut coefficients, 0..pixels, band)
            .into_par_iter()
            .enumerate()
            .for_each_init(Scratch::new, |scratch, (b, mut out)| quantise_floats(b * band, &mut out, scratch));
    } else {
        let folds: Vec<_> =
            lights.iter().map(|&l| quantisation.fold_channels(&[options.basis.weights(l); 3])).collect();
        rows.bands(&mut |first_row, band_height, photos| {
            let fitter = (!keep_floats).then(|| band_fitter(&design, options, &fitted, &fitted_lights, photos));
            let span = first_row * w..(first_row + band_height) * w;
            let (offset, count) = (span.start, span.len());
            let errors: Vec<Vec<f64>> = bands_of(&mut coefficients, span, band)
                .into_par_iter()
                .enumerate()
                .map_init(
                    || (Vec::new(), Scratch::new()),
                    |(blocks, scratch), (b, mut out)| {
                        let first = b * band;
                        let count = band.min(count - first);
                        match &fitter {
                            None => quantise_floats(offset + first, &mut out, scratch),
                            Some(fitter) => {
                                if blocks.is_empty() {
                                    *blocks = Block::span();
                                }
                                for_each_block(fitter, w, first, count, blocks, |at, block| {
                                    for (s, out) in out.chunks_mut(terms).enumerate() {
                                        let values: [&[f32]; MAX_TERMS] =
                                            std::array::from_fn(|j| &block.coef[s * terms + j][..block.len]);
                                        quantiser.quantise(&values[..terms], out, at, scratch);
                                    }
                                });
                                report_rows(count / w);
                            }
                        }
                        if !report {
                            return Vec::new();
                        }
                        let planes: Vec<&[u8]> = out.iter().map(|p| &**p).collect();
                        let colour: Vec<&[u8]> =
                            albedo.iter().map(|p| &p[offset + first..offset + first + count]).collect();
                        let photos: Vec<&[u8]> = photos.iter().map(|p| &p[first * 3..(first + count) * 3]).collect();
                        let errors = band_squared_errors(options.layout, terms, &planes, &colour, &photos, &folds);
                        if keep_floats {
                            report_rows(count / w);
                        }
                        errors
                    },
                )
                .collect();
            // Summed in band order, so the figures do not depend on how the threads ran.
            for band_errors in errors {
                squared.iter_mut().zip(band_errors).for_each(|(s, e)| *s += e);
            }
        })?;
    }
    drop(floats);

    let mut warnings: Vec<String> = design.warning().into_iter().collect();
    if options.layout == Layout::Lrgb && !matches!(options.basis, Basis::Ptm) {
        warnings.push("LRGB with an HSH basis has no standard file format; RGB is what .rti files hold".into());
    }
    let source = SourceInfo {
        format: format!("fitted {} {}", options.basis.label(), options.layout.name()),
        version: String::new(),
        details: vec![
            ("photographs fitted".into(), design.lights().to_string()),
            ("photographs held out".into(), options.held_out.len().to_string()),
            ("condition number".into(), format!("{:.1}", design.condition())),
        ],
    };
    let map = ReflectanceMap::new(MapParts {
        width,
        height,
        basis: options.basis,
        layout: options.layout,
        quantisation,
        coefficients,
        albedo,
        source,
    })?;
    let fitted = Fitted { map, condition: design.condition(), kept_floats: keep_floats, warnings, rejected };
    Ok((fitted, squared))
}

/// What pass 1 keeps of a fitted block at pixel `at` of its band: every term's range, the
/// floats when they are kept, the colour bytes; run in the best vector context (the colour's
/// rounding is an instruction there, a library call in the baseline's).
struct KeepBlock<'a, 'b, 'c> {
    block: &'a Block,
    at: usize,
    sets: usize,
    terms: usize,
    ranges: &'b mut [(f32, f32); MAX_TERMS],
    floats: &'b mut [&'c mut [f32]],
    albedo: &'b mut [&'c mut [u8]],
}

impl Loops for KeepBlock<'_, '_, '_> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Vectors) {
        let Self { block, at, sets, terms, ranges, floats, albedo } = self;
        for s in 0..sets {
            for (j, range) in ranges[..terms].iter_mut().enumerate() {
                let values = &block.coef[s * terms + j][..block.len];
                for &v in values {
                    range.0 = range.0.min(v);
                    range.1 = range.1.max(v);
                }
                if let Some(out) = floats.get_mut(s * terms + j) {
                    out[at..at + block.len].copy_from_slice(values);
                }
            }
        }
        for (c, out) in albedo.iter_mut().enumerate() {
            for (o, v) in out[at..at + block.len].iter_mut().zip(&block.colour[c]) {
                *o = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

fn merge_ranges(mut a: [(f32, f32); MAX_TERMS], b: [(f32, f32); MAX_TERMS]) -> [(f32, f32); MAX_TERMS] {
    for (x, y) in a.iter_mut().zip(b) {
        *x = (x.0.min(y.0), x.1.max(y.1));
    }
    a
}

/// Turns one pixel's fitted values into bytes.
struct Quantiser {
    terms: usize,
    /// Byte → value per term: value = byte · mul + add.
    mul: [f32; MAX_TERMS],
    add: [f32; MAX_TERMS],
    /// For [`Rounding::Lattice`]: the upper Cholesky factor R of S·AᵀA·S (S = the steps), row-major
    /// terms × terms; `None` rounds each term alone.
    factor: Option<Vec<f64>>,
}

impl Quantiser {
    fn new(quantisation: &Quantisation, gram: &[f32], terms: usize, rounding: Rounding) -> Self {
        let mut mul = [1.0; MAX_TERMS];
        let mut add = [0.0; MAX_TERMS];
        for k in 0..terms {
            // The fit quantises every channel alike (one scale and bias per term).
            let a = quantisation.affine(0, k);
            (mul[k], add[k]) = (a.mul, a.add);
        }
        let factor = (rounding == Rounding::Lattice).then(|| {
            let m = nalgebra::DMatrix::from_fn(terms, terms, |i, j| {
                f64::from(gram[i * terms + j]) * f64::from(mul[i]) * f64::from(mul[j])
            });
            m.cholesky().map(|c| {
                let r = c.l().transpose();
                (0..terms * terms).map(|n| r[(n / terms, n % terms)]).collect()
            })
        });
        Self { terms, mul, add, factor: factor.flatten() }
    }

    /// The bytes of pixels' values: `values[j][x]` (term j of pixel x, every slice as long) into
    /// `out[j][at + x]`, rounded as configured, in the best vector context.
    fn quantise(&self, values: &[&[f32]], out: &mut [&mut [u8]], at: usize, scratch: &mut Scratch) {
        vectorised(Quantise { quantiser: self, values, out, at, scratch });
    }

    /// [`Quantiser::quantise`] in the caller's vector context, [`BLOCK`] pixels at a time so that
    /// the loops over the pixels vectorise.
    #[inline(always)]
    fn quantise_here(&self, values: &[&[f32]], out: &mut [&mut [u8]], at: usize, scratch: &mut Scratch) {
        let t = self.terms;
        let count = values.first().map_or(0, |v| v.len());
        let Scratch { ideal, error } = scratch;
        for start in (0..count).step_by(BLOCK) {
            let len = BLOCK.min(count - start);
            for j in 0..t {
                let (mul, add) = (self.mul[j], self.add[j]);
                for (i, &v) in ideal[j][..len].iter_mut().zip(&values[j][start..start + len]) {
                    *i = f64::from((v - add) / mul);
                }
            }
            match &self.factor {
                None => {
                    for j in 0..t {
                        for (o, &i) in out[j][at + start..at + start + len].iter_mut().zip(&ideal[j][..len]) {
                            *o = whole_byte(i.round().clamp(0.0, 255.0));
                        }
                    }
                }
                Some(r) => {
                    // Nearest plane, last term first: each byte compensates the rounding already
                    // done in the terms after it.
                    // The loops run across the pixels (each pixel's sum still in term order),
                    // so they vectorise.
                    for j in (0..t).rev() {
                        let diagonal = r[j * t + j];
                        let mut carried = [-0.0f64; BLOCK];
                        for i in j + 1..t {
                            let factor = r[j * t + i];
                            for (c, e) in carried.iter_mut().zip(&error[i]) {
                                *c += factor * e;
                            }
                        }
                        let bytes = &mut out[j][at + start..at + start + len];
                        for (x, o) in bytes.iter_mut().enumerate() {
                            let byte = (ideal[j][x] - carried[x] / diagonal).round().clamp(0.0, 255.0);
                            error[j][x] = byte - ideal[j][x];
                            *o = whole_byte(byte);
                        }
                    }
                }
            }
        }
    }
}

/// The arguments of [`Quantiser::quantise`], run in the best vector context.
struct Quantise<'q, 'v, 'o, 'p> {
    quantiser: &'q Quantiser,
    values: &'v [&'v [f32]],
    out: &'o mut [&'p mut [u8]],
    at: usize,
    scratch: &'o mut Scratch,
}

/// [`Quantiser::quantise`]'s per-term rows of one block, made once per worker: as arrays on
/// the stack they were zeroed (16 KB) at every call, once per block and colour channel when the
/// fit runs twice.
struct Scratch {
    /// Each term's unrounded byte value.
    ideal: [[f64; BLOCK]; MAX_TERMS],
    /// Each rounded term's error, carried into the terms before it.
    error: [[f64; BLOCK]; MAX_TERMS],
}

impl Scratch {
    fn new() -> Box<Self> {
        Box::new(Self { ideal: [[0.0; BLOCK]; MAX_TERMS], error: [[0.0; BLOCK]; MAX_TERMS] })
    }
}

impl Loops for Quantise<'_, '_, '_, '_> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Vectors) {
        self.quantiser.quantise_here(self.values, self.out, self.at, self.scratch);
    }
}

/// Scale and bias per term from the range of the fitted values (over all colour channels), so
/// that the bytes span the range; the step is (max − min) / 255 up to the rounding of an integer
/// PTM bias.
pub fn choose_quantisation(basis: Basis, ranges: &[(f32, f32)]) -> Quantisation {
    let finite = |&(lo, hi): &(f32, f32)| if lo <= hi { (lo, hi) } else { (0.0, 0.0) };
    match basis {
        Basis::Ptm => {
            // value = (byte − bias) · scale with an integer bias (docs/formats.md §1.2–1.3).
            let (scale, bias) = ranges.iter().map(finite).map(|(lo, hi)| ptm_scale_bias(lo, hi)).unzip();
            Quantisation::ptm(scale, bias)
        }
        _ => {
            // value = byte · scale + 255 · bias on the 0..255 scale (docs/formats.md §3.2).
            let (scale, bias) =
                ranges.iter().map(finite).map(|(lo, hi)| (((hi - lo) / 255.0).max(1e-6), lo / 255.0)).unzip();
            Quantisation::unit(scale, bias)
        }
    }
}

/// The PTM scale and integer bias that cover lo..=hi with the finest step.
fn ptm_scale_bias(lo: f32, hi: f32) -> (f32, f32) {
    if lo == 0.0 && hi == 0.0 {
        // HP's fitter writes an all-zero plane as scale 1, bias 0 (PROVENANCE.md of the fixture).
        return (1.0, 0.0);
    }
    if lo >= 0.0 {
        return (hi / 255.0, 0.0);
    }
    if hi <= 0.0 {
        return (-lo / 255.0, 255.0);
    }
    // The best real bias lies between two integers; the better of them covers the range with
    // the smaller step.
    let ideal = (-lo / ((hi - lo) / 255.0)).clamp(1.0, 254.0);
    [ideal.floor(), ideal.ceil()]
        .map(|bias| ((-lo / bias).max(hi / (255.0 - bias)), bias))
        .into_iter()
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .expect("two candidates")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ptm_scale_and_bias_cover_the_range() {
        for (lo, hi) in [(-83.5f32, 0.0f32), (0.0, 83.5), (-30.0, 200.0), (-1.0, 1000.0), (-0.001, 0.002), (5.0, 5.0)] {
            let (s, b) = ptm_scale_bias(lo, hi);
            assert_eq!(b, b.round());
            let q = Quantisation::ptm(vec![s], vec![b]).affine(0, 0);
            assert!(q.apply(0) <= lo + 1e-4 && q.apply(255) >= hi - 1e-4, "{lo}..{hi}: {s} {b}");
            // Within one step of the finest possible.
            assert!(s <= (hi - lo) / 254.0 + 1e-6 || lo * hi >= 0.0, "{lo}..{hi}: step {s}");
        }
        assert_eq!(ptm_scale_bias(0.0, 0.0), (1.0, 0.0));
    }

    #[test]
    fn hsh_scale_and_bias_map_bytes_onto_the_range() {
        let q = choose_quantisation(Basis::Hsh { order: 2 }, &[(-40.0, 300.0); 4]);
        let a = q.affine(0, 3);
        assert!((a.apply(0) + 40.0).abs() < 1e-3 && (a.apply(255) - 300.0).abs() < 1e-3);
    }
}
