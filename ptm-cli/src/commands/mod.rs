//! One module per subcommand, plus what they share.

pub mod bench;
pub mod convert;
pub mod effects;
pub mod fit;
pub mod info;
pub mod lights;
pub mod normals;
pub mod plugin;
pub mod plugins;
pub mod progress;
pub mod render;
pub mod surface;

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

/// Whether two paths name the same existing file (after links: device and inode). A stand-in
/// until the shared helper of the safety work lands.
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
    }
}

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it over `path`, so
/// `path` is either the old file or the whole new one. A stand-in until the shared helper of
/// the safety work lands.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path.file_name().with_context(|| format!("{}: not a file name", path.display()))?;
    let temporary = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let written = (|| -> std::io::Result<()> {
        let mut file = std::fs::File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temporary, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    written.with_context(|| format!("{}: cannot write", path.display()))
}
