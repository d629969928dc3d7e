//! `ptm surface FILE [--albedo A.png] [--height H.png] [--mesh M.ply|M.obj]`: the surface
//! recovered from a map (docs/capture.md): albedo, and a height map integrated from the normals
//! with a mesh of it.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ptm_fit::surface::{HeightMap, albedo};

/// Arguments of `ptm surface`.
#[derive(clap::Args)]
pub struct Args {
    /// The map (PTM, RTI or Relight).
    file: PathBuf,
    /// Write the albedo as an RGB PNG: the LRGB colour, or the reflectance under the light along
    /// each normal for RGB and HSH maps.
    #[arg(long, value_name = "ALBEDO.png")]
    albedo: Option<PathBuf>,
    /// Write the height (integrated from the normals) as a 16-bit grey PNG spanning its range.
    #[arg(long, value_name = "HEIGHT.png")]
    height: Option<PathBuf>,
    /// Write the height as a mesh: `.ply` (binary) or `.obj`; x, y and z in pixels.
    #[arg(long, value_name = "MESH.ply")]
    mesh: Option<PathBuf>,
    /// Use every N-th pixel for the mesh's vertices.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1024))]
    mesh_step: u32,
    /// Subtract the best-fitting plane from the height (a tilt of the object or the stage).
    #[arg(long)]
    flatten: bool,
}

/// Encodes `image` in memory and writes it atomically.
pub fn save_image(path: &Path, image: Option<image::DynamicImage>, format: image::ImageFormat) -> Result<()> {
    let image = image.context("internal error: image buffer size")?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    image.write_to(&mut bytes, format).with_context(|| format!("{}: cannot encode the image", path.display()))?;
    super::write_atomically(path, &bytes.into_inner())
}

/// Writes the outputs asked for.
pub fn run(args: Args) -> Result<()> {
    let outputs = [&args.albedo, &args.height, &args.mesh];
    if outputs.iter().all(|o| o.is_none()) {
        bail!("ptm surface writes nothing without --albedo, --height or --mesh");
    }
    for out in outputs.into_iter().flatten() {
        if super::same_file(&args.file, out) {
            bail!("{}: the output is the input map; choose another name", out.display());
        }
    }
    let mesh_kind = match &args.mesh {
        Some(m) => match m.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("ply") => Some(true),
            Some("obj") => Some(false),
            _ => bail!("{}: a mesh is written as .ply or .obj", m.display()),
        },
        None => None,
    };
    let map = super::open_map(&args.file)?;
    let (w, h) = (map.width(), map.height());
    if let Some(path) = &args.albedo {
        let image = image::RgbImage::from_raw(w, h, albedo(&map)).map(image::DynamicImage::ImageRgb8);
        save_image(path, image, image::ImageFormat::Png)?;
        eprintln!("wrote the albedo {}", path.display());
    }
    if args.height.is_none() && args.mesh.is_none() {
        return Ok(());
    }
    let spinner = super::progress::spinner("integrating the normals".to_owned());
    let mut height = HeightMap::integrate(map.normals());
    if args.flatten {
        height.remove_plane();
    }
    spinner.finish_and_clear();
    let (lo, hi) = height.range();
    if let Some(path) = &args.height {
        let (levels, step) = height.to_u16();
        let image = image::ImageBuffer::from_raw(w, h, levels).map(image::DynamicImage::ImageLuma16);
        save_image(path, image, image::ImageFormat::Png)?;
        eprintln!(
            "wrote the height {}: {lo:.3} to {hi:.3} pixels over 0 to 65535 (one level = {step:.3e} pixels)",
            path.display()
        );
    }
    if let (Some(path), Some(ply)) = (&args.mesh, mesh_kind) {
        let mut bytes = Vec::new();
        let step = args.mesh_step as usize;
        if ply { height.write_ply(&mut bytes, step) } else { height.write_obj(&mut bytes, step) }
            .context("internal error: writing the mesh to memory")?;
        super::write_atomically(path, &bytes)?;
        eprintln!("wrote the mesh {} (every {step} pixel(s); heights {lo:.3} to {hi:.3} pixels)", path.display());
    }
    Ok(())
}
