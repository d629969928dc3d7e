//! `ptm info FILE`.

use std::path::PathBuf;

use anyhow::Result;
use ptm_core::QuantConvention;

use crate::outln;

/// Arguments of `ptm info`.
#[derive(clap::Args)]
pub struct Args {
    /// The file to describe.
    file: PathBuf,
}

/// Prints the file's format, version, size, scale, bias and memory use.
pub fn run(args: Args) -> Result<()> {
    let map = super::open_map(&args.file)?;
    let src = map.source();
    let q = map.quantisation();
    let list = |v: &[f32]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" ");
    outln!("file:      {}", args.file.display());
    outln!("format:    {}", src.format);
    outln!("version:   {}", src.version);
    outln!("size:      {} × {}", map.width(), map.height());
    outln!("basis:     {}", map.basis().label());
    outln!("layout:    {}", map.layout().name());
    let convention = match q.convention {
        QuantConvention::PtmScaleBias => "value = (byte − bias) · scale",
        QuantConvention::UnitScaleBias => "value = byte / 255 · scale + bias",
    };
    if q.is_shared() {
        outln!("scale:     {}", list(q.scale(0)));
        outln!("bias:      {}", list(q.bias(0)));
    } else {
        for c in 0..q.channels() {
            outln!("scale {c}:   {}", list(q.scale(c)));
            outln!("bias {c}:    {}", list(q.bias(c)));
        }
    }
    outln!("quantised: {convention}");
    for (label, value) in &src.details {
        outln!("{:<10} {value}", format!("{label}:"));
    }
    let bytes = map.bytes_in_memory();
    outln!("memory:    {bytes} bytes ({:.1} MiB)", bytes as f64 / f64::from(1 << 20));
    Ok(())
}
