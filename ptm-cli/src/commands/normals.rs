//! `ptm normals FILE -o OUT.png`.

use std::path::PathBuf;

use anyhow::Result;

/// Arguments of `ptm normals`.
#[derive(clap::Args)]
pub struct Args {
    /// The file whose normals to write.
    file: PathBuf,
    /// The PNG to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// Writes the normals as (n + 1) / 2 in RGB.
pub fn run(args: Args) -> Result<()> {
    let map = super::open_map(&args.file)?;
    let spinner = super::progress::spinner(format!("computing the normals of {}", args.file.display()));
    let normals = map.normals();
    spinner.set_message(format!("writing {}", args.output.display()));
    let rgba = (0..map.pixel_count())
        .flat_map(|i| {
            let [x, y, z] = normals.get(i).map(|c| ((c + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8);
            [x, y, z, 255]
        })
        .collect();
    let saved = super::save_png(&args.output, map.width(), map.height(), rgba);
    spinner.finish_and_clear();
    saved
}
