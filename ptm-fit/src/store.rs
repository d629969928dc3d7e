//! Fitting in bounded memory: photographs whose decoded bytes do not fit in the budget are
//! decoded once each into a row-band store on disk, then fitted band by band.
//!
//! The store is one unnamed temporary file (the system removes it when it is closed, also when
//! the process is killed). It holds the image in bands of `rows` rows; band b holds the rows of
//! photograph 0, then of photograph 1, and so on, so one band of every photograph is one
//! contiguous read. Decoding writes each photograph's rows band by band at their offsets
//! (photographs decoded in parallel, one per thread, each thread into one reused buffer); the fit reads the bands in order, the next
//! one on a reader thread while the threads fit the current one, so two band buffers are alive
//! at a time.
//!
//! The fit itself is the in-memory fit's code ([`crate::fit`]'s two passes over the bands), so
//! the map's bytes are the same as from the photographs in memory; only where the rows come from
//! differs.

use std::fs::File;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;

use ptm_core::{Layout, Light};
use rayon::prelude::*;

use crate::capture::{decode_photo_into, indices_of};
use crate::error::gigabytes;
use crate::fit::{EachBand, Rows, band_rows, fit_rows};
use crate::quality::float_ceiling_rows;
use crate::{Capture, CaptureFiles, FitError, FitOptions, Fitted, Progress, QualityReport};

/// The largest band buffer chosen: larger bands read no faster and only take memory.
const MAX_BAND_BYTES: u64 = 48 << 20;

/// Where the decoded photographs are held during a fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Residence {
    /// All in memory ([`Capture`]); with `keep_floats`, the float coefficients stay in memory
    /// between the two passes (else the second pass fits again).
    InMemory {
        /// Whether the float coefficients are kept between the passes.
        keep_floats: bool,
    },
    /// In a row-band store on disk ([`StoredCapture`]), `rows` rows of every photograph at a
    /// time; with `keep_floats`, the float coefficients stay in memory between the two passes
    /// (else the second pass fits again).
    Banded {
        /// Rows per band.
        rows: u32,
        /// Whether the float coefficients are kept between the passes.
        keep_floats: bool,
    },
}

/// The memory a fit needs, in memory and band by band, and where it will hold the photographs.
///
/// In memory: the decoded photographs, a quarter more for the floats and the map, and two
/// photographs being decoded per thread ([`Capture::memory_needed`]); when the float
/// coefficients need more than that quarter (RGB: 72 bytes a pixel) and the budget has room for
/// them, they are kept too, and the fit runs once instead of twice. Band by band: the larger
/// of the decoding (two photographs' worth per thread: the decoded image and the decoder's own
/// buffers) and the fit (the map's bytes, the float coefficients when kept, and two band
/// buffers), plus 2% for the allocator's rounding. Neither counts the program itself (about
/// 10 MB) or the operating system's file cache, which the store goes through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryPlan {
    /// The chosen residence.
    pub residence: Residence,
    /// Bytes the fit with the photographs in memory needs.
    pub in_memory: u64,
    /// Bytes the banded fit needs with the chosen band (its least when in memory was chosen).
    pub banded: u64,
    /// The budget.
    pub budget: u64,
}

impl MemoryPlan {
    /// Chooses in memory when it fits in `budget`, else the largest band (up to 48 MiB of
    /// photographs) that fits, keeping the floats when that still leaves a band of at least 16
    /// rows; refuses when even one row of every photograph does not fit.
    pub fn new(width: u32, height: u32, photos: usize, options: &FitOptions, budget: u64) -> Result<Self, FitError> {
        let in_memory = Capture::memory_needed(width, height, photos);
        let model = Model::new(width, height, photos, options);
        let least = model.needed(1, false);
        if in_memory <= budget {
            let keeping = in_memory.max(model.in_memory_keeping_floats());
            let keep_floats = keeping <= budget;
            let in_memory = if keep_floats { keeping } else { in_memory };
            return Ok(Self { residence: Residence::InMemory { keep_floats }, in_memory, banded: least, budget });
        }
        let rows_for = |keep: bool| model.rows_within(budget, keep);
        let Some(without) = rows_for(false) else {
            return Err(FitError::Memory { photos, width, height, needed: in_memory, banded: Some(least), budget });
        };
        let keep_floats = rows_for(true).is_some_and(|r| r >= without.min(16));
        let mut rows = rows_for(keep_floats).unwrap_or(without);
        // Whole parallel tasks per band when the band can hold one: the fit's tasks are then the
        // same as in memory, and so is the order of the report's sums.
        let task = band_rows(width) as u32;
        if rows >= task && rows < height {
            rows -= rows % task;
        }
        Ok(Self {
            residence: Residence::Banded { rows, keep_floats },
            in_memory,
            banded: model.needed(rows, keep_floats),
            budget,
        })
    }

    /// One line saying where the photographs are held and why, with the figures.
    pub fn describe(&self) -> String {
        match self.residence {
            Residence::InMemory { keep_floats } => format!(
                "fitting in memory ({}): the photographs and the fit need {} of the {} allowed",
                if keep_floats { "floats kept" } else { "fitted twice" },
                gigabytes(self.in_memory),
                gigabytes(self.budget)
            ),
            Residence::Banded { rows, keep_floats } => format!(
                "fitting band by band from a store on disk ({rows} rows a band{}): in memory the fit would need {}, more than the {} allowed; band by band it needs {}",
                if keep_floats { ", floats kept" } else { ", each band fitted twice" },
                gigabytes(self.in_memory),
                gigabytes(self.budget),
                gigabytes(self.banded)
            ),
        }
    }
}

/// The banded fit's memory as a function of the band's rows.
struct Model {
    photo: u64,
    photos: u64,
    row: u64,
    height: u64,
    threads: u64,
    output: u64,
    floats: u64,
}

impl Model {
    fn new(width: u32, height: u32, photos: usize, options: &FitOptions) -> Self {
        let pixels = u64::from(width) * u64::from(height);
        let sets = options.layout.coefficient_channels() as u64;
        let terms = options.basis.term_count() as u64;
        let colour = if options.layout == Layout::Lrgb { 3 } else { 0 };
        Self {
            photo: pixels * 3,
            photos: photos as u64,
            row: u64::from(width) * 3,
            height: u64::from(height),
            threads: rayon::current_num_threads().min(photos.max(1)) as u64,
            output: pixels * (sets * terms + colour),
            floats: pixels * sets * terms * 4,
        }
    }

    fn band(&self, rows: u32) -> u64 {
        self.photos * u64::from(rows) * self.row
    }

    /// The in-memory fit with its floats kept: the photographs, the floats, the map and the
    /// decoding, plus 2% for the allocator's rounding.
    fn in_memory_keeping_floats(&self) -> u64 {
        let most = self.photo * self.photos + self.floats + self.output + self.threads * self.photo * 2;
        most + most / 50
    }

    fn needed(&self, rows: u32, keep_floats: bool) -> u64 {
        let decoding = self.threads * self.photo * 2;
        let fitting = self.output + 2 * self.band(rows) + if keep_floats { self.floats } else { 0 };
        let most = decoding.max(fitting);
        most + most / 50
    }

    /// The most rows a band may have within `budget`, or `None` when not even one row fits.
    fn rows_within(&self, budget: u64, keep_floats: bool) -> Option<u32> {
        if self.needed(1, keep_floats) > budget {
            return None;
        }
        let cap = (MAX_BAND_BYTES / self.band(1).max(1)).clamp(1, self.height);
        let (mut lo, mut hi) = (1u64, cap);
        while lo < hi {
            let mid = (lo + hi).div_ceil(2);
            if self.needed(mid as u32, keep_floats) <= budget {
                lo = mid;
            } else {
                hi = mid - 1;
            }
        }
        Some(lo as u32)
    }
}

impl CaptureFiles {
    /// Decodes every photograph once, in parallel, into a row-band store of `rows` rows a band:
    /// an unnamed temporary file in `dir` (the output's directory, say: a directory on a disk,
    /// not a memory file system). `progress` is told (images decoded, images).
    pub fn store(
        self,
        dir: &Path,
        rows: u32,
        keep_floats: bool,
        progress: Option<Progress<'_>>,
    ) -> Result<StoredCapture, FitError> {
        let (width, height) = (self.width, self.height);
        let store = BandStore::create(dir, width, height, self.len(), rows)?;
        let done = AtomicU64::new(0);
        let total = self.len() as u64;
        let lights = self
            .lights
            .entries
            .par_iter()
            .enumerate()
            .map_init(Vec::new, |pixels, (k, entry)| {
                let light = decode_photo_into(entry, width, height, pixels)?;
                store.write_photo(k, pixels)?;
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Some(p) = progress {
                    p(n, total);
                }
                Ok(light)
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        Ok(StoredCapture {
            width,
            height,
            names: self.lights.entries.iter().map(|e| e.name.clone()).collect(),
            lights,
            warnings: self.lights.warnings,
            store,
            keep_floats,
        })
    }
}

/// A capture whose decoded photographs are in a row-band store on disk (see the module notes):
/// fitted with the in-memory fit's code a band at a time, so memory stays within the plan's
/// budget whatever the number and size of the photographs.
#[derive(Debug)]
pub struct StoredCapture {
    width: u32,
    height: u32,
    names: Vec<String>,
    lights: Vec<Light>,
    warnings: Vec<String>,
    store: BandStore,
    keep_floats: bool,
}

impl StoredCapture {
    /// Pixels per row.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// width · height.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The photographs' names, in light-file order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The photographs' lights, in light-file order.
    pub fn lights(&self) -> &[Light] {
        &self.lights
    }

    /// Warnings from reading the light file.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Rows per band of the store.
    pub fn band_rows(&self) -> u32 {
        self.store.rows as u32
    }

    /// As [`Capture::indices_of`].
    pub fn indices_of(&self, items: &[String]) -> Result<Vec<usize>, FitError> {
        let names: Vec<&str> = self.names.iter().map(String::as_str).collect();
        indices_of(&names, items)
    }

    /// As [`crate::fit`]: the same bytes.
    pub fn fit(&self, options: &FitOptions, progress: Option<Progress<'_>>) -> Result<Fitted, FitError> {
        let size = (self.width, self.height);
        Ok(fit_rows(self, size, &self.lights, options, self.keep_floats, false, progress)?.0)
    }

    /// As [`crate::fit_and_assess`]: the report's sums are taken in the second pass over the
    /// bands, so the store is read twice in all.
    pub fn fit_and_assess(
        &self,
        options: &FitOptions,
        progress: Option<Progress<'_>>,
    ) -> Result<(Fitted, QualityReport), FitError> {
        let size = (self.width, self.height);
        let (fitted, squared) = fit_rows(self, size, &self.lights, options, self.keep_floats, true, progress)?;
        Ok((fitted, self.report(&options.held_out, &squared)))
    }

    /// As [`crate::float_ceiling`].
    pub fn float_ceiling(&self, options: &FitOptions) -> Result<QualityReport, FitError> {
        let squared = float_ceiling_rows(self, self.width, &self.lights, options)?;
        Ok(self.report(&options.held_out, &squared))
    }

    fn report(&self, held_out: &[usize], squared: &[f64]) -> QualityReport {
        let names: Vec<&str> = self.names.iter().map(String::as_str).collect();
        QualityReport::from_errors(&names, self.pixel_count(), held_out, squared)
    }
}

impl Rows for StoredCapture {
    fn bands(&self, each: &mut EachBand<'_>) -> Result<(), FitError> {
        let store = &self.store;
        let count = store.band_count();
        std::thread::scope(|scope| {
            // Two buffers go round: the threads fit one band while the reader fills the other.
            let (full_send, full) = mpsc::sync_channel::<std::io::Result<Vec<u8>>>(1);
            let (free_send, free) = mpsc::channel::<Vec<u8>>();
            for _ in 0..2 {
                free_send.send(Vec::new()).expect("the receiver is alive");
            }
            scope.spawn(move || {
                for band in 0..count {
                    let Ok(mut buffer) = free.recv() else { return };
                    let read = store.read_band(band, &mut buffer).map(|()| buffer);
                    if full_send.send(read).is_err() {
                        return;
                    }
                }
            });
            for band in 0..count {
                let buffer = full.recv().expect("the reader sends every band")?;
                let (first_row, rows) = store.band(band);
                let photos: Vec<&[u8]> = buffer.chunks_exact(rows * store.row_bytes()).collect();
                each(first_row, rows, &photos);
                drop(photos);
                // The reader may have stopped on an error already; the error comes next.
                let _ = free_send.send(buffer);
            }
            Ok(())
        })
        .map_err(|source| store.error("read", source))
    }
}

/// The row-band store: one temporary file, band-major (see the module notes).
#[derive(Debug)]
struct BandStore {
    file: PositionalFile,
    dir: String,
    width: usize,
    height: usize,
    photos: usize,
    rows: usize,
}

impl BandStore {
    fn create(dir: &Path, width: u32, height: u32, photos: usize, rows: u32) -> Result<Self, FitError> {
        let file = tempfile::tempfile_in(dir).map_err(|source| FitError::Store {
            dir: dir.display().to_string(),
            action: "create",
            source,
        })?;
        let store = Self {
            file: PositionalFile::new(file),
            dir: dir.display().to_string(),
            width: width as usize,
            height: height as usize,
            photos,
            rows: (rows as usize).clamp(1, height.max(1) as usize),
        };
        Ok(store)
    }

    fn error(&self, action: &'static str, source: std::io::Error) -> FitError {
        FitError::Store { dir: self.dir.clone(), action, source }
    }

    fn row_bytes(&self) -> usize {
        self.width * 3
    }

    fn band_count(&self) -> usize {
        self.height.div_ceil(self.rows)
    }

    /// The first row and the rows of band `band`.
    fn band(&self, band: usize) -> (usize, usize) {
        let first = band * self.rows;
        (first, self.rows.min(self.height - first))
    }

    /// Where photograph `photo`'s rows of band `band` start.
    fn offset(&self, band: usize, photo: usize) -> u64 {
        let (first, rows) = self.band(band);
        (first * self.photos * self.row_bytes() + photo * rows * self.row_bytes()) as u64
    }

    /// Writes one decoded photograph's rows into every band.
    fn write_photo(&self, photo: usize, pixels: &[u8]) -> Result<(), FitError> {
        for band in 0..self.band_count() {
            let (first, rows) = self.band(band);
            let bytes = &pixels[first * self.row_bytes()..(first + rows) * self.row_bytes()];
            self.file.write_all_at(bytes, self.offset(band, photo)).map_err(|source| self.error("write", source))?;
        }
        Ok(())
    }

    /// Reads band `band` of every photograph into `buffer` (resized to fit).
    fn read_band(&self, band: usize, buffer: &mut Vec<u8>) -> std::io::Result<()> {
        let (_, rows) = self.band(band);
        buffer.resize(self.photos * rows * self.row_bytes(), 0);
        self.file.read_exact_at(buffer, self.offset(band, 0))
    }
}

/// A file read and written at offsets from several threads.
#[derive(Debug)]
struct PositionalFile {
    #[cfg(unix)]
    file: File,
    #[cfg(not(unix))]
    file: std::sync::Mutex<File>,
}

impl PositionalFile {
    fn new(file: File) -> Self {
        #[cfg(unix)]
        return Self { file };
        #[cfg(not(unix))]
        return Self { file: std::sync::Mutex::new(file) };
    }

    fn write_all_at(&self, bytes: &[u8], offset: u64) -> std::io::Result<()> {
        #[cfg(unix)]
        {
            std::os::unix::fs::FileExt::write_all_at(&self.file, bytes, offset)
        }
        #[cfg(not(unix))]
        {
            use std::io::{Seek, SeekFrom, Write};
            let mut file = self.file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            file.seek(SeekFrom::Start(offset))?;
            file.write_all(bytes)
        }
    }

    fn read_exact_at(&self, bytes: &mut [u8], offset: u64) -> std::io::Result<()> {
        #[cfg(unix)]
        {
            std::os::unix::fs::FileExt::read_exact_at(&self.file, bytes, offset)
        }
        #[cfg(not(unix))]
        {
            use std::io::{Read, Seek, SeekFrom};
            let mut file = self.file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            file.seek(SeekFrom::Start(offset))?;
            file.read_exact(bytes)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::spread_lights;
    use crate::{Photo, fit, fit_and_assess, fit_in_memory};

    /// A capture of a varied surface, and the same photographs in a store of `rows` rows a band.
    fn captures(width: u32, height: u32, photos: usize, rows: u32) -> (Capture, StoredCapture, tempfile::TempDir) {
        let lights = spread_lights(photos, 0.3);
        let photos: Vec<Photo> = lights
            .iter()
            .enumerate()
            .map(|(k, &light)| {
                let [lx, ly, lz] = light.direction();
                let pixels = (0..width as usize * height as usize * 3)
                    .map(|i| {
                        let (p, c) = (i / 3, i % 3);
                        let (x, y) = ((p % width as usize) as f32, (p / width as usize) as f32);
                        let (nx, ny) = (0.3 * (x * 0.4).sin(), 0.3 * (y * 0.3).cos());
                        let shade = (nx * lx + ny * ly + lz).max(0.0);
                        ((40 + 60 * c) as f32 * shade + 20.0 + (x * y * 0.1 + k as f32).sin() * 6.0).clamp(0.0, 255.0)
                            as u8
                    })
                    .collect();
                Photo { name: format!("p{k}.png"), light, pixels }
            })
            .collect();
        let capture = Capture::new(width, height, photos).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let store = BandStore::create(dir.path(), width, height, capture.photos().len(), rows).unwrap();
        for (k, p) in capture.photos().iter().enumerate() {
            store.write_photo(k, &p.pixels).unwrap();
        }
        let stored = StoredCapture {
            width,
            height,
            names: capture.photos().iter().map(|p| p.name.clone()).collect(),
            lights: capture.photos().iter().map(|p| p.light).collect(),
            warnings: Vec::new(),
            store,
            keep_floats: false,
        };
        (capture, stored, dir)
    }

    #[test]
    fn the_store_gives_back_every_row() {
        let (capture, stored, _dir) = captures(7, 11, 5, 3);
        let mut seen = vec![vec![0u8; 7 * 11 * 3]; 5];
        stored
            .bands(&mut |first, rows, photos| {
                assert_eq!(photos.len(), 5);
                for (out, band) in seen.iter_mut().zip(photos) {
                    out[first * 21..(first + rows) * 21].copy_from_slice(band);
                }
            })
            .unwrap();
        for (p, s) in capture.photos().iter().zip(&seen) {
            assert_eq!(&p.pixels, s);
        }
    }

    #[test]
    fn banded_fits_are_byte_identical_to_the_in_memory_fit() {
        for (rows, keep) in [(1, false), (4, true), (5, false), (40, true)] {
            let (capture, mut stored, _dir) = captures(37, 23, 14, rows);
            stored.keep_floats = keep;
            for layout in [Layout::Lrgb, Layout::Rgb] {
                let options = FitOptions { layout, held_out: vec![2], ..FitOptions::default() };
                let memory = fit(&capture, &options, None).unwrap().map;
                let (banded, report) = stored.fit_and_assess(&options, None).unwrap();
                assert_eq!(memory.planes(), banded.map.planes(), "rows {rows} {layout:?}");
                assert_eq!(memory.albedo(), banded.map.albedo(), "rows {rows} {layout:?}");
                assert_eq!(memory.quantisation(), banded.map.quantisation());
                let (_, in_memory_report) = fit_and_assess(&capture, &options, None).unwrap();
                for (a, b) in report.images.iter().zip(&in_memory_report.images) {
                    assert!((a.rmse - b.rmse).abs() <= 1e-9 * b.rmse.max(1.0), "{a:?} {b:?}");
                }
                assert_eq!(stored.fit(&options, None).unwrap().map.planes(), memory.planes());
                // In memory, keeping the floats or fitting twice gives the same bytes too.
                for keep_floats in [false, true] {
                    let (kept, report) = fit_in_memory(&capture, &options, keep_floats, true, None).unwrap();
                    assert_eq!((kept.kept_floats, kept.map.planes()), (keep_floats, memory.planes()));
                    assert_eq!(kept.map.albedo(), memory.albedo());
                    assert_eq!(report.unwrap(), in_memory_report);
                }
            }
        }
    }

    #[test]
    fn the_plan_prefers_memory_then_bands_then_refuses() {
        let options = FitOptions::default();
        let in_memory = Capture::memory_needed(4000, 3000, 60);
        let plan = MemoryPlan::new(4000, 3000, 60, &options, in_memory).unwrap();
        assert_eq!(plan.residence, Residence::InMemory { keep_floats: true });
        // RGB's floats (72 bytes a pixel) are more than the quarter: kept only with room for them.
        let rgb = FitOptions { layout: Layout::Rgb, ..FitOptions::default() };
        let plan = MemoryPlan::new(4000, 3000, 60, &rgb, in_memory).unwrap();
        assert_eq!((plan.residence, plan.in_memory), (Residence::InMemory { keep_floats: false }, in_memory));
        let keeping = Model::new(4000, 3000, 60, &rgb).in_memory_keeping_floats();
        assert!(keeping > in_memory);
        let plan = MemoryPlan::new(4000, 3000, 60, &rgb, keeping).unwrap();
        assert_eq!((plan.residence, plan.in_memory), (Residence::InMemory { keep_floats: true }, keeping));
        let plan = MemoryPlan::new(4000, 3000, 60, &options, 600_000_000).unwrap();
        let Residence::Banded { rows, keep_floats } = plan.residence else { panic!("{plan:?}") };
        assert!(plan.banded <= 600_000_000 && rows >= 16 && keep_floats, "{plan:?}");
        assert!(plan.describe().contains("band by band"), "{}", plan.describe());
        // Too small for the floats: fitted twice, still within the budget.
        let plan = MemoryPlan::new(4000, 3000, 60, &options, 250_000_000).unwrap();
        assert!(matches!(plan.residence, Residence::Banded { keep_floats: false, .. }), "{plan:?}");
        assert!(plan.banded <= 250_000_000);
        let e = MemoryPlan::new(4000, 3000, 60, &options, 50_000_000).unwrap_err();
        assert!(e.to_string().contains("band by band"), "{e}");
    }
}
