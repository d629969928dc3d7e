//! One module per subcommand, plus what they share.

pub mod bench;
pub mod convert;
pub mod effects;
pub mod fit;
pub mod info;
pub mod normals;
pub mod plugin;
pub mod plugins;
pub mod progress;
pub mod render;

use std::path::Path;

use anyhow::{Context, Result};
use ptm_core::ReflectanceMap;

/// Opens a map with the built-in readers, with a progress bar, and prints the reader's warnings.
pub fn open_map(path: &Path) -> Result<ReflectanceMap> {
    let bar = progress::bytes(format!("reading {}", path.display()));
    let report = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let loaded = ptm_io::Registry::with_builtins().open_with_progress(path, Some(&report));
    bar.finish_and_clear();
    let loaded = loaded?;
    for w in &loaded.warnings {
        eprintln!("ptm: warning: {}: {w}", path.display());
    }
    Ok(loaded.map)
}

/// Writes an RGBA8 buffer as a PNG.
pub fn save_png(path: &Path, width: u32, height: u32, rgba: Vec<u8>) -> Result<()> {
    let image = image::RgbaImage::from_raw(width, height, rgba).context("internal error: image buffer size")?;
    image
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write PNG", path.display()))
}
