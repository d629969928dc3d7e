//! Sphere environment maps: generated ones, ones read from images, their blur pyramid, and the
//! seed's indexing by the reflection vector (its eqs. (5)–(8), OpenGL's sphere mapping).

use crate::blur;

/// Side of the generated maps.
const GENERATED_SIZE: usize = 256;
/// The smallest pyramid level's side.
const SMALLEST_LEVEL: usize = 4;

/// The environment maps generated in code, by name.
pub const GENERATED: [&str; 2] = ["sky", "studio"];

/// A sphere map: the environment as seen reflected in a mirror ball, as R, G, B planes in 0..1
/// with rows top-down (t = 1 at the top row).
#[derive(Clone, Debug, PartialEq)]
pub struct SphereMap {
    width: usize,
    height: usize,
    planes: [Vec<f32>; 3],
}

impl SphereMap {
    /// A map from a function of the world direction (x right, y up, z towards the viewer).
    pub fn from_directions(size: usize, colour: impl Fn([f32; 3]) -> [f32; 3]) -> Self {
        let mut planes = [vec![0.0; size * size], vec![0.0; size * size], vec![0.0; size * size]];
        for row in 0..size {
            for col in 0..size {
                let x = 2.0 * (col as f32 + 0.5) / size as f32 - 1.0;
                let y = 1.0 - 2.0 * (row as f32 + 0.5) / size as f32;
                // The ball's normal at this texel (pulled onto the disc outside it), and the view
                // ray (0, 0, −1) reflected about it: the direction this texel sees.
                let r2 = (x * x + y * y).min(1.0);
                let scale = if x * x + y * y > 1.0 { 1.0 / (x * x + y * y).sqrt() } else { 1.0 };
                let n = [x * scale, y * scale, (1.0 - r2).sqrt()];
                let d = [2.0 * n[2] * n[0], 2.0 * n[2] * n[1], 2.0 * n[2] * n[2] - 1.0];
                let c = colour(d);
                for (p, v) in planes.iter_mut().zip(c) {
                    p[row * size + col] = v.clamp(0.0, 1.0);
                }
            }
        }
        Self { width: size, height: size, planes }
    }

    /// One of the [`GENERATED`] maps.
    pub fn generated(name: &str) -> Option<Self> {
        match name {
            "sky" => Some(Self::from_directions(GENERATED_SIZE, sky)),
            "studio" => Some(Self::from_directions(GENERATED_SIZE, studio)),
            _ => None,
        }
    }

    /// A map from RGB8 pixels (rows top-down).
    pub fn from_rgb8(width: usize, height: usize, rgb: &[u8]) -> Option<Self> {
        if width == 0 || height == 0 || rgb.len() != width * height * 3 {
            return None;
        }
        let planes = [0, 1, 2].map(|c| rgb.iter().skip(c).step_by(3).map(|&v| f32::from(v) / 255.0).collect());
        Some(Self { width, height, planes })
    }

    /// Reads a PNG or JPEG sphere map; the error names the file.
    #[cfg(feature = "image-files")]
    pub fn from_file(path: &std::path::Path) -> Result<Self, String> {
        let image =
            image::open(path).map_err(|e| format!("cannot read the environment map {}: {e}", path.display()))?;
        let rgb = image.to_rgb8();
        Self::from_rgb8(rgb.width() as usize, rgb.height() as usize, rgb.as_raw())
            .ok_or_else(|| format!("the environment map {} is empty", path.display()))
    }

    /// Width and height in texels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The colour at sphere-map coordinates (s, t) in 0..1 (t up), bilinear, edges clamped.
    #[inline]
    pub fn sample(&self, s: f32, t: f32) -> [f32; 3] {
        let x = (s * self.width as f32 - 0.5).clamp(0.0, (self.width - 1) as f32);
        let y = ((1.0 - t) * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let (top, bottom) = (y0 * self.width, y1 * self.width);
        // A plain loop over the three planes, not `array::map` with a closure: the environment's
        // preparation calls this for every pixel, and the mapped form was not inlined (a call
        // per plane, a quarter of the preparation under perf).
        let mut out = [0.0; 3];
        for (o, p) in out.iter_mut().zip(&self.planes) {
            let upper = p[top + x0] + (p[top + x1] - p[top + x0]) * fx;
            let lower = p[bottom + x0] + (p[bottom + x1] - p[bottom + x0]) * fx;
            *o = upper + (lower - upper) * fy;
        }
        out
    }

    /// Blurred (three box passes of radius 1) and halved: the next pyramid level.
    fn reduced(&self) -> Self {
        let mut planes = self.planes.clone().map(|mut p| {
            blur::box_blur(&mut p, self.width, self.height, 1, 3);
            p
        });
        let (mut w, mut h) = (self.width, self.height);
        for p in &mut planes {
            let (half, hw, hh) = blur::half(p, self.width, self.height);
            *p = half;
            (w, h) = (hw, hh);
        }
        Self { width: w, height: h, planes }
    }
}

/// Sky above the horizon (brighter towards it), earth below, a sun up and to the right.
fn sky([x, y, z]: [f32; 3]) -> [f32; 3] {
    let sun = normalise([0.45, 0.6, 0.65]);
    let cos_sun = x * sun[0] + y * sun[1] + z * sun[2];
    let glow = (-(1.0 - cos_sun) * 120.0).exp() + 0.25 * (-(1.0 - cos_sun) * 12.0).exp();
    let base = if y >= 0.0 {
        let t = y.sqrt();
        lerp([0.85, 0.9, 1.0], [0.25, 0.45, 0.85], t)
    } else {
        let t = (-y).sqrt();
        lerp([0.45, 0.4, 0.33], [0.18, 0.14, 0.1], t)
    };
    [base[0] + glow, base[1] + 0.95 * glow, base[2] + 0.8 * glow]
}

/// A dark studio with two large soft boxes and a grey floor.
fn studio([x, y, z]: [f32; 3]) -> [f32; 3] {
    let soft_box = |centre: [f32; 3], size: f32| {
        let c = normalise(centre);
        let cos = x * c[0] + y * c[1] + z * c[2];
        let angle = cos.clamp(-1.0, 1.0).acos();
        let t = ((size - angle) / (0.35 * size)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let light = soft_box([-0.7, 0.5, 0.5], 0.45) + 0.8 * soft_box([0.75, 0.35, 0.55], 0.35);
    let floor = if y < -0.15 { 0.12 + 0.1 * (-y) } else { 0.06 };
    [floor + light, floor + light, floor + 1.02 * light]
}

#[inline]
fn lerp(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

fn normalise([x, y, z]: [f32; 3]) -> [f32; 3] {
    let len = (x * x + y * y + z * z).sqrt().max(f32::MIN_POSITIVE);
    [x / len, y / len, z / len]
}

/// A sphere map and its blurred, down-sampled levels: the "reflectance" (roughness) control
/// picks between them, so no blur ever runs per frame.
#[derive(Clone, Debug)]
pub struct Pyramid {
    levels: Vec<SphereMap>,
}

impl Pyramid {
    /// Builds every level down to a few texels.
    pub fn new(base: SphereMap) -> Self {
        let mut levels = vec![base];
        while let Some(last) = levels.last() {
            let (w, h) = last.size();
            if w.min(h) / 2 < SMALLEST_LEVEL {
                break;
            }
            let next = last.reduced();
            levels.push(next);
        }
        Self { levels }
    }

    /// The number of levels.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// The colour at (s, t) for roughness 0 (the sharp map) to 1 (the most blurred level),
    /// blending the two nearest levels.
    #[inline]
    pub fn sample(&self, roughness: f32, s: f32, t: f32) -> [f32; 3] {
        let level = roughness.clamp(0.0, 1.0) * (self.levels.len() - 1) as f32;
        let lo = level as usize;
        let hi = (lo + 1).min(self.levels.len() - 1);
        let f = level - lo as f32;
        let a = self.levels[lo].sample(s, t);
        if f <= 0.0 || hi == lo {
            return a;
        }
        lerp(a, self.levels[hi].sample(s, t), f)
    }
}

/// The pyramid of a generated map, built on first use and kept for the program's life.
pub fn generated_pyramid(name: &str) -> Option<&'static Pyramid> {
    use std::sync::OnceLock;
    static PYRAMIDS: [OnceLock<Pyramid>; GENERATED.len()] = [OnceLock::new(), OnceLock::new()];
    let i = GENERATED.iter().position(|g| *g == name)?;
    Some(PYRAMIDS[i].get_or_init(|| Pyramid::new(SphereMap::generated(name).expect("a generated map"))))
}

/// The sphere-map coordinates (s, t) seen at a surface point of normal `n` by a viewer on +z,
/// with the environment turned by `rotation` radians about Z: the seed's eq. (5) with I the
/// view vector (0, 0, 1), R = 2N(N·I) − I, then eqs. (6)–(8).
pub fn sphere_coordinates(n: [f32; 3], rotation: f32) -> (f32, f32) {
    sphere_coordinates_turned(n, rotation.sin_cos())
}

/// [`sphere_coordinates`] with the rotation given as its (sine, cosine), so that a loop over
/// pixels computes them once (a library call per pixel was a third of the environment's
/// preparation).
#[inline]
pub fn sphere_coordinates_turned(n: [f32; 3], (sin, cos): (f32, f32)) -> (f32, f32) {
    let r = [2.0 * n[2] * n[0], 2.0 * n[2] * n[1], 2.0 * n[2] * n[2] - 1.0];
    let (rx, ry) = (r[0] * cos - r[1] * sin, r[0] * sin + r[1] * cos);
    let m = (rx * rx + ry * ry + (r[2] + 1.0) * (r[2] + 1.0)).sqrt();
    if m <= 1e-6 {
        return (0.5, 0.5);
    }
    (rx / (2.0 * m) + 0.5, ry / (2.0 * m) + 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_surface_sees_the_centre_and_a_tilted_one_moves_along_its_tilt() {
        assert_eq!(sphere_coordinates([0.0, 0.0, 1.0], 0.3), (0.5, 0.5));
        // With the view on +z the reflection indexes the map at n_xy / 2 + 1/2.
        let n = normalise([0.3, -0.2, 0.9]);
        let (s, t) = sphere_coordinates(n, 0.0);
        assert!((s - (n[0] / 2.0 + 0.5)).abs() < 1e-5 && (t - (n[1] / 2.0 + 0.5)).abs() < 1e-5, "{s} {t}");
        let (s, t) = sphere_coordinates(n, std::f32::consts::FRAC_PI_2);
        assert!((s - (-n[1] / 2.0 + 0.5)).abs() < 1e-5 && (t - (n[0] / 2.0 + 0.5)).abs() < 1e-5);
    }

    #[test]
    fn generated_maps_differ_and_the_pyramid_smooths() {
        let sky = SphereMap::generated("sky").unwrap();
        let studio = SphereMap::generated("studio").unwrap();
        assert_ne!(sky, studio);
        assert!(SphereMap::generated("cave").is_none());
        // The sky is bluer at the top of the ball (looking up) than at the bottom (the ground).
        let (up, down) = (sky.sample(0.5, 0.95), sky.sample(0.5, 0.05));
        assert!(up[2] > down[2] + 0.2, "{up:?} {down:?}");
        let p = Pyramid::new(studio);
        assert!(p.levels() >= 5);
        let spread = |r: f32| {
            let v: Vec<f32> = (0..64).map(|i| p.sample(r, i as f32 / 63.0, 0.6)[0]).collect();
            v.iter().cloned().fold(f32::MIN, f32::max) - v.iter().cloned().fold(f32::MAX, f32::min)
        };
        assert!(spread(1.0) < spread(0.0) * 0.5, "{} {}", spread(1.0), spread(0.0));
    }
}
