//! Light directions from the highlight on a reflective sphere photographed with the object, as
//! RTIBuilder's highlight detection and RelightLab's sphere tool do it (the method of Mudge et
//! al., "Image-based empirical information acquisition, scientific reliability, and long-term
//! digital preservation for the natural sciences and cultural heritage", Eurographics 2008):
//!
//! 1. **The sphere** ([`find_spheres`]): a dark or chrome sphere is the darkest round region of the
//!    per-pixel median of the photographs (the median drops the moving highlight). The median
//!    is split at Otsu's threshold, round dark regions are kept, and each circle is refined to
//!    sub-pixel accuracy: rays from the centre find where the median crosses halfway between
//!    the sphere and its surroundings, and a least-squares (Kåsa) circle is fitted through those
//!    edge points, with outliers dropped.
//! 2. **The highlight** in each photograph: the pixels inside the sphere brighter than halfway
//!    between the sphere's median and its peak, in 8-connected blobs. The centroid of the
//!    brightest blob, weighted by how far each pixel is above the threshold, is the highlight;
//!    clipped pixels (255) all weigh the same, so a saturated blob gives its centre. A second
//!    blob of comparable weight, or no pixel far enough above the sphere, is refused.
//! 3. **The light**: the sphere's normal at the highlight reflects the view direction into the
//!    light, l = 2 (n·v) n − v; v is +z for an orthographic camera, or the ray through the
//!    highlight pixel for a perspective camera with a known focal length.
//!
//! With several spheres the directions are averaged and their disagreement is reported.

use std::path::Path;

use image::ImageReader;
use rayon::prelude::*;

use crate::{FitError, LUMA};

/// A sphere in a photograph: centre and radius in pixels, with the image's top-left corner at
/// (0, 0), so pixel (i, j) covers i..i+1 × j..j+1 and its centre is (i + 0.5, j + 0.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre, x (right).
    pub cx: f64,
    /// Centre, y (down).
    pub cy: f64,
    /// Radius.
    pub radius: f64,
}

/// A photograph reduced to its luminance (Rec. 601), which is all the detection needs: one
/// byte a pixel instead of three.
#[derive(Clone, Debug)]
pub struct GreyPhoto {
    /// The name used in messages and in the light file.
    pub name: String,
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// width · height bytes, rows top-down.
    pub luma: Vec<u8>,
}

impl GreyPhoto {
    /// From interleaved RGB bytes.
    pub fn from_rgb(name: impl Into<String>, width: u32, height: u32, rgb: &[u8]) -> Self {
        let luma = rgb
            .chunks_exact(3)
            .map(|p| (LUMA[0] * f32::from(p[0]) + LUMA[1] * f32::from(p[1]) + LUMA[2] * f32::from(p[2])).round() as u8)
            .collect();
        Self { name: name.into(), width, height, luma }
    }

    /// Decodes an image file (JPEG, PNG or TIFF) to luminance.
    pub fn load(path: &Path, name: impl Into<String>) -> Result<Self, FitError> {
        let error = |problem: String| FitError::Image { file: path.display().to_string(), line: 0, problem };
        let image = ImageReader::open(path)
            .map_err(|e| error(format!("cannot open: {e}")))?
            .with_guessed_format()
            .map_err(|e| error(format!("cannot read: {e}")))?
            .decode()
            .map_err(|e| error(format!("cannot decode the image: {e}")))?;
        let rgb = image.into_rgb8();
        Ok(Self::from_rgb(name, rgb.width(), rgb.height(), rgb.as_raw()))
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> u8 {
        self.luma[y * self.width as usize + x]
    }
}

/// The camera model used to turn a highlight into a light direction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Camera {
    /// Parallel rays along the optical axis: right when the sphere is small and far away.
    #[default]
    Orthographic,
    /// A pinhole camera with the focal length in pixels (focal length in mm × image width in
    /// pixels / sensor width in mm) and the principal point at the image centre.
    Perspective {
        /// Focal length in pixels.
        focal: f64,
    },
}

/// How to detect the lights.
#[derive(Clone, Debug)]
pub struct DetectOptions {
    /// The spheres, when known; empty finds them automatically ([`find_spheres`]).
    pub spheres: Vec<Sphere>,
    /// Refine given spheres to sub-pixel accuracy from the photographs.
    pub refine: bool,
    /// The camera model.
    pub camera: Camera,
    /// How much brighter than the sphere's median (grey levels) a highlight's peak must be.
    pub min_contrast: u8,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self { spheres: Vec::new(), refine: true, camera: Camera::Orthographic, min_contrast: 60 }
    }
}

/// A highlight found in one photograph on one sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Highlight {
    /// Sub-pixel centre, x.
    pub x: f64,
    /// Sub-pixel centre, y.
    pub y: f64,
    /// Pixels in the blob.
    pub pixels: usize,
    /// Of those, pixels at 255.
    pub clipped: usize,
}

/// The light found for one photograph.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectedLight {
    /// The photograph's name.
    pub name: String,
    /// Unit direction: x right, y up, z towards the camera.
    pub direction: [f64; 3],
    /// The highlight on each sphere, in [`Detection::spheres`] order.
    pub highlights: Vec<Highlight>,
    /// The largest angle (degrees) between one sphere's direction and the mean (0 with one sphere).
    pub disagreement: f64,
}

/// The result of [`detect`].
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The spheres used (found or given, refined when asked).
    pub spheres: Vec<Sphere>,
    /// One light per photograph, in order.
    pub lights: Vec<DetectedLight>,
}

/// Finds the spheres, the highlight on each in every photograph, and the lights.
///
/// Every photograph is examined before an error is returned, so the error lists all the
/// photographs without a usable highlight.
pub fn detect(photos: &[GreyPhoto], options: &DetectOptions) -> Result<Detection, FitError> {
    let first = photos.first().ok_or_else(|| detection_error("the photographs", "no photographs were given"))?;
    if let Some(p) = photos.iter().find(|p| (p.width, p.height) != (first.width, first.height)) {
        return Err(FitError::SizeMismatch {
            file: p.name.clone(),
            width: p.width,
            height: p.height,
            first: first.name.clone(),
            first_width: first.width,
            first_height: first.height,
        });
    }
    let spheres = if options.spheres.is_empty() {
        find_spheres(photos)?
    } else {
        for s in &options.spheres {
            let fits = s.radius >= 3.0
                && s.cx - s.radius >= 0.0
                && s.cy - s.radius >= 0.0
                && s.cx + s.radius <= f64::from(first.width)
                && s.cy + s.radius <= f64::from(first.height);
            if !fits {
                return Err(detection_error(
                    &first.name,
                    &format!(
                        "the sphere at ({}, {}) with radius {} does not lie inside the {} × {} photograph (or is under 3 pixels)",
                        s.cx, s.cy, s.radius, first.width, first.height
                    ),
                ));
            }
        }
        if options.refine {
            let median = median_image(photos);
            options
                .spheres
                .iter()
                .map(|s| refine_circle(&median, first.width, first.height, *s).unwrap_or(*s))
                .collect()
        } else {
            options.spheres.clone()
        }
    };
    let results: Vec<Result<DetectedLight, String>> = photos
        .par_iter()
        .map(|photo| {
            let highlights = spheres
                .iter()
                .map(|s| find_highlight(photo, s, options.min_contrast))
                .collect::<Result<Vec<_>, _>>()?;
            let directions: Vec<[f64; 3]> = spheres
                .iter()
                .zip(&highlights)
                .map(|(s, h)| light_from_highlight(s, h.x, h.y, options.camera, photo.width, photo.height))
                .collect();
            let mean = normalise(directions.iter().fold([0.0; 3], |a, d| [a[0] + d[0], a[1] + d[1], a[2] + d[2]]));
            let disagreement = directions.iter().map(|d| angle_between(*d, mean)).fold(0.0, f64::max);
            Ok(DetectedLight { name: photo.name.clone(), direction: mean, highlights, disagreement })
        })
        .collect();
    let problems: Vec<String> = results.iter().filter_map(|r| r.as_ref().err().cloned()).collect();
    if !problems.is_empty() {
        return Err(FitError::Highlights(problems));
    }
    Ok(Detection { spheres, lights: results.into_iter().filter_map(Result::ok).collect() })
}

fn detection_error(file: &str, problem: &str) -> FitError {
    FitError::Detection { file: file.to_owned(), problem: problem.to_owned() }
}

/// The angle between two unit vectors, in degrees.
pub fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    dot.clamp(-1.0, 1.0).acos().to_degrees()
}

fn normalise(v: [f64; 3]) -> [f64; 3] {
    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if len > 0.0 { v.map(|c| c / len) } else { [0.0, 0.0, 1.0] }
}

/// The light direction (x right, y up, z towards the camera) that puts the mirror highlight of
/// `sphere` at image point (x, y).
pub fn light_from_highlight(sphere: &Sphere, x: f64, y: f64, camera: Camera, width: u32, height: u32) -> [f64; 3] {
    match camera {
        Camera::Orthographic => {
            let u = (x - sphere.cx) / sphere.radius;
            let v = -(y - sphere.cy) / sphere.radius;
            let r2 = u * u + v * v;
            // A highlight measured just past the rim is taken at the rim.
            let (u, v) = if r2 > 1.0 { (u / r2.sqrt(), v / r2.sqrt()) } else { (u, v) };
            let n = [u, v, (1.0 - u * u - v * v).max(0.0).sqrt()];
            // l = 2 (n·v) n − v with v = (0, 0, 1).
            normalise([2.0 * n[2] * n[0], 2.0 * n[2] * n[1], 2.0 * n[2] * n[2] - 1.0])
        }
        Camera::Perspective { focal } => {
            // Camera coordinates: x right, y down, z forward; the sphere has radius 1 at distance
            // d along the ray through its centre, where its angular radius is atan(R / f').
            let (px, py) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
            let towards_centre = [sphere.cx - px, sphere.cy - py, focal];
            let axis_length = (towards_centre[0].powi(2) + towards_centre[1].powi(2) + focal * focal).sqrt();
            let angular_radius = (sphere.radius / axis_length).atan();
            let centre = normalise(towards_centre).map(|c| c / angular_radius.sin());
            let ray = normalise([x - px, y - py, focal]);
            let along = ray[0] * centre[0] + ray[1] * centre[1] + ray[2] * centre[2];
            let centre_sq = centre.iter().map(|c| c * c).sum::<f64>();
            let t = along - (along * along - centre_sq + 1.0).max(0.0).sqrt();
            let n = normalise([t * ray[0] - centre[0], t * ray[1] - centre[1], t * ray[2] - centre[2]]);
            let view = ray.map(|c| -c);
            let nv = n[0] * view[0] + n[1] * view[1] + n[2] * view[2];
            let l = [0, 1, 2].map(|i| 2.0 * nv * n[i] - view[i]);
            normalise([l[0], -l[1], -l[2]])
        }
    }
}

/// Per-pixel median luminance of up to 15 photographs spread over the capture.
fn median_image(photos: &[GreyPhoto]) -> Vec<u8> {
    let step = photos.len().div_ceil(15).max(1);
    let chosen: Vec<&GreyPhoto> = photos.iter().step_by(step).collect();
    let w = photos[0].width as usize;
    let mut out = vec![0u8; photos[0].luma.len()];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let mut values = Vec::with_capacity(chosen.len());
        for (x, o) in row.iter_mut().enumerate() {
            values.clear();
            values.extend(chosen.iter().map(|p| p.luma[y * w + x]));
            values.sort_unstable();
            *o = values[values.len() / 2];
        }
    });
    out
}

/// Otsu's threshold of a grey image: the level that best separates two classes.
fn otsu(image: &[u8]) -> u8 {
    let mut histogram = [0u64; 256];
    image.iter().for_each(|&v| histogram[v as usize] += 1);
    let total = image.len() as f64;
    let sum_all: f64 = histogram.iter().enumerate().map(|(v, &n)| v as f64 * n as f64).sum();
    let (mut below, mut sum_below, mut best, mut level) = (0.0, 0.0, -1.0, 0u8);
    for (v, &n) in histogram.iter().enumerate() {
        below += n as f64;
        sum_below += v as f64 * n as f64;
        let above = total - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let between = below * above * (sum_below / below - (sum_all - sum_below) / above).powi(2);
        if between > best {
            (best, level) = (between, v as u8);
        }
    }
    level
}

/// Connected regions (8-connected) of `mask`: the pixel indices of each.
fn regions(mask: &[bool], width: usize, height: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let mut region = vec![start];
        let mut next = 0;
        while next < region.len() {
            let i = region[next];
            next += 1;
            let (x, y) = ((i % width) as isize, (i / width) as isize);
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= width as isize || ny >= height as isize {
                    continue;
                }
                let j = ny as usize * width + nx as usize;
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    region.push(j);
                }
            }
        }
        out.push(region);
    }
    out
}

/// Finds the dark round spheres of a capture (see the module documentation), largest first:
/// every round dark region at least 30% of the largest one's area.
pub fn find_spheres(photos: &[GreyPhoto]) -> Result<Vec<Sphere>, FitError> {
    let (w, h) = (photos[0].width as usize, photos[0].height as usize);
    let median = median_image(photos);
    let level = otsu(&median);
    let mask: Vec<bool> = median.iter().map(|&v| v <= level).collect();
    let mut round: Vec<(usize, Sphere)> = regions(&mask, w, h)
        .into_iter()
        .filter(|r| r.len() >= 50)
        .filter_map(|r| {
            let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
            for &i in &r {
                let (x, y) = (i % w, i / w);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
            let (bw, bh) = ((x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64);
            let aspect = bw / bh;
            let fill = r.len() as f64 / (bw * bh);
            let is_round = (0.85..=1.18).contains(&aspect) && (0.68..=0.86).contains(&fill);
            is_round.then(|| {
                let sphere =
                    Sphere { cx: (x0 + x1 + 1) as f64 / 2.0, cy: (y0 + y1 + 1) as f64 / 2.0, radius: (bw + bh) / 4.0 };
                (r.len(), sphere)
            })
        })
        .collect();
    round.sort_by_key(|r| std::cmp::Reverse(r.0));
    let largest = round.first().map_or(0, |r| r.0);
    let found: Vec<Sphere> = round
        .into_iter()
        .filter(|r| r.0 * 10 >= largest * 3)
        .map(|(_, s)| refine_circle(&median, w as u32, h as u32, s).unwrap_or(s))
        .collect();
    if found.is_empty() {
        return Err(detection_error(
            "the photographs",
            "no dark round sphere was found in the median of the photographs; give it with --sphere CX,CY,R (pixels)",
        ));
    }
    Ok(found)
}

/// Bilinear sample of a grey image at (x, y) in pixel coordinates (centres at +0.5).
fn sample(image: &[u8], width: usize, height: usize, x: f64, y: f64) -> Option<f64> {
    let (fx, fy) = (x - 0.5, y - 0.5);
    if fx < 0.0 || fy < 0.0 || fx >= (width - 1) as f64 || fy >= (height - 1) as f64 {
        return None;
    }
    let (ix, iy) = (fx as usize, fy as usize);
    let (tx, ty) = (fx - ix as f64, fy - iy as f64);
    let v = |x: usize, y: usize| f64::from(image[y * width + x]);
    let top = v(ix, iy) * (1.0 - tx) + v(ix + 1, iy) * tx;
    let bottom = v(ix, iy + 1) * (1.0 - tx) + v(ix + 1, iy + 1) * tx;
    Some(top * (1.0 - ty) + bottom * ty)
}

/// Refines a circle to the sub-pixel edge of the dark disc in `median`; `None` when too few
/// edge points are found.
fn refine_circle(median: &[u8], width: u32, height: u32, start: Sphere) -> Option<Sphere> {
    let (w, h) = (width as usize, height as usize);
    let mut circle = start;
    for _ in 0..3 {
        let inside = {
            let mut values: Vec<u8> = Vec::new();
            let r = circle.radius * 0.5;
            for y in (circle.cy - r).max(0.0) as usize..((circle.cy + r) as usize).min(h) {
                for x in (circle.cx - r).max(0.0) as usize..((circle.cx + r) as usize).min(w) {
                    if (x as f64 + 0.5 - circle.cx).powi(2) + (y as f64 + 0.5 - circle.cy).powi(2) < r * r {
                        values.push(median[y * w + x]);
                    }
                }
            }
            values.sort_unstable();
            f64::from(*values.get(values.len() / 2)?)
        };
        let rays = 360;
        let mut points = Vec::with_capacity(rays);
        for k in 0..rays {
            let a = k as f64 * std::f64::consts::TAU / rays as f64;
            let (dx, dy) = (a.cos(), a.sin());
            let at = |r: f64| sample(median, w, h, circle.cx + r * dx, circle.cy + r * dy);
            let Some(outside) = at(circle.radius * 1.3) else { continue };
            if outside - inside < 10.0 {
                continue;
            }
            let level = (inside + outside) / 2.0;
            let step = 0.05;
            let mut r = circle.radius * 0.7;
            let mut previous = match at(r) {
                Some(v) => v,
                None => continue,
            };
            while r < circle.radius * 1.3 {
                let Some(v) = at(r + step) else { break };
                if previous < level && v >= level {
                    let t = (level - previous) / (v - previous);
                    let edge = r + t * step;
                    points.push((circle.cx + edge * dx, circle.cy + edge * dy));
                    break;
                }
                previous = v;
                r += step;
            }
        }
        let mut fitted = fit_circle(&points)?;
        // Drop edge points more than 1.5 pixels off (a highlight or the relief in the way), refit.
        let kept: Vec<_> = points
            .iter()
            .copied()
            .filter(|&(x, y)| (((x - fitted.cx).powi(2) + (y - fitted.cy).powi(2)).sqrt() - fitted.radius).abs() < 1.5)
            .collect();
        if kept.len() >= 20 {
            fitted = fit_circle(&kept)?;
        }
        circle = fitted;
    }
    Some(circle)
}

/// Kåsa's least-squares circle: minimises Σ (x² + y² + D x + E y + F)².
fn fit_circle(points: &[(f64, f64)]) -> Option<Sphere> {
    if points.len() < 20 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    // Centred coordinates keep the normal equations well conditioned.
    let (mut suu, mut svv, mut suv, mut suuu, mut svvv, mut suvv, mut svuu) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y) in points {
        let (u, v) = (x - mx, y - my);
        suu += u * u;
        svv += v * v;
        suv += u * v;
        suuu += u * u * u;
        svvv += v * v * v;
        suvv += u * v * v;
        svuu += v * u * u;
    }
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-12 {
        return None;
    }
    let bu = 0.5 * (suuu + suvv);
    let bv = 0.5 * (svvv + svuu);
    let uc = (bu * svv - bv * suv) / det;
    let vc = (suu * bv - suv * bu) / det;
    let radius = (uc * uc + vc * vc + (suu + svv) / n).sqrt();
    Some(Sphere { cx: mx + uc, cy: my + vc, radius })
}

/// The highlight on `sphere` in `photo`, or why there is none.
fn find_highlight(photo: &GreyPhoto, sphere: &Sphere, min_contrast: u8) -> Result<Highlight, String> {
    let (w, h) = (photo.width as usize, photo.height as usize);
    let r = sphere.radius * 0.98;
    let (x0, y0) = ((sphere.cx - r).floor().max(0.0) as usize, (sphere.cy - r).floor().max(0.0) as usize);
    let (x1, y1) = (((sphere.cx + r).ceil() as usize).min(w), ((sphere.cy + r).ceil() as usize).min(h));
    let (bw, bh) = (x1 - x0, y1 - y0);
    let inside =
        |x: usize, y: usize| (x as f64 + 0.5 - sphere.cx).powi(2) + (y as f64 + 0.5 - sphere.cy).powi(2) < r * r;
    let mut values = Vec::with_capacity(bw * bh);
    let mut peak = 0u8;
    for y in y0..y1 {
        for x in x0..x1 {
            if inside(x, y) {
                let v = photo.at(x, y);
                values.push(v);
                peak = peak.max(v);
            }
        }
    }
    values.sort_unstable();
    let body = values.get(values.len() / 2).copied().unwrap_or(0);
    let place = format!("the sphere at ({:.1}, {:.1}) r {:.1}", sphere.cx, sphere.cy, sphere.radius);
    if u16::from(peak) < u16::from(body) + u16::from(min_contrast) {
        return Err(format!(
            "{}: no highlight on {place}: its brightest pixel is {peak}, the sphere's median {body} (a highlight must be {min_contrast} brighter)",
            photo.name
        ));
    }
    let threshold = f64::from(body) + 0.5 * f64::from(peak - body);
    let mask: Vec<bool> = (0..bw * bh)
        .map(|i| inside(x0 + i % bw, y0 + i / bw) && f64::from(photo.at(x0 + i % bw, y0 + i / bw)) > threshold)
        .collect();
    let mut blobs: Vec<(f64, Highlight)> = regions(&mask, bw, bh)
        .into_iter()
        .map(|region| {
            let (mut weight, mut sx, mut sy, mut clipped) = (0.0, 0.0, 0.0, 0);
            for &i in &region {
                let (x, y) = (x0 + i % bw, y0 + i / bw);
                let v = photo.at(x, y);
                let wgt = f64::from(v) - threshold;
                weight += wgt;
                sx += wgt * (x as f64 + 0.5);
                sy += wgt * (y as f64 + 0.5);
                clipped += usize::from(v == 255);
            }
            (weight, Highlight { x: sx / weight, y: sy / weight, pixels: region.len(), clipped })
        })
        .collect();
    blobs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (weight, best) = blobs[0];
    if let Some(&(second_weight, second)) = blobs.get(1)
        && second_weight >= 0.15 * weight
        && second.pixels >= 2
    {
        return Err(format!(
            "{}: two highlights on {place}, at ({:.1}, {:.1}) and ({:.1}, {:.1}); one light per photograph is needed",
            photo.name, best.x, best.y, second.x, second.y
        ));
    }
    Ok(best)
}

/// A contact sheet: for every photograph a `tile` × `tile` crop around the first sphere, with the
/// sphere's circle in green and the detected highlight as a red cross; tiles in rows of up to 8.
pub fn contact_sheet(photos: &[GreyPhoto], detection: &Detection, tile: u32) -> image::RgbImage {
    let columns = photos.len().clamp(1, 8) as u32;
    let rows = (photos.len() as u32).div_ceil(columns);
    let gap = 2;
    let mut sheet =
        image::RgbImage::from_pixel(columns * (tile + gap) + gap, rows * (tile + gap) + gap, image::Rgb([32, 32, 32]));
    let Some(sphere) = detection.spheres.first() else { return sheet };
    let half = sphere.radius * 1.25;
    let scale = 2.0 * half / f64::from(tile);
    let (w, h) = (photos[0].width as usize, photos[0].height as usize);
    for (k, (photo, light)) in photos.iter().zip(&detection.lights).enumerate() {
        let (ox, oy) = ((k as u32 % columns) * (tile + gap) + gap, (k as u32 / columns) * (tile + gap) + gap);
        let to_image = |tx: f64, ty: f64| (sphere.cx - half + tx * scale, sphere.cy - half + ty * scale);
        for ty in 0..tile {
            for tx in 0..tile {
                let (x, y) = to_image(f64::from(tx) + 0.5, f64::from(ty) + 0.5);
                let v = sample(&photo.luma, w, h, x, y).unwrap_or(0.0) as u8;
                let d = ((x - sphere.cx).powi(2) + (y - sphere.cy).powi(2)).sqrt();
                let colour = if (d - sphere.radius).abs() < scale * 0.6 { [40, 220, 40] } else { [v, v, v] };
                sheet.put_pixel(ox + tx, oy + ty, image::Rgb(colour));
            }
        }
        if let Some(hl) = light.highlights.first() {
            let (cx, cy) = ((hl.x - (sphere.cx - half)) / scale, (hl.y - (sphere.cy - half)) / scale);
            for d in -5i32..=5 {
                for (px, py) in [(cx + f64::from(d), cy), (cx, cy + f64::from(d))] {
                    if px >= 0.0 && py >= 0.0 && px < f64::from(tile) && py < f64::from(tile) {
                        sheet.put_pixel(ox + px as u32, oy + py as u32, image::Rgb([255, 40, 40]));
                    }
                }
            }
        }
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthographic_reflection() {
        let s = Sphere { cx: 50.0, cy: 50.0, radius: 10.0 };
        // The centre reflects the camera direction: the light is overhead.
        let l = light_from_highlight(&s, 50.0, 50.0, Camera::Orthographic, 100, 100);
        assert!(angle_between(l, [0.0, 0.0, 1.0]) < 1e-9);
        // At 45° of the normal, the light is grazing from the right (image x), at y up.
        let off = 10.0 * std::f64::consts::FRAC_1_SQRT_2;
        let l = light_from_highlight(&s, 50.0 + off, 50.0, Camera::Orthographic, 100, 100);
        assert!(angle_between(l, [1.0, 0.0, 0.0]) < 1e-9, "{l:?}");
        let l = light_from_highlight(&s, 50.0, 50.0 - off, Camera::Orthographic, 100, 100);
        assert!(angle_between(l, [0.0, 1.0, 0.0]) < 1e-9, "{l:?}");
    }

    #[test]
    fn perspective_tends_to_orthographic() {
        let s = Sphere { cx: 50.0, cy: 50.0, radius: 10.0 };
        let ortho = light_from_highlight(&s, 55.0, 47.0, Camera::Orthographic, 100, 100);
        let far = light_from_highlight(&s, 55.0, 47.0, Camera::Perspective { focal: 1e6 }, 100, 100);
        assert!(angle_between(ortho, far) < 0.01, "{ortho:?} {far:?}");
        let near = light_from_highlight(&s, 55.0, 47.0, Camera::Perspective { focal: 60.0 }, 100, 100);
        assert!(angle_between(ortho, near) > 1.0, "a close camera sees the sphere from an angle");
    }

    #[test]
    fn circle_fit_is_exact_on_a_circle() {
        let points: Vec<_> =
            (0..50).map(|k| f64::from(k) * 0.1257).map(|a| (3.0 + 7.0 * a.cos(), -2.0 + 7.0 * a.sin())).collect();
        let c = fit_circle(&points).unwrap();
        assert!((c.cx - 3.0).abs() < 1e-9 && (c.cy + 2.0).abs() < 1e-9 && (c.radius - 7.0).abs() < 1e-9, "{c:?}");
    }
}
