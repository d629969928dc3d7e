//! The built-in sample: a relief with cast shadows and a glossy glaze, made in code so that the
//! viewer shows something worth relighting before any file is opened.
//!
//! How it is made, as a PTM is made in a dome (the seed, §2): a height field is rendered under
//! [`SAMPLE_LIGHTS`] directional lights with Lambert diffuse plus Blinn-Phong specular and
//! cast shadows (a march over the height field towards the light), then each pixel's six
//! biquadratic PTM coefficients are fitted to those renders by least squares (docs/formats.md
//! §2.2). The light directions are the same for every pixel, so the fit is one 6 × N
//! pseudo-inverse applied to every pixel's N samples. The result is an RGB PTM, so highlights
//! stay white on coloured clay.

use ptm_core::{Basis, Layout, Light, MapParts, ModelError, Quantisation, ReflectanceMap, SourceInfo};

/// The side of the sample the viewer opens with no file.
pub const DEFAULT_SAMPLE_SIZE: u32 = 512;

/// Lights of the virtual dome: rings of elevations × azimuths, plus one overhead.
pub const SAMPLE_LIGHTS: usize = ELEVATIONS_DEG.len() * AZIMUTHS + 1;

const ELEVATIONS_DEG: [f32; 4] = [15.0, 32.0, 50.0, 70.0];
const AZIMUTHS: usize = 12;
const PTM_TERMS: usize = 6;
/// Blinn-Phong exponent and weight of the glaze.
const GLAZE_EXPONENT: f32 = 40.0;
const GLAZE_SPECULAR: f32 = 0.45;
/// Weight of the clay's faint sheen.
const CLAY_SPECULAR: f32 = 0.08;
const DIFFUSE: f32 = 0.85;

/// Generates the sample at `size` × `size` pixels (≥ 16).
pub fn generate(size: u32) -> Result<ReflectanceMap, ModelError> {
    let size = size.max(16);
    let relief = Relief::new(size);
    let lights = dome_lights();
    let fit = pseudo_inverse(&lights);
    let rays: Vec<Ray> = lights.iter().map(|l| Ray::new(*l)).collect();
    let n = size as usize * size as usize;
    let mut values = vec![[0f32; PTM_TERMS * 3]; n];
    for_each_row(&mut values, size as usize, |y, row| {
        let mut samples = vec![[0f32; 3]; lights.len()];
        for (x, out) in row.iter_mut().enumerate() {
            let normal = relief.normal(x as u32, y as u32);
            let surface = surface_colour(x as f32 / size as f32, y as f32 / size as f32);
            for (s, ray) in samples.iter_mut().zip(&rays) {
                *s = relief.shade(x as u32, y as u32, normal, surface, ray);
            }
            for channel in 0..3 {
                for term in 0..PTM_TERMS {
                    out[channel * PTM_TERMS + term] =
                        fit[term].iter().zip(&samples).map(|(p, s)| p * s[channel]).sum::<f32>();
                }
            }
        }
    });
    quantise(size, &values)
}

/// Stores fitted values as bytes with one scale and bias per term shared by the channels, as
/// a PTM file does (docs/formats.md §1.3): byte = value / scale + bias.
fn quantise(size: u32, values: &[[f32; PTM_TERMS * 3]]) -> Result<ReflectanceMap, ModelError> {
    let mut low = [f32::INFINITY; PTM_TERMS];
    let mut high = [f32::NEG_INFINITY; PTM_TERMS];
    for v in values {
        for (k, value) in v.iter().enumerate() {
            low[k % PTM_TERMS] = low[k % PTM_TERMS].min(*value);
            high[k % PTM_TERMS] = high[k % PTM_TERMS].max(*value);
        }
    }
    let scale: Vec<f32> = low.iter().zip(&high).map(|(l, h)| ((h - l) / 255.0).max(1e-6)).collect();
    let bias: Vec<f32> = low.iter().zip(&scale).map(|(l, s)| (-l / s).round()).collect();
    let mut coefficients = ptm_core::zeroed_planes::<u8>(3 * PTM_TERMS, values.len());
    for (i, v) in values.iter().enumerate() {
        for (k, value) in v.iter().enumerate() {
            let term = k % PTM_TERMS;
            coefficients[k][i] = (value / scale[term] + bias[term]).round().clamp(0.0, 255.0) as u8;
        }
    }
    ReflectanceMap::new(MapParts {
        width: size,
        height: size,
        basis: Basis::Ptm,
        layout: Layout::Rgb,
        quantisation: Quantisation::ptm(scale, bias),
        coefficients,
        albedo: Vec::new(),
        source: SourceInfo {
            format: "built-in sample".into(),
            version: "PTM_1.2".into(),
            details: vec![("lights fitted".into(), SAMPLE_LIGHTS.to_string())],
        },
    })
}

fn dome_lights() -> Vec<Light> {
    let mut lights = vec![Light::OVERHEAD];
    for elevation in ELEVATIONS_DEG {
        for a in 0..AZIMUTHS {
            let azimuth = (a as f32 + 0.5 * (elevation as usize % 2) as f32) / AZIMUTHS as f32 * std::f32::consts::TAU;
            lights.push(Light::from_angles(azimuth, elevation.to_radians()));
        }
    }
    lights
}

/// The 6 × N matrix (AᵀA)⁻¹Aᵀ, A's rows being the PTM weights of each light.
fn pseudo_inverse(lights: &[Light]) -> Vec<Vec<f32>> {
    let rows: Vec<[f64; PTM_TERMS]> = lights
        .iter()
        .map(|l| {
            let w = Basis::Ptm.weights(*l);
            std::array::from_fn(|k| f64::from(w.as_slice()[k]))
        })
        .collect();
    let mut normal = [[0f64; PTM_TERMS]; PTM_TERMS];
    for r in &rows {
        for (row, ri) in normal.iter_mut().zip(r) {
            for (v, rj) in row.iter_mut().zip(r) {
                *v += ri * rj;
            }
        }
    }
    let inverse = invert(normal);
    (0..PTM_TERMS)
        .map(|i| rows.iter().map(|r| (0..PTM_TERMS).map(|j| inverse[i][j] * r[j]).sum::<f64>() as f32).collect())
        .collect()
}

/// Gauss-Jordan with partial pivoting; the dome's normal matrix is well conditioned.
fn invert(mut a: [[f64; PTM_TERMS]; PTM_TERMS]) -> [[f64; PTM_TERMS]; PTM_TERMS] {
    let mut inv = [[0f64; PTM_TERMS]; PTM_TERMS];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for col in 0..PTM_TERMS {
        let pivot = (col..PTM_TERMS).max_by(|&p, &q| a[p][col].abs().total_cmp(&a[q][col].abs())).unwrap_or(col);
        a.swap(col, pivot);
        inv.swap(col, pivot);
        let d = a[col][col];
        a[col].iter_mut().chain(inv[col].iter_mut()).for_each(|x| *x /= d);
        let (pivot_row, pivot_inv) = (a[col], inv[col]);
        for (r, (row, inv_row)) in a.iter_mut().zip(inv.iter_mut()).enumerate() {
            if r != col {
                let f = row[col];
                row.iter_mut().zip(pivot_row).for_each(|(x, p)| *x -= f * p);
                inv_row.iter_mut().zip(pivot_inv).for_each(|(x, p)| *x -= f * p);
            }
        }
    }
    inv
}

/// What the shading of every pixel needs of one light, worked out once.
struct Ray {
    direction: [f32; 3],
    /// The Blinn-Phong half vector with the viewer overhead.
    half: [f32; 3],
    /// Towards the light in image pixels per step (rows go down), and the rise per step;
    /// `None` for a light straight overhead, which casts no shadow.
    step: Option<(f32, f32, f32)>,
}

impl Ray {
    fn new(light: Light) -> Self {
        let [lu, lv, lw] = light.direction();
        let planar = (lu * lu + lv * lv).sqrt();
        let step = (planar >= 1e-4).then(|| (lu / planar, -lv / planar, lw / planar));
        Self { direction: [lu, lv, lw], half: normalise([lu, lv, lw + 1.0]), step }
    }
}

/// The side of the tiles whose highest point lets the shadow march skip them.
const TILE: u32 = 8;

/// The height field, its colours and where the glaze is.
struct Relief {
    size: u32,
    height: Vec<f32>,
    highest: f32,
    /// The highest point of each [`TILE`] × [`TILE`] tile, row-major.
    tile_highest: Vec<f32>,
    tiles_per_row: u32,
}

impl Relief {
    fn new(size: u32) -> Self {
        let s = size as f32;
        let height: Vec<f32> = (0..size * size)
            .map(|i| {
                let (x, y) = ((i % size) as f32 / s, (i / size) as f32 / s);
                surface_height(x, y) * s
            })
            .collect();
        let highest = height.iter().copied().fold(0.0, f32::max);
        let tiles_per_row = size.div_ceil(TILE);
        let mut tile_highest = vec![f32::NEG_INFINITY; (tiles_per_row * tiles_per_row) as usize];
        for (i, h) in height.iter().enumerate() {
            let (x, y) = (i as u32 % size, i as u32 / size);
            let t = &mut tile_highest[((y / TILE) * tiles_per_row + x / TILE) as usize];
            *t = t.max(*h);
        }
        Self { size, height, highest, tile_highest, tiles_per_row }
    }

    fn at(&self, x: i64, y: i64) -> f32 {
        let last = i64::from(self.size) - 1;
        let (x, y) = (x.clamp(0, last) as usize, y.clamp(0, last) as usize);
        self.height[y * self.size as usize + x]
    }

    fn normal(&self, x: u32, y: u32) -> [f32; 3] {
        let (x, y) = (i64::from(x), i64::from(y));
        let dx = (self.at(x + 1, y) - self.at(x - 1, y)) * 0.5;
        // Image rows go down, the PTM v axis goes up.
        let dy = (self.at(x, y - 1) - self.at(x, y + 1)) * 0.5;
        normalise([-dx, -dy, 1.0])
    }

    /// Whether (x, y) sees the light: a march of one pixel a step towards it, shadowed where
    /// the height field rises above the ray by more than half a unit. Where the ray is above
    /// the highest point of the tile it is in, the steps that stay in that tile cannot be
    /// shadowed and are skipped (the same answer as stepping through them; the march costs
    /// about a tile per step over low ground instead of a pixel).
    fn lit(&self, x: u32, y: u32, ray: &Ray) -> bool {
        let Some((dx, dy, rise)) = ray.step else { return true };
        let start = self.at(i64::from(x), i64::from(y));
        let side = self.size as f32;
        let mut t = 1.0f32;
        while start + t * rise <= self.highest {
            let (px, py) = (x as f32 + t * dx, y as f32 + t * dy);
            if px < 0.0 || py < 0.0 || px >= side || py >= side {
                return true;
            }
            let (tx, ty) = (px as u32 / TILE, py as u32 / TILE);
            let ray_height = start + t * rise;
            if self.tile_highest[(ty * self.tiles_per_row + tx) as usize] + 0.5 < ray_height {
                // Steps left inside this tile along each axis; the ray rises, so it stays above.
                let inside = |p: f32, d: f32, tile: u32| {
                    let (lo, hi) = ((tile * TILE) as f32, ((tile + 1) * TILE) as f32);
                    if d > 1e-6 {
                        (hi - p) / d
                    } else if d < -1e-6 {
                        (p - lo) / -d
                    } else {
                        f32::INFINITY
                    }
                };
                let skip = inside(px, dx, tx).min(inside(py, dy, ty)).floor();
                t += skip.max(1.0);
                continue;
            }
            if self.at(px as i64, py as i64) > ray_height + 0.5 {
                return false;
            }
            t += 1.0;
        }
        true
    }

    /// Linear RGB radiance on the 0..255 scale under `light`.
    fn shade(&self, x: u32, y: u32, n: [f32; 3], (albedo, glazed): ([f32; 3], bool), ray: &Ray) -> [f32; 3] {
        let lambert = dot(n, ray.direction).max(0.0);
        if lambert <= 0.0 || !self.lit(x, y, ray) {
            return [0.0; 3];
        }
        let half = ray.half;
        let (weight, exponent) = if glazed { (GLAZE_SPECULAR, GLAZE_EXPONENT) } else { (CLAY_SPECULAR, 8.0) };
        let specular = weight * dot(n, half).max(0.0).powf(exponent);
        albedo.map(|a| 255.0 * (DIFFUSE * a * lambert + specular))
    }
}

/// Height in units of the image side, for (x, y) in 0..1 (y down): a glazed dome, a raised
/// square with steep walls, a ring of studs and incised grooves on a gently rippled ground.
fn surface_height(x: f32, y: f32) -> f32 {
    let ground = 0.004 * ((x * 40.0).sin() * (y * 33.0).cos());
    let dome = {
        let r2 = ((x - 0.35).powi(2) + (y - 0.38).powi(2)) / 0.04;
        if r2 < 1.0 { 0.09 * (1.0 - r2).sqrt() } else { 0.0 }
    };
    let block = {
        let (dx, dy) = ((x - 0.74).abs(), (y - 0.3).abs());
        let edge = dx.max(dy);
        if edge < 0.12 { 0.05 + 0.01 * (1.0 - edge / 0.12) } else { 0.0 }
    };
    let studs = (0..10)
        .map(|k| {
            let a = k as f32 / 10.0 * std::f32::consts::TAU;
            let (cx, cy) = (0.5 + 0.3 * a.cos(), 0.7 + 0.18 * a.sin());
            let r2 = ((x - cx).powi(2) + (y - cy).powi(2)) / 0.0012;
            if r2 < 1.0 { 0.03 * (1.0 - r2) } else { 0.0 }
        })
        .fold(0.0, f32::max);
    let grooves = {
        let in_band = (0.62..0.9).contains(&x) && (0.55..0.85).contains(&y);
        let phase = ((x + y) * 60.0).sin();
        if in_band && phase > 0.7 { -0.012 } else { 0.0 }
    };
    ground + dome.max(block).max(studs) + grooves
}

/// Linear albedo and whether the point is glazed (glossy).
fn surface_colour(x: f32, y: f32) -> ([f32; 3], bool) {
    let dome = ((x - 0.35).powi(2) + (y - 0.38).powi(2)) < 0.04;
    if dome {
        return ([0.15, 0.32, 0.62], true);
    }
    let block = (x - 0.74).abs().max((y - 0.3).abs()) < 0.12;
    if block {
        return ([0.75, 0.62, 0.3], true);
    }
    let speckle = 0.06 * ((x * 211.0).sin() * (y * 173.0).sin());
    ([0.72 + speckle, 0.42 + speckle, 0.28], false)
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn normalise(v: [f32; 3]) -> [f32; 3] {
    let len = dot(v, v).sqrt().max(1e-12);
    v.map(|c| c / len)
}

/// Runs `per_row(y, row)` over rows of `width` items, on all cores where there are threads.
fn for_each_row<T: Send>(items: &mut [T], width: usize, per_row: impl Fn(usize, &mut [T]) + Send + Sync) {
    #[cfg(not(target_arch = "wasm32"))]
    {
        use rayon::prelude::*;
        items.par_chunks_mut(width).enumerate().for_each(|(y, row)| per_row(y, row));
    }
    #[cfg(target_arch = "wasm32")]
    items.chunks_mut(width).enumerate().for_each(|(y, row)| per_row(y, row));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_reproduces_a_lambertian_plane() {
        // Data that is exactly biquadratic in the light must come back as its coefficients.
        let lights = dome_lights();
        let p = pseudo_inverse(&lights);
        let truth = [10.0f32, -20.0, 5.0, 30.0, -40.0, 100.0];
        let samples: Vec<f32> = lights
            .iter()
            .map(|l| Basis::Ptm.weights(*l).as_slice().iter().zip(&truth).map(|(w, t)| w * t).sum())
            .collect();
        for (row, t) in p.iter().zip(truth) {
            let fitted: f32 = row.iter().zip(&samples).map(|(a, b)| a * b).sum();
            assert!((fitted - t).abs() < 1e-2, "{fitted} vs {t}");
        }
    }

    #[test]
    fn the_tile_skip_casts_the_same_shadows_as_a_step_per_pixel() {
        let relief = Relief::new(160);
        let plain = |x: u32, y: u32, ray: &Ray| {
            let Some((dx, dy, rise)) = ray.step else { return true };
            let start = relief.at(i64::from(x), i64::from(y));
            let mut t = 1.0f32;
            while start + t * rise <= relief.highest {
                let (px, py) = (x as f32 + t * dx, y as f32 + t * dy);
                if px < 0.0 || py < 0.0 || px >= 160.0 || py >= 160.0 {
                    return true;
                }
                if relief.at(px as i64, py as i64) > start + t * rise + 0.5 {
                    return false;
                }
                t += 1.0;
            }
            true
        };
        let mut shadowed = 0;
        for light in dome_lights() {
            let ray = Ray::new(light);
            for y in 0..160 {
                for x in 0..160 {
                    let lit = relief.lit(x, y, &ray);
                    assert_eq!(lit, plain(x, y, &ray), "({x}, {y}) under {light:?}");
                    shadowed += usize::from(!lit);
                }
            }
        }
        assert!(shadowed > 1000, "only {shadowed} shadowed samples: the test shows nothing");
    }

    #[test]
    fn sample_has_shadows_and_highlights() {
        let map = generate(96).unwrap();
        assert_eq!((map.width(), map.height(), map.layout()), (96, 96, Layout::Rgb));
        // Beside the raised block, the side away from a low light falls in shadow.
        let (bx, by) = ((0.74 * 96.0) as u32, (0.3 * 96.0) as u32);
        let beside = bx - (0.14 * 96.0) as u32;
        let from_east = map.evaluate(beside, by, Light::from_angles(0.0, 0.3));
        let from_west = map.evaluate(beside, by, Light::from_angles(std::f32::consts::PI, 0.3));
        assert!(from_west[0] > from_east[0] + 10.0, "west {from_west:?} vs east {from_east:?}");
        // The glazed dome is brighter straight on than clay is.
        let dome = map.evaluate((0.35 * 96.0) as u32, (0.38 * 96.0) as u32, Light::OVERHEAD);
        assert!(dome[2] > dome[0], "dome is blue: {dome:?}");
    }
}
