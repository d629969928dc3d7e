//! `ptm convert IN OUT --format FORMAT`.

use std::path::PathBuf;

use anyhow::Result;
use clap::builder::PossibleValuesParser;
use ptm_io::{Registry, WriteOptions};

/// Arguments of `ptm convert`.
#[derive(clap::Args)]
pub struct Args {
    /// The file to read.
    input: PathBuf,
    /// The file (or directory) to write.
    output: PathBuf,
    /// The format to write. Maps of another colour layout are converted where that is
    /// meaningful (docs/formats-supported.md).
    #[arg(long, ignore_case = true, value_parser = PossibleValuesParser::new(writer_names()))]
    format: String,
    /// JPEG quality for the JPEG-based formats (1 to 100).
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(u8).range(1..=100))]
    quality: u8,
    /// Crop the width to a multiple of 8, which RTIViewer needs for JPEG PTMs.
    #[arg(long)]
    crop_width_to_multiple_of_8: bool,
}

/// The names of the built-in writers, for `--help` and for checking `--format`.
fn writer_names() -> Vec<&'static str> {
    Registry::with_builtins().writers().map(|w| w.name()).collect()
}

/// Reads one format and writes another. `convert IN IN` is allowed: the whole map is read
/// before the atomic write replaces IN, so a failure leaves IN as it was.
pub fn run(args: Args) -> Result<()> {
    let registry = Registry::with_builtins();
    let map = super::open_map(&args.input)?;
    let options =
        WriteOptions { jpeg_quality: args.quality, crop_width_to_multiple_of_8: args.crop_width_to_multiple_of_8 };
    let spinner = super::progress::spinner(format!("writing {}", args.output.display()));
    let saved = registry.save(&map, &args.output, &args.format, &options);
    spinner.finish_and_clear();
    saved?;
    Ok(())
}
