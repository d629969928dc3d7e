//! `ptm normals FILE -o OUT.png`.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use ptm_core::Light;
use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};

/// Arguments of `ptm normals`.
#[derive(clap::Args)]
pub struct Args {
    /// The file whose normals to write.
    file: PathBuf,
    /// The PNG to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// Writes the normals as (n + 1) / 2 in RGB: the built-in `normals` effect over the whole map,
/// so the command and the effect cannot drift apart.
pub fn run(args: Args) -> Result<()> {
    super::refuse_overwrite(&args.output, &[&args.file])?;
    let map = Arc::new(super::open_map(&args.file)?);
    let spinner = super::progress::spinner(format!("computing the normals of {}", args.file.display()));
    let registry = EffectRegistry::with_builtins();
    let renderer = Renderer::new(registry.lookup("normals")?.clone(), Arc::clone(&map), &Params::default())?;
    let region = Region::full(&map);
    let rgba = renderer.render(&Frame { light: Light::OVERHEAD, region })?;
    spinner.set_message(format!("writing {}", args.output.display()));
    let saved = super::save_png(&args.output, region.output_width(), region.output_height(), &rgba);
    spinner.finish_and_clear();
    saved
}
