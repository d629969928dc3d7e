//! Captures made in code: a known map rendered under chosen lights, as an 8-bit camera would
//! record it. Tests fit them back, benchmarks time the fit, samples are built from them.

use ptm_core::synthetic::SeededRng;
use ptm_core::{FoldedWeights, Layout, Light, ReflectanceMap};
use rayon::prelude::*;

use crate::lights::Sphere;
use crate::{Capture, Photo};

/// `n` lights spread evenly over the hemisphere above `min_elevation` (radians): a Fibonacci
/// spiral in the (lu, lv) disc, so no two lights repeat and every direction is covered.
pub fn spread_lights(n: usize, min_elevation: f32) -> Vec<Light> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let rim = min_elevation.cos();
    (0..n)
        .map(|i| {
            let r = rim * ((i as f32 + 0.5) / n as f32).sqrt();
            let azimuth = i as f32 * golden;
            Light::new(r * azimuth.cos(), r * azimuth.sin())
        })
        .collect()
}

/// The value of pixel `i` of `map` under the light folded into `fold` (one fold per coefficient
/// channel), unclamped, on the 0..255 scale.
#[inline]
pub(crate) fn predict(map: &ReflectanceMap, fold: &[FoldedWeights; 3], i: usize) -> [f32; 3] {
    let terms = map.basis().term_count();
    let value = |s: usize| {
        fold[s].constant + (0..terms).map(|j| f32::from(map.plane(s, j)[i]) * fold[s].factors()[j]).sum::<f32>()
    };
    match map.layout() {
        Layout::Lrgb => {
            let l = value(0) / 255.0;
            [0, 1, 2].map(|c| f32::from(map.albedo()[c][i]) * l)
        }
        Layout::Rgb => [value(0), value(1), value(2)],
        Layout::Lum => [value(0); 3],
    }
}

/// Renders `map` under each light into photographs (rounded and clamped to bytes), named
/// `synthetic_NNN.png`.
pub fn render_capture(map: &ReflectanceMap, lights: &[Light]) -> Capture {
    let photos = lights
        .iter()
        .enumerate()
        .map(|(k, &light)| {
            let fold = map.quantisation().fold_channels(&map.weights(light));
            let mut pixels = vec![0u8; map.pixel_count() * 3];
            pixels.par_chunks_mut(3 * 4096).enumerate().for_each(|(chunk, out)| {
                for (n, px) in out.chunks_exact_mut(3).enumerate() {
                    let rgb = predict(map, &fold, chunk * 4096 + n);
                    for (o, v) in px.iter_mut().zip(rgb) {
                        *o = v.round().clamp(0.0, 255.0) as u8;
                    }
                }
            });
            Photo { name: format!("synthetic_{k:03}.png"), light, pixels }
        })
        .collect();
    Capture::new(map.width(), map.height(), photos).expect("photographs rendered at the map's size")
}

/// What a generated sphere-and-relief capture is made of, and what it should give back.
#[derive(Clone, Debug)]
pub struct SphereCapture {
    /// The photographs, named `photo_NNN.jpg` (JPEG-compressed and decoded again when a quality
    /// was given).
    pub capture: Capture,
    /// The true lights, in photograph order.
    pub lights: Vec<Light>,
    /// The spheres in the scene.
    pub spheres: Vec<Sphere>,
    /// The relief's height at each pixel centre (in pixels, rows top-down; also where a sphere
    /// hides it).
    pub height: Vec<f32>,
    /// The relief's unit normal at each pixel (x right, y up, z towards the camera).
    pub normals: Vec<[f32; 3]>,
    /// The JPEG bytes of each photograph, when they were compressed (to write them as files).
    pub jpeg: Vec<Vec<u8>>,
}

/// How to generate a [`SphereCapture`].
#[derive(Clone, Debug)]
pub struct SphereScene {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// The spheres (dark, glossy: diffuse albedo 0.06 and a sharp specular highlight that clips).
    pub spheres: Vec<Sphere>,
    /// The relief's steepest slope, as a ratio (height per pixel).
    pub relief_slope: f32,
    /// JPEG quality of each photograph (`None`: exact bytes).
    pub jpeg_quality: Option<u8>,
    /// Standard deviation of the sensor noise added before compression, in grey levels.
    pub noise: f32,
    /// The noise's seed.
    pub seed: u64,
}

impl SphereScene {
    /// A `width` × `height` relief with one sphere of radius 0.17 · height near the top-right
    /// corner, JPEG quality 90 and 1.5 grey levels of noise.
    pub fn new(width: u32, height: u32) -> Self {
        let r = f64::from(height) * 0.17;
        Self {
            width,
            height,
            spheres: vec![Sphere { cx: f64::from(width) - 1.35 * r, cy: 1.35 * r, radius: r }],
            relief_slope: 0.6,
            jpeg_quality: Some(90),
            noise: 1.5,
            seed: 7,
        }
    }

    /// The relief's height at (x, y) (pixels, y down) and its gradient (∂h/∂x, ∂h/∂y): two
    /// crossed waves and a dome, so the surface has slopes in every direction.
    fn relief(&self, x: f64, y: f64) -> (f64, [f64; 2]) {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let s = f64::from(self.relief_slope);
        let (kx, ky) = (2.0 * std::f64::consts::PI / (w / 3.0), 2.0 * std::f64::consts::PI / (h / 2.0));
        // Amplitudes chosen so the steepest slope is about `s`.
        let a = 0.35 * s / kx.max(ky);
        let wave = a * (kx * x).sin() * (ky * y).cos();
        let dwave = [a * kx * (kx * x).cos() * (ky * y).cos(), -a * ky * (kx * x).sin() * (ky * y).sin()];
        let (x0, y0, sigma) = (0.3 * w, 0.6 * h, 0.15 * h);
        let b = 0.6 * s * sigma;
        let g = (-((x - x0).powi(2) + (y - y0).powi(2)) / (2.0 * sigma * sigma)).exp();
        let dome = b * g;
        let ddome = [-b * g * (x - x0) / (sigma * sigma), -b * g * (y - y0) / (sigma * sigma)];
        (wave + dome, [dwave[0] + ddome[0], dwave[1] + ddome[1]])
    }

    /// Renders the scene under `lights` (an orthographic camera looking down −z).
    pub fn render(&self, lights: &[Light]) -> SphereCapture {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut height = vec![0f32; w * h];
        let mut normals = vec![[0f32, 0.0, 1.0]; w * h];
        for y in 0..h {
            for x in 0..w {
                let (z, [gx, gy]) = self.relief(x as f64 + 0.5, y as f64 + 0.5);
                // y up: ∂h/∂Y = −∂h/∂y; n ∝ (−∂h/∂X, −∂h/∂Y, 1).
                let n = [-gx, gy, 1.0];
                let len = (n[0] * n[0] + n[1] * n[1] + 1.0).sqrt();
                height[y * w + x] = z as f32;
                normals[y * w + x] = n.map(|c| (c / len) as f32);
            }
        }
        let albedo = |x: usize, y: usize| -> [f32; 3] {
            let t = ((x as f32 / w as f32) * 6.0).sin() * ((y as f32 / h as f32) * 4.0).cos();
            [0.78 + 0.12 * t, 0.62 - 0.1 * t, 0.45 + 0.05 * t]
        };
        let photos: Vec<(Photo, Vec<u8>)> = lights
            .par_iter()
            .enumerate()
            .map(|(k, &light)| {
                let l = light.direction();
                let mut rng = SeededRng::new(self.seed.wrapping_mul(1_000_003).wrapping_add(k as u64));
                let mut pixels = vec![0u8; w * h * 3];
                for y in 0..h {
                    for x in 0..w {
                        let i = y * w + x;
                        let n = normals[i];
                        let shade = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
                        let relief = albedo(x, y).map(|a| 255.0 * a * shade);
                        // A pixel on the sphere's edge mixes the sphere and the relief by coverage.
                        let rgb = match self.sphere_at(x, y) {
                            Some(sphere) => {
                                let (on_sphere, coverage) = sphere_pixel(sphere, x, y, l);
                                relief.map(|r| coverage * on_sphere + (1.0 - coverage) * r)
                            }
                            None => relief,
                        };
                        for (c, v) in rgb.into_iter().enumerate() {
                            let noisy = v + self.noise * gaussian(&mut rng);
                            pixels[i * 3 + c] = noisy.round().clamp(0.0, 255.0) as u8;
                        }
                    }
                }
                let mut jpeg = Vec::new();
                if let Some(quality) = self.jpeg_quality {
                    let encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, quality);
                    image::ImageEncoder::write_image(
                        encoder,
                        &pixels,
                        self.width,
                        self.height,
                        image::ExtendedColorType::Rgb8,
                    )
                    .expect("JPEG encoding of an in-memory image");
                    pixels = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
                        .expect("decoding the JPEG just encoded")
                        .into_rgb8()
                        .into_raw();
                }
                let ext = if self.jpeg_quality.is_some() { "jpg" } else { "png" };
                (Photo { name: format!("photo_{k:03}.{ext}"), light, pixels }, jpeg)
            })
            .collect();
        let (photos, jpeg): (Vec<_>, Vec<_>) = photos.into_iter().unzip();
        SphereCapture {
            capture: Capture::new(self.width, self.height, photos).expect("photographs rendered at the scene's size"),
            lights: lights.to_vec(),
            spheres: self.spheres.clone(),
            height,
            normals,
            jpeg: if self.jpeg_quality.is_some() { jpeg } else { Vec::new() },
        }
    }

    fn sphere_at(&self, x: usize, y: usize) -> Option<&Sphere> {
        self.spheres.iter().find(|b| sphere_coverage(b, x, y) > 0.0)
    }
}

impl SphereCapture {
    /// Writes the photographs (as JPEG, or PNG when uncompressed) and a light file with the
    /// true lights into `dir`; returns the light file's path.
    pub fn write(&self, dir: &std::path::Path) -> std::io::Result<std::path::PathBuf> {
        let mut lp = format!("{}\n", self.lights.len());
        for (k, photo) in self.capture.photos().iter().enumerate() {
            let path = dir.join(&photo.name);
            match self.jpeg.get(k) {
                Some(bytes) => std::fs::write(&path, bytes)?,
                None => image::save_buffer(
                    &path,
                    &photo.pixels,
                    self.capture.width(),
                    self.capture.height(),
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(std::io::Error::other)?,
            }
            let [x, y, z] = photo.light.direction();
            lp += &format!("{} {x:.9} {y:.9} {z:.9}\n", photo.name);
        }
        let lp_path = dir.join("true.lp");
        std::fs::write(&lp_path, lp)?;
        Ok(lp_path)
    }
}

/// A standard normal number (Box–Muller).
fn gaussian(rng: &mut SeededRng) -> f32 {
    let u = rng.unit().max(1e-7);
    let v = rng.unit();
    (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
}

/// Subsamples per pixel side for the sphere's edge and highlight.
const SUPERSAMPLE: usize = 4;

/// The fraction of pixel (x, y) that the sphere covers, on a 4 × 4 grid of samples.
fn sphere_coverage(sphere: &Sphere, x: usize, y: usize) -> f32 {
    let (dx, dy) = (x as f64 + 0.5 - sphere.cx, y as f64 + 0.5 - sphere.cy);
    if (dx * dx + dy * dy).sqrt() > sphere.radius + 1.0 {
        return 0.0;
    }
    let mut inside = 0;
    for sy in 0..SUPERSAMPLE {
        for sx in 0..SUPERSAMPLE {
            let u = x as f64 + (sx as f64 + 0.5) / SUPERSAMPLE as f64 - sphere.cx;
            let v = y as f64 + (sy as f64 + 0.5) / SUPERSAMPLE as f64 - sphere.cy;
            if u * u + v * v < sphere.radius * sphere.radius {
                inside += 1;
            }
        }
    }
    inside as f32 / (SUPERSAMPLE * SUPERSAMPLE) as f32
}

/// The part of pixel (x, y) on a dark glossy sphere under light `l` (orthographic view along
/// +z): its mean value over the 4 × 4 samples that fall on the sphere, and the fraction that do.
/// Diffuse albedo 0.06 plus a Phong lobe of exponent 2000 that is 3 × white at its peak, so the
/// highlight clips at 255.
fn sphere_pixel(sphere: &Sphere, x: usize, y: usize, l: [f32; 3]) -> (f32, f32) {
    let (mut sum, mut inside) = (0.0f64, 0);
    for sy in 0..SUPERSAMPLE {
        for sx in 0..SUPERSAMPLE {
            let u = (x as f64 + (sx as f64 + 0.5) / SUPERSAMPLE as f64 - sphere.cx) / sphere.radius;
            let v = -(y as f64 + (sy as f64 + 0.5) / SUPERSAMPLE as f64 - sphere.cy) / sphere.radius;
            let r2 = u * u + v * v;
            if r2 >= 1.0 {
                continue;
            }
            inside += 1;
            let n = [u, v, (1.0 - r2).sqrt()];
            let l = l.map(f64::from);
            let nl = n[0] * l[0] + n[1] * l[1] + n[2] * l[2];
            // The mirror direction of the light; the camera looks along +z.
            let reflected_z = 2.0 * nl * n[2] - l[2];
            let specular = if nl > 0.0 { 3.0 * 255.0 * reflected_z.max(0.0).powi(2000) } else { 0.0 };
            sum += (255.0 * 0.06 * nl.max(0.0) + specular).min(255.0);
        }
    }
    if inside == 0 {
        return (0.0, 0.0);
    }
    ((sum / f64::from(inside)) as f32, inside as f32 / (SUPERSAMPLE * SUPERSAMPLE) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_lights_stay_above_the_elevation() {
        let lights = spread_lights(40, 0.3);
        assert_eq!(lights.len(), 40);
        for l in &lights {
            assert!(l.lw() >= 0.3f32.sin() - 1e-5, "{l:?}");
        }
        assert!(lights.windows(2).all(|w| w[0] != w[1]));
    }
}
