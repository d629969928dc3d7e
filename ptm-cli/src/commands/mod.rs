//! One module per subcommand, plus what they share: opening a map, writing a PNG, refusing to
//! write over an input, the worker pool and standard output.

pub mod bench;
pub mod convert;
pub mod effects;
pub mod fit;
pub mod info;
pub mod lights;
pub mod normals;
pub mod output;
pub mod plugin;
pub mod plugins;
pub mod progress;
pub mod render;
pub mod surface;

use std::path::Path;

use anyhow::{Context, Result};
use image::ImageEncoder;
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

/// Refuses, before any work, to write `output` when it is one of `inputs` (after links), with a
/// message naming both. Every command that writes a file calls it with everything it reads.
pub fn refuse_overwrite<P: AsRef<Path>>(output: &Path, inputs: &[P]) -> Result<()> {
    Ok(ptm_io::guard::refuse_overwrite(output, inputs)?)
}

/// Writes an RGBA8 buffer as a PNG, atomically: a failure leaves an existing file as it was.
pub fn save_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    ptm_io::atomic::write_atomically(path, |out| {
        image::codecs::png::PngEncoder::new(out).write_image(rgba, width, height, image::ExtendedColorType::Rgba8)
    })
    .with_context(|| format!("{}: cannot write PNG", path.display()))
}

/// The most worker threads any command starts: more only cost memory and start-up time, and an
/// absurd count (`--threads 100000`) would exhaust the system's thread limit.
pub const MAX_THREADS: u64 = 256;

/// The `--threads` option of every command that takes one, capped at [`MAX_THREADS`].
#[derive(clap::Args, Debug, Default, Clone, Copy)]
pub struct ThreadArgs {
    /// Worker threads, 1 to 256 (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=MAX_THREADS))]
    pub threads: Option<u64>,
}

impl ThreadArgs {
    /// Runs `work` on a pool of the requested size (the global pool when none was asked for).
    pub fn install<T: Send>(&self, work: impl FnOnce() -> Result<T> + Send) -> Result<T> {
        match self.threads {
            Some(t) => rayon::ThreadPoolBuilder::new()
                .num_threads(t as usize)
                .build()
                .context("cannot start the worker threads")?
                .install(work),
            None => work(),
        }
    }
}

/// Whether two paths name the same existing file (after links: device and inode).
pub fn same_file(a: &Path, b: &Path) -> bool {
    ptm_io::guard::same_file(a, b)
}

/// Writes `bytes` through a temporary beside `path`, renamed into place ([`ptm_io::atomic`]).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    ptm_io::atomic::write_atomically(path, |w| w.write_all(bytes))
        .with_context(|| format!("cannot write {}", path.display()))
}
