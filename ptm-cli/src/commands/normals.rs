//! `ptm normals FILE -o OUT.png|OUT.tif|OUT.exr [--depth 8|16] [--convention opengl|directx]`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Result, bail};
use ptm_core::Light;
use ptm_fit::surface::{NormalConvention, encode_normals_u8, encode_normals_u16, normals_f32};
use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};

/// Arguments of `ptm normals`.
#[derive(clap::Args)]
pub struct Args {
    /// The file whose normals to write.
    file: PathBuf,
    /// The image to write: `.png` (8 or 16 bits, (n + 1) / 2 per channel), or `.tif`/`.tiff` or
    /// `.exr` (OpenEXR) as 32-bit float, n itself in −1..1.
    #[arg(short, long)]
    output: PathBuf,
    /// Bits per channel of a PNG: 8 or 16.
    #[arg(long, default_value_t = 8, value_parser = parse_depth)]
    depth: u8,
    /// Which way green points: opengl (y up, as RTIViewer, Blender) or directx (y down, as
    /// Unreal, 3ds Max).
    #[arg(long, default_value = "opengl", value_parser = parse_convention)]
    convention: NormalConvention,
}

fn parse_depth(text: &str) -> Result<u8, String> {
    match text {
        "8" => Ok(8),
        "16" => Ok(16),
        _ => Err(format!("'{text}': a PNG normal map has 8 or 16 bits per channel")),
    }
}

fn parse_convention(text: &str) -> Result<NormalConvention, String> {
    match text.to_ascii_lowercase().as_str() {
        "opengl" | "gl" | "y-up" => Ok(NormalConvention::OpenGl),
        "directx" | "dx" | "y-down" => Ok(NormalConvention::DirectX),
        _ => Err(format!("'{text}': use opengl (y up) or directx (y down)")),
    }
}

/// What an output path's extension asks for.
enum Kind {
    Png,
    FloatTiff,
    FloatExr,
}

fn kind_of(path: &Path) -> Result<Kind> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => Ok(Kind::Png),
        Some("tif" | "tiff") => Ok(Kind::FloatTiff),
        Some("exr") => Ok(Kind::FloatExr),
        _ => bail!("{}: write the normals as .png (8 or 16 bits), or .tif or .exr (32-bit float)", path.display()),
    }
}

/// Writes the normals. The 8-bit OpenGL PNG is the built-in `normals` effect over the whole map,
/// so that it and the effect cannot drift apart; the other forms encode the same normal map.
pub fn run(args: Args) -> Result<()> {
    // An output that is the input is refused first, whatever its name says.
    super::refuse_overwrite(&args.output, &[&args.file])?;
    let kind = kind_of(&args.output)?;
    let map = Arc::new(super::open_map(&args.file)?);
    let spinner = super::progress::spinner(format!("computing the normals of {}", args.file.display()));
    let (w, h) = (map.width(), map.height());
    let saved = match (kind, args.depth, args.convention) {
        (Kind::Png, 8, NormalConvention::OpenGl) => {
            let registry = EffectRegistry::with_builtins();
            let renderer = Renderer::new(registry.lookup("normals")?.clone(), Arc::clone(&map), &Params::default())?;
            let region = Region::full(&map);
            let rgba = renderer.render(&Frame { light: Light::OVERHEAD, region })?;
            spinner.set_message(format!("writing {}", args.output.display()));
            super::save_png(&args.output, region.output_width(), region.output_height(), &rgba)
        }
        (Kind::Png, 8, convention) => {
            let image = image::RgbImage::from_raw(w, h, encode_normals_u8(map.normals(), convention));
            super::surface::save_image(&args.output, image.map(image::DynamicImage::ImageRgb8), image::ImageFormat::Png)
        }
        (Kind::Png, _, convention) => {
            let image = image::ImageBuffer::from_raw(w, h, encode_normals_u16(map.normals(), convention));
            super::surface::save_image(
                &args.output,
                image.map(image::DynamicImage::ImageRgb16),
                image::ImageFormat::Png,
            )
        }
        (kind @ (Kind::FloatTiff | Kind::FloatExr), _, convention) => {
            let image = image::Rgb32FImage::from_raw(w, h, normals_f32(map.normals(), convention));
            let format =
                if matches!(kind, Kind::FloatExr) { image::ImageFormat::OpenExr } else { image::ImageFormat::Tiff };
            super::surface::save_image(&args.output, image.map(image::DynamicImage::ImageRgb32F), format)
        }
    };
    spinner.finish_and_clear();
    saved
}
