//! A capture: photographs of one scene, each with the light it was taken under, decoded once to
//! 8-bit RGB and kept so (never as floats: 50 photographs of 2048² are 630 MB as bytes and would
//! be 2.5 GB as f32).

use std::path::Path;

use image::{ImageDecoder, ImageReader};
use ptm_core::Light;
use rayon::prelude::*;

use crate::{FitError, LightEntry, LightFile, MemoryPlan, Progress};

/// One photograph: interleaved RGB bytes, rows top-down, and its light.
#[derive(Clone, Debug)]
pub struct Photo {
    /// The name shown in reports (the light file's name for it).
    pub name: String,
    /// The light it was taken under.
    pub light: Light,
    /// width · height · 3 bytes, R G B per pixel, rows top-down.
    pub pixels: Vec<u8>,
}

/// Photographs of one size with their lights.
#[derive(Clone, Debug)]
pub struct Capture {
    width: u32,
    height: u32,
    photos: Vec<Photo>,
    warnings: Vec<String>,
}

/// A light file whose photographs have been checked from their headers (each exists, is a
/// readable image, and all have one size) but not decoded yet: then decoded into memory
/// ([`CaptureFiles::decode`]) or into a row-band store on disk ([`CaptureFiles::store`]), as
/// [`CaptureFiles::plan`] chooses for a memory budget.
#[derive(Clone, Debug)]
pub struct CaptureFiles {
    pub(crate) lights: LightFile,
    pub(crate) width: u32,
    pub(crate) height: u32,
}

impl CaptureFiles {
    /// Reads the light file and every photograph's header.
    pub fn open(light_file: &Path) -> Result<Self, FitError> {
        let lights = LightFile::read(light_file)?;
        let mut size = None;
        for entry in &lights.entries {
            let (width, height) = open_image(entry)?
                .into_dimensions()
                .map_err(|e| image_error(entry, format!("not a readable image: {e}")))?;
            match size {
                None => size = Some((width, height, entry)),
                Some((w, h, first)) if (w, h) != (width, height) => {
                    return Err(FitError::SizeMismatch {
                        file: entry.path.display().to_string(),
                        width,
                        height,
                        first: first.path.display().to_string(),
                        first_width: w,
                        first_height: h,
                    });
                }
                Some(_) => {}
            }
        }
        let (width, height, _) = size.expect("a light file has at least one entry");
        Ok(Self { lights, width, height })
    }

    /// Pixels per row.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The light file read.
    pub fn light_file(&self) -> &LightFile {
        &self.lights
    }

    /// As [`Capture::indices_of`], before anything is decoded.
    pub fn indices_of(&self, items: &[String]) -> Result<Vec<usize>, FitError> {
        let names: Vec<&str> = self.lights.entries.iter().map(|e| e.name.as_str()).collect();
        indices_of(&names, items)
    }

    /// Photographs.
    pub fn len(&self) -> usize {
        self.lights.entries.len()
    }

    /// Whether there are none (never: a light file has at least one entry).
    pub fn is_empty(&self) -> bool {
        self.lights.entries.is_empty()
    }

    /// The bytes of the decoded photographs (3 a pixel).
    pub fn decoded_bytes(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height) * 3 * self.len() as u64
    }

    /// Where a fit with `options` within `memory` bytes holds the photographs
    /// ([`MemoryPlan::new`]).
    pub fn plan(&self, options: &crate::FitOptions, memory: u64) -> Result<MemoryPlan, FitError> {
        MemoryPlan::new(self.width, self.height, self.len(), options, memory)
    }

    /// Decodes every photograph into memory, in parallel; `progress` is told (images decoded,
    /// images).
    pub fn decode(self, progress: Option<Progress<'_>>) -> Result<Capture, FitError> {
        let (width, height) = (self.width, self.height);
        let done = std::sync::atomic::AtomicU64::new(0);
        let total = self.len() as u64;
        let photos = self
            .lights
            .entries
            .par_iter()
            .map(|entry| {
                let photo = decode_photo(entry, width, height)?;
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if let Some(p) = progress {
                    p(n, total);
                }
                Ok(photo)
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        let mut capture = Capture::new(width, height, photos)?;
        capture.warnings = self.lights.warnings;
        Ok(capture)
    }
}

/// An error about the photograph of a light file entry.
pub(crate) fn image_error(entry: &LightEntry, problem: String) -> FitError {
    FitError::Image { file: entry.path.display().to_string(), line: entry.line, problem }
}

fn open_image(entry: &LightEntry) -> Result<ImageReader<std::io::BufReader<std::fs::File>>, FitError> {
    ImageReader::open(&entry.path)
        .map_err(|e| image_error(entry, format!("cannot open the image named in the light file: {e}")))?
        .with_guessed_format()
        .map_err(|e| image_error(entry, format!("cannot read: {e}")))
}

/// Decodes the photograph of `entry`, which must be `width` × `height`, to 8-bit RGB in
/// `pixels`, reusing its allocation when the file is 8-bit RGB already (most JPEGs): a fresh
/// buffer per photograph would be paged in anew each time. Returns the photograph's light.
pub(crate) fn decode_photo_into(
    entry: &LightEntry,
    width: u32,
    height: u32,
    pixels: &mut Vec<u8>,
) -> Result<Light, FitError> {
    let decoder =
        open_image(entry)?.into_decoder().map_err(|e| image_error(entry, format!("cannot decode the image: {e}")))?;
    if decoder.color_type() != image::ColorType::Rgb8 {
        let photo = decode_photo(entry, width, height)?;
        *pixels = photo.pixels;
        return Ok(photo.light);
    }
    if decoder.dimensions() != (width, height) {
        return Err(image_error(entry, "the decoded size differs from the header's".into()));
    }
    pixels.resize(width as usize * height as usize * 3, 0);
    decoder.read_image(pixels).map_err(|e| image_error(entry, format!("cannot decode the image: {e}")))?;
    let [x, y, z] = entry.direction.map(|v| v as f32);
    Ok(Light::from_direction(x, y, z))
}

/// Decodes the photograph of `entry`, which must be `width` × `height`, to 8-bit RGB.
pub(crate) fn decode_photo(entry: &LightEntry, width: u32, height: u32) -> Result<Photo, FitError> {
    let decoded =
        open_image(entry)?.decode().map_err(|e| image_error(entry, format!("cannot decode the image: {e}")))?;
    if (decoded.width(), decoded.height()) != (width, height) {
        return Err(image_error(entry, "the decoded size differs from the header's".into()));
    }
    let [x, y, z] = entry.direction.map(|v| v as f32);
    Ok(Photo {
        name: entry.name.clone(),
        light: Light::from_direction(x, y, z),
        pixels: decoded.into_rgb8().into_raw(),
    })
}

impl Capture {
    /// A capture from photographs already in memory; checks that each has width · height · 3 bytes.
    pub fn new(width: u32, height: u32, photos: Vec<Photo>) -> Result<Self, FitError> {
        let expected = width as usize * height as usize * 3;
        if let Some(p) = photos.iter().find(|p| p.pixels.len() != expected) {
            return Err(FitError::PixelCount { name: p.name.clone(), width, height, expected, found: p.pixels.len() });
        }
        Ok(Self { width, height, photos, warnings: Vec::new() })
    }

    /// Reads a light file and decodes its photographs (JPEG, PNG or TIFF).
    ///
    /// Everything that can be checked without decoding is checked first, so a bad capture fails
    /// before any long work: each image must exist and be a readable image of the same size as
    /// the first. `progress` is told (images decoded, images).
    pub fn load(light_file: &Path, progress: Option<Progress<'_>>) -> Result<Self, FitError> {
        CaptureFiles::open(light_file)?.decode(progress)
    }

    /// [`Capture::load`], refusing before anything is decoded when the decoded photographs and
    /// the fit's working memory ([`Capture::memory_needed`]) would exceed `memory` bytes.
    /// ([`CaptureFiles::plan`] chooses the row-band store on disk instead.)
    pub fn load_within(light_file: &Path, memory: u64, progress: Option<Progress<'_>>) -> Result<Self, FitError> {
        let files = CaptureFiles::open(light_file)?;
        let needed = Self::memory_needed(files.width, files.height, files.len());
        if needed > memory {
            return Err(FitError::Memory {
                photos: files.len(),
                width: files.width,
                height: files.height,
                needed,
                banded: None,
                budget: memory,
            });
        }
        files.decode(progress)
    }

    /// The bytes a fit of `photos` photographs of `width` × `height` needs: the decoded RGB
    /// bytes, plus a quarter of them for the fit's float coefficients and the map (see
    /// `fit.rs`), plus one photograph being decoded per core.
    pub fn memory_needed(width: u32, height: u32, photos: usize) -> u64 {
        let photo = u64::from(width) * u64::from(height) * 3;
        let decoding = rayon::current_num_threads().min(photos) as u64;
        photo * photos as u64 + photo * photos as u64 / 4 + photo * 2 * decoding
    }

    /// Pixels per row.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// width · height.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The photographs in light-file order.
    pub fn photos(&self) -> &[Photo] {
        &self.photos
    }

    /// Warnings from reading the light file (e.g. normalised light vectors).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The bytes the decoded photographs take.
    pub fn decoded_bytes(&self) -> usize {
        self.photos.iter().map(|p| p.pixels.len()).sum()
    }

    /// The indices of the photographs named by `items`: each an image name as in the light file
    /// or a 1-based position.
    pub fn indices_of(&self, items: &[String]) -> Result<Vec<usize>, FitError> {
        let names: Vec<&str> = self.photos.iter().map(|p| p.name.as_str()).collect();
        indices_of(&names, items)
    }
}

/// The indices of the photographs named by `items` among `names`: each an image name or a
/// 1-based position.
pub(crate) fn indices_of(names: &[&str], items: &[String]) -> Result<Vec<usize>, FitError> {
    let mut out = Vec::with_capacity(items.len());
    for item in items {
        let by_name = names.iter().position(|n| n == item);
        let by_position = item.parse::<usize>().ok().filter(|&i| (1..=names.len()).contains(&i)).map(|i| i - 1);
        let index = by_name.or(by_position).ok_or_else(|| FitError::UnknownLeaveOut(item.clone(), names.len()))?;
        if !out.contains(&index) {
            out.push(index);
        }
    }
    Ok(out)
}
