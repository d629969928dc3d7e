//! `ptm fit LIGHTS.lp -o OUT [--format F] [--basis ptm|hsh2|hsh3|rbf|rbf-interpolating|bilinear] [--threads T] [--leave-out IMG,…]`:
//! builds a PTM (or an HSH `.rti`) from photographs and their light directions, then reports how
//! well it predicts them (docs/fitting.md).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use ptm_core::{Basis, Layout};
use ptm_fit::{
    Capture, CaptureFiles, FitOptions, Fitted, PcaKind, PcaOptions, QualityReport, Rejection, Residence, Rounding,
    StoredCapture, assess, fit_in_memory, fit_pca, float_ceiling,
};
use ptm_io::{Registry, WriteOptions};

use crate::outln;

/// Arguments of `ptm fit`.
#[derive(clap::Args)]
pub struct Args {
    /// The light file: an optional count line, then `image x y z` per photograph; image paths
    /// are relative to the light file.
    lights: PathBuf,
    /// The file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// The format to write: LRGB, RGB, JPEG_LRGB or JPEG_RGB for the PTM basis, rti for HSH.
    /// Default: LRGB for the PTM basis, rti for HSH.
    #[arg(long)]
    format: Option<String>,
    /// The basis: ptm (HP's biquadratic, 6 terms), hsh2 (4 terms), hsh3 (9 terms), or Relight's
    /// PCA bases rbf and bilinear (written with --format relight); rbf-interpolating is an rbf
    /// map whose sample rows are solved to interpolate (docs/rti-formats.md).
    #[arg(long, default_value = "ptm")]
    basis: String,
    /// For rbf and bilinear: the principal components kept, one plane each.
    #[arg(long, default_value_t = 9)]
    planes: usize,
    /// For rbf: the width of the Gaussian that blends the capture's lights (default: the width
    /// that best predicts each photograph from the others; RelightLab's fixed 0.125 suits ~100 lights).
    #[arg(long)]
    sigma: Option<f32>,
    /// For bilinear: the side of the octahedral grid of sample lights.
    #[arg(long, default_value_t = 8)]
    resolution: u32,
    #[command(flatten)]
    threads: super::ThreadArgs,
    /// The memory the photographs and the fit may use, in bytes (suffixes K, M, G, T and KiB,
    /// MiB, GiB, TiB); default: 80% of the memory available now. When the decoded photographs
    /// do not fit, each is decoded once into a temporary row-band store on disk and the map is
    /// fitted band by band (the same bytes); the command says which it does and why.
    #[arg(long, value_parser = ptm_transforms::memory::parse_bytes, value_name = "BYTES")]
    memory: Option<u64>,
    /// Where the row-band store goes when the photographs do not fit in memory (a directory on
    /// a disk with room for the decoded photographs); default: the output's directory.
    #[arg(long, value_name = "DIR")]
    store_dir: Option<PathBuf>,
    /// Photographs to leave out of the fit, by name or 1-based position in the light file
    /// (comma-separated or repeated); the report gives the error on them.
    #[arg(long = "leave-out", value_delimiter = ',', value_name = "IMAGE")]
    leave_out: Vec<String>,
    /// Also report the unquantised least-squares fit's error (the ceiling of this model).
    #[arg(long)]
    ceiling: bool,
    /// Round each coefficient to its nearest byte instead of rounding each pixel's coefficients
    /// together so that its renders under the capture's lights move least (docs/fitting.md).
    #[arg(long)]
    nearest_rounding: bool,
    /// Leave out of each pixel's fit the samples darker than L (luminance 0..255: shadows),
    /// refitting on the rest when enough lights remain.
    #[arg(long, value_name = "L")]
    reject_dark: Option<u8>,
    /// Leave out of each pixel's fit the samples brighter than H (saturation, highlights).
    #[arg(long, value_name = "H")]
    reject_bright: Option<u8>,
    /// Skip the quality report.
    #[arg(long)]
    no_report: bool,
    /// JPEG quality for the JPEG formats (1 to 100).
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(u8).range(1..=100))]
    quality: u8,
}

/// Parses `ptm`, `hsh2`, `hsh3` (and `hsh1`, `hsh4`).
fn parse_basis(text: &str) -> Result<Basis, String> {
    match text.to_ascii_lowercase().as_str() {
        "ptm" => Ok(Basis::Ptm),
        s if s.starts_with("hsh") => s[3..]
            .parse::<u8>()
            .ok()
            .map(|order| Basis::Hsh { order })
            .filter(|b| b.is_valid())
            .ok_or_else(|| format!("'{text}': HSH orders are hsh1 to hsh4")),
        _ => Err(format!("'{text}' is not a basis: use ptm, hsh2 or hsh3")),
    }
}

/// The colour layout a format holds, and whether it fits the basis.
fn layout_of(format: &str, basis: Basis) -> Result<Layout> {
    let upper = format.to_ascii_uppercase();
    match (upper.as_str(), basis) {
        ("LRGB" | "JPEG_LRGB", Basis::Ptm) => Ok(Layout::Lrgb),
        ("RGB" | "JPEG_RGB", Basis::Ptm) => Ok(Layout::Rgb),
        ("RTI", Basis::Hsh { .. }) => Ok(Layout::Rgb),
        ("RTI", Basis::Ptm) => bail!("--format rti holds HSH maps: add --basis hsh2 or --basis hsh3"),
        ("LRGB" | "JPEG_LRGB" | "RGB" | "JPEG_RGB", Basis::Hsh { .. }) => {
            bail!("--format {format} is a PTM format; an HSH fit is written with --format rti")
        }
        _ => bail!("--format {format}: ptm fit writes LRGB, RGB, JPEG_LRGB, JPEG_RGB or rti"),
    }
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg:12} [{bar:40}] {pos}/{len} {elapsed}/{duration}")
            .expect("a valid progress template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

/// Fits, writes and reports.
pub fn run(args: Args) -> Result<()> {
    args.threads.install(|| fit_and_write(&args))
}

/// The directory of `path` (the current one for a bare name).
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.to_owned(),
        _ => PathBuf::from("."),
    }
}

fn fit_and_write(args: &Args) -> Result<()> {
    let pca = match args.basis.to_ascii_lowercase().as_str() {
        "rbf" => Some(PcaKind::Rbf { sigma: args.sigma }),
        "rbf-interpolating" => Some(PcaKind::RbfInterpolating { sigma: args.sigma }),
        "bilinear" => Some(PcaKind::Bilinear { resolution: args.resolution }),
        _ => None,
    };
    if let Some(kind) = pca {
        return fit_pca_and_write(args, kind);
    }
    let basis = parse_basis(&args.basis).map_err(anyhow::Error::msg)?;
    let format = args.format.clone().unwrap_or_else(|| if basis == Basis::Ptm { "LRGB" } else { "rti" }.into());
    let layout = layout_of(&format, basis)?;
    let registry = Registry::with_builtins();
    // A missing writer is an error before the photographs are read, not after the fit.
    registry.writer(&format).map_err(|k| ptm_io::WriteError::new(args.output.display().to_string(), k))?;

    // The output may not replace the light file or a photograph (checked before any work).
    let started = Instant::now();
    let files = CaptureFiles::open(&args.lights)?;
    let light_file = files.light_file();
    if super::same_file(&args.lights, &args.output) {
        bail!("{}: the output is the light file; choose another name", args.output.display());
    }
    if let Some(e) = light_file.entries.iter().find(|e| super::same_file(&e.path, &args.output)) {
        bail!(
            "{}: the output is the photograph {} (light file line {}); choose another name",
            args.output.display(),
            e.path.display(),
            e.line
        );
    }
    let held_out = files.indices_of(&args.leave_out)?;
    let rounding = if args.nearest_rounding { Rounding::Nearest } else { Rounding::Lattice };
    let rejection = (args.reject_dark.is_some() || args.reject_bright.is_some())
        .then(|| Rejection { dark: args.reject_dark.unwrap_or(0), bright: args.reject_bright.unwrap_or(255) });
    let options = FitOptions { basis, layout, held_out, rounding, rejection };
    let memory = args.memory.unwrap_or_else(ptm_transforms::memory::available);
    let plan = files.plan(&options, memory)?;
    eprintln!("ptm: {}", plan.describe());
    let (width, height, count) = (files.width(), files.height(), files.len());
    let headers = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let loading = bar(0, "decoding");
    let report_loading = |done: u64, total: u64| {
        loading.set_length(total);
        loading.set_position(done);
    };
    let photographs = match plan.residence {
        Residence::InMemory { keep_floats } => Photographs::Memory(files.decode(Some(&report_loading))?, keep_floats),
        Residence::Banded { rows, keep_floats } => {
            let dir = match &args.store_dir {
                Some(dir) => dir.clone(),
                None => parent_dir(&args.output),
            };
            Photographs::Disk(files.store(&dir, rows, keep_floats, Some(&report_loading))?)
        }
    };
    loading.finish_and_clear();
    let decoding = started.elapsed().as_secs_f64();
    for w in photographs.warnings() {
        eprintln!("ptm: warning: {w}");
    }

    let started = Instant::now();
    let fitting = bar(0, "fitting");
    let report_rows = |done: u64, total: u64| {
        fitting.set_length(total);
        fitting.set_position(done);
    };
    let (fitted, report) = photographs.fit(&options, !args.no_report, Some(&report_rows))?;
    fitting.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    for w in &fitted.warnings {
        eprintln!("ptm: warning: {w}");
    }
    let used = count - options.held_out.len();
    eprintln!(
        "fitted {used} photographs of {width} × {height} ({}, {}) in {seconds:.2} s{}: {:.0} Mpixel·images/s; condition number {:.1}",
        basis.label(),
        layout.name(),
        if report.is_some() { " with the report's sums" } else { "" },
        (width as usize * height as usize * used) as f64 / seconds / 1e6,
        fitted.condition
    );

    if let Some(r) = options.rejection {
        let [samples, refitted, too_few] = fitted.rejected;
        eprintln!(
            "rejected {samples} samples darker than {} or brighter than {}: {refitted} pixels refitted on the rest, {too_few} kept every sample (too few lights left)",
            r.dark, r.bright
        );
    }
    let started = Instant::now();
    let write_options = WriteOptions { jpeg_quality: args.quality, ..WriteOptions::default() };
    registry.save(&fitted.map, &args.output, &format, &write_options)?;
    let writing = started.elapsed().as_secs_f64();
    eprintln!(
        "stages: headers {headers:.3} s, decoding{} {decoding:.3} s, fitting{} {seconds:.3} s, writing {writing:.3} s; total {:.3} s",
        if matches!(photographs, Photographs::Disk(_)) { " into the store" } else { "" },
        if report.is_some() { " with the report" } else { "" },
        headers + decoding + seconds + writing
    );

    if let Some(report) = report {
        crate::out!("{}", report.to_text());
        if args.ceiling {
            let ceiling = photographs.float_ceiling(&options)?;
            print_gap(&report, &ceiling);
        }
    }
    Ok(())
}

/// The decoded photographs, in memory or in the row-band store on disk.
enum Photographs {
    /// With whether the plan keeps the float coefficients between the passes.
    Memory(Capture, bool),
    Disk(StoredCapture),
}

impl Photographs {
    fn warnings(&self) -> &[String] {
        match self {
            Self::Memory(c, _) => c.warnings(),
            Self::Disk(c) => c.warnings(),
        }
    }

    /// The fit, and the quality report (its sums taken in the fit's second pass) when `report`.
    fn fit(
        &self,
        options: &FitOptions,
        report: bool,
        progress: Option<ptm_fit::Progress<'_>>,
    ) -> Result<(Fitted, Option<QualityReport>)> {
        Ok(match (self, report) {
            (Self::Memory(c, keep_floats), _) => fit_in_memory(c, options, *keep_floats, report, progress)?,
            (Self::Disk(c), true) => c.fit_and_assess(options, progress).map(|(f, r)| (f, Some(r)))?,
            (Self::Disk(c), false) => (c.fit(options, progress)?, None),
        })
    }

    fn float_ceiling(&self, options: &FitOptions) -> Result<QualityReport> {
        Ok(match self {
            Self::Memory(c, _) => float_ceiling(c, options)?,
            Self::Disk(c) => c.float_ceiling(options)?,
        })
    }
}

/// `--basis rbf|bilinear`: the PCA fit of ptm_fit::pca, written as a Relight directory.
fn fit_pca_and_write(args: &Args, kind: PcaKind) -> Result<()> {
    let format = args.format.clone().unwrap_or_else(|| "relight".into());
    if format != "relight" {
        bail!("--basis {} maps are written with --format relight (Relight's web format)", args.basis);
    }
    let capture = Capture::load(&args.lights, None)?;
    for w in capture.warnings() {
        eprintln!("ptm: warning: {w}");
    }
    let held_out = capture.indices_of(&args.leave_out)?;
    let options = PcaOptions { kind, planes: args.planes, held_out };
    let started = Instant::now();
    let fitted = fit_pca(&capture, &options)?;
    eprintln!(
        "fitted {} photographs of {} × {} ({}) in {:.2} s",
        capture.photos().len() - options.held_out.len(),
        capture.width(),
        capture.height(),
        fitted.map.basis().label(),
        started.elapsed().as_secs_f64()
    );
    let registry = Registry::with_builtins();
    let write_options = WriteOptions { jpeg_quality: args.quality, ..WriteOptions::default() };
    registry.save(&fitted.map, &args.output, &format, &write_options)?;
    if !args.no_report {
        crate::out!("{}", assess(&capture, &fitted.map, &options.held_out).to_text());
    }
    Ok(())
}

/// Prints the float fit's PSNR and how far the written map is below it.
fn print_gap(report: &QualityReport, ceiling: &QualityReport) {
    for (label, ours, best) in
        [("fitted", report.fitted, ceiling.fitted), ("held out", report.held_out, ceiling.held_out)]
    {
        if let (Some(ours), Some(best)) = (ours, best) {
            outln!(
                "float least-squares ceiling, {label}: PSNR {:.3} dB; the written map is {:.3} dB below it",
                best.psnr,
                best.psnr - ours.psnr
            );
        }
    }
}
