//! `ptm fit LIGHTS.lp -o OUT [--format F] [--basis ptm|hsh2|hsh3] [--threads T] [--leave-out IMG,…]`:
//! builds a PTM (or an HSH `.rti`) from photographs and their light directions, then reports how
//! well it predicts them (docs/fitting.md).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use ptm_core::{Basis, Layout};
use ptm_fit::{Capture, FitOptions, QualityReport, Rounding, assess, fit, float_ceiling};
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
    /// The basis: ptm (HP's biquadratic, 6 terms), hsh2 (4 terms) or hsh3 (9 terms).
    #[arg(long, default_value = "ptm", value_parser = parse_basis)]
    basis: Basis,
    #[command(flatten)]
    threads: super::ThreadArgs,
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

fn fit_and_write(args: &Args) -> Result<()> {
    super::refuse_overwrite(&args.output, &[&args.lights])?;
    let format = args.format.clone().unwrap_or_else(|| if args.basis == Basis::Ptm { "LRGB" } else { "rti" }.into());
    let layout = layout_of(&format, args.basis)?;
    let registry = Registry::with_builtins();
    // A missing writer is an error before the photographs are read, not after the fit.
    registry.writer(&format).map_err(|k| ptm_io::WriteError::new(args.output.display().to_string(), k))?;

    let loading = bar(0, "decoding");
    let report_loading = |done: u64, total: u64| {
        loading.set_length(total);
        loading.set_position(done);
    };
    let capture = Capture::load(&args.lights, Some(&report_loading))?;
    loading.finish_and_clear();
    for w in capture.warnings() {
        eprintln!("ptm: warning: {w}");
    }
    let held_out = capture.indices_of(&args.leave_out)?;
    let rounding = if args.nearest_rounding { Rounding::Nearest } else { Rounding::Lattice };
    let options = FitOptions { basis: args.basis, layout, held_out, rounding };

    let started = Instant::now();
    let fitting = bar(0, "fitting");
    let report_rows = |done: u64, total: u64| {
        fitting.set_length(total);
        fitting.set_position(done);
    };
    let fitted = fit(&capture, &options, Some(&report_rows))?;
    fitting.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    for w in &fitted.warnings {
        eprintln!("ptm: warning: {w}");
    }
    let used = capture.photos().len() - options.held_out.len();
    eprintln!(
        "fitted {used} photographs of {} × {} ({}, {}) in {seconds:.2} s: {:.0} Mpixel·images/s; condition number {:.1}",
        capture.width(),
        capture.height(),
        args.basis.label(),
        layout.name(),
        (capture.pixel_count() * used) as f64 / seconds / 1e6,
        fitted.condition
    );

    let write_options = WriteOptions { jpeg_quality: args.quality, ..WriteOptions::default() };
    registry.save(&fitted.map, &args.output, &format, &write_options)?;

    if !args.no_report {
        let report = assess(&capture, &fitted.map, &options.held_out);
        crate::out!("{}", report.to_text());
        if args.ceiling {
            let ceiling = float_ceiling(&capture, &options)?;
            print_gap(&report, &ceiling);
        }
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
