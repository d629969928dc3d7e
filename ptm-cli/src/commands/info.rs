//! `ptm info FILE`.

use std::path::PathBuf;

use anyhow::Result;
use ptm_core::QuantConvention;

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
    println!("file:      {}", args.file.display());
    println!("format:    {}", src.format);
    println!("version:   {}", src.version);
    println!("size:      {} × {}", map.width(), map.height());
    println!("basis:     {}", map.basis().label());
    println!("layout:    {}", map.layout().name());
    let convention = match q.convention {
        QuantConvention::PtmScaleBias => "value = (byte − bias) · scale",
        QuantConvention::UnitScaleBias => "value = byte / 255 · scale + bias",
    };
    if q.is_shared() {
        println!("scale:     {}", list(q.scale(0)));
        println!("bias:      {}", list(q.bias(0)));
    } else {
        for c in 0..q.channels() {
            println!("scale {c}:   {}", list(q.scale(c)));
            println!("bias {c}:    {}", list(q.bias(c)));
        }
    }
    println!("quantised: {convention}");
    for (label, value) in &src.details {
        println!("{:<10} {value}", format!("{label}:"));
    }
    let bytes = map.bytes_in_memory();
    println!("memory:    {bytes} bytes ({:.1} MiB)", bytes as f64 / f64::from(1 << 20));
    Ok(())
}
