//! A capture: photographs of one scene, each with the light it was taken under, decoded once to
//! 8-bit RGB and kept so (never as floats: 50 photographs of 2048² are 630 MB as bytes and would
//! be 2.5 GB as f32).

use std::path::Path;

use image::ImageReader;
use ptm_core::Light;
use rayon::prelude::*;

use crate::{FitError, LightFile, Progress};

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
        Self::load_within(light_file, u64::MAX, progress)
    }

    /// [`Capture::load`], refusing before anything is decoded when the decoded photographs and
    /// the fit's working memory ([`Capture::memory_needed`]) would exceed `memory` bytes.
    pub fn load_within(light_file: &Path, memory: u64, progress: Option<Progress<'_>>) -> Result<Self, FitError> {
        let lights = LightFile::read(light_file)?;
        let image_error = |entry: &crate::LightEntry, problem: String| FitError::Image {
            file: entry.path.display().to_string(),
            line: entry.line,
            problem,
        };
        let open = |entry: &crate::LightEntry| {
            ImageReader::open(&entry.path)
                .map_err(|e| image_error(entry, format!("cannot open the image named in the light file: {e}")))?
                .with_guessed_format()
                .map_err(|e| image_error(entry, format!("cannot read: {e}")))
        };
        let mut size = None;
        for entry in &lights.entries {
            let (width, height) =
                open(entry)?.into_dimensions().map_err(|e| image_error(entry, format!("not a readable image: {e}")))?;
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
        let needed = Self::memory_needed(width, height, lights.entries.len());
        if needed > memory {
            return Err(FitError::Memory { photos: lights.entries.len(), width, height, needed, budget: memory });
        }
        let done = std::sync::atomic::AtomicU64::new(0);
        let total = lights.entries.len() as u64;
        let photos = lights
            .entries
            .par_iter()
            .map(|entry| {
                let decoded =
                    open(entry)?.decode().map_err(|e| image_error(entry, format!("cannot decode the image: {e}")))?;
                if (decoded.width(), decoded.height()) != (width, height) {
                    return Err(image_error(entry, "the decoded size differs from the header's".into()));
                }
                let [x, y, z] = entry.direction.map(|v| v as f32);
                let photo = Photo {
                    name: entry.name.clone(),
                    light: Light::from_direction(x, y, z),
                    pixels: decoded.into_rgb8().into_raw(),
                };
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if let Some(p) = progress {
                    p(n, total);
                }
                Ok(photo)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut capture = Self::new(width, height, photos)?;
        capture.warnings = lights.warnings;
        Ok(capture)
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
        let mut out = Vec::with_capacity(items.len());
        for item in items {
            let by_name = self.photos.iter().position(|p| p.name == *item);
            let by_position =
                item.parse::<usize>().ok().filter(|&i| (1..=self.photos.len()).contains(&i)).map(|i| i - 1);
            let index =
                by_name.or(by_position).ok_or_else(|| FitError::UnknownLeaveOut(item.clone(), self.photos.len()))?;
            if !out.contains(&index) {
                out.push(index);
            }
        }
        Ok(out)
    }
}
