//! Maps generated in code, for tests, benchmarks and built-in samples (no files needed).

use crate::{Basis, Layout, MapParts, ModelError, Quantisation, ReflectanceMap, SourceInfo};

/// A small, fast, seeded pseudo-random generator (xorshift64*), so generated maps are the same
/// on every machine.
#[derive(Clone, Debug)]
pub struct SeededRng(u64);

impl SeededRng {
    /// A generator from a seed (any value, zero included).
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15 | 1)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Fills a buffer with random bytes.
    pub fn fill(&mut self, out: &mut [u8]) {
        for chunk in out.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }

    /// A uniform number in 0..1.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A map of random bytes in any basis and layout, with scale and bias that keep values in a
/// plausible range. For benchmarks and robustness tests, not for looking at.
pub fn noise(width: u32, height: u32, basis: Basis, layout: Layout, seed: u64) -> Result<ReflectanceMap, ModelError> {
    let mut rng = SeededRng::new(seed);
    let n = width as usize * height as usize;
    let terms = basis.term_count();
    let plane = |rng: &mut SeededRng| {
        let mut p = vec![0u8; n];
        rng.fill(&mut p);
        p
    };
    let coefficients = (0..layout.coefficient_channels() * terms).map(|_| plane(&mut rng)).collect();
    let albedo = if layout.has_albedo() { (0..3).map(|_| plane(&mut rng)).collect() } else { Vec::new() };
    let quantisation = match basis {
        Basis::Ptm => {
            Quantisation::ptm(vec![0.5, 0.5, 0.5, 0.75, 0.75, 1.0], vec![128.0, 128.0, 128.0, 128.0, 128.0, 0.0])
        }
        _ => Quantisation::unit(vec![0.5; terms], vec![-0.1; terms]),
    };
    ReflectanceMap::new(MapParts {
        width,
        height,
        basis,
        layout,
        quantisation,
        coefficients,
        albedo,
        source: SourceInfo { format: "generated noise".into(), ..SourceInfo::default() },
    })
}

/// A PTM (LRGB) whose reflectance at every pixel peaks exactly when the light points along the
/// given surface normal: L(l) = 255 − 127.5·|l_xy − n_xy|². `normal(x, y)` returns a unit
/// vector with z > 0 and `albedo(x, y)` the colour; rows are top-down, +y up on the image.
/// The recovered normals are the given ones up to quantisation, so tests can compare them.
pub fn from_normals(
    width: u32,
    height: u32,
    normal: impl Fn(u32, u32) -> [f32; 3],
    albedo: impl Fn(u32, u32) -> [u8; 3],
) -> Result<ReflectanceMap, ModelError> {
    const PEAK: f32 = 255.0;
    const CURVATURE: f32 = 127.5;
    // Value ranges of each term over all unit normals: a0 = a1 = −K, a2 = 0, a3, a4 ∈ ±2K,
    // a5 ∈ [PEAK − K, PEAK]. Scale and bias map each range onto 0..255.
    let ranges: [(f32, f32); 6] = [
        (-CURVATURE - 1.0, -CURVATURE + 1.0),
        (-CURVATURE - 1.0, -CURVATURE + 1.0),
        (-1.0, 1.0),
        (-2.0 * CURVATURE, 2.0 * CURVATURE),
        (-2.0 * CURVATURE, 2.0 * CURVATURE),
        (PEAK - CURVATURE, PEAK),
    ];
    let scale: Vec<f32> = ranges.iter().map(|(lo, hi)| (hi - lo) / 255.0).collect();
    let bias: Vec<f32> = ranges.iter().zip(&scale).map(|((lo, _), s)| (-lo / s).round()).collect();
    let n = width as usize * height as usize;
    let mut coefficients = crate::zeroed_planes::<u8>(6, n);
    let mut colour = crate::zeroed_planes::<u8>(3, n);
    for y in 0..height {
        for x in 0..width {
            let i = y as usize * width as usize + x as usize;
            let [nx, ny, _] = normal(x, y);
            let a = [
                -CURVATURE,
                -CURVATURE,
                0.0,
                2.0 * CURVATURE * nx,
                2.0 * CURVATURE * ny,
                PEAK - CURVATURE * (nx * nx + ny * ny),
            ];
            for k in 0..6 {
                coefficients[k][i] = (a[k] / scale[k] + bias[k]).round().clamp(0.0, 255.0) as u8;
            }
            for (c, v) in colour.iter_mut().zip(albedo(x, y)) {
                c[i] = v;
            }
        }
    }
    ReflectanceMap::new(MapParts {
        width,
        height,
        basis: Basis::Ptm,
        layout: Layout::Lrgb,
        quantisation: Quantisation::ptm(scale, bias),
        coefficients,
        albedo: colour,
        source: SourceInfo { format: "generated from normals".into(), ..SourceInfo::default() },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_reproducible() {
        let a = noise(7, 3, Basis::Ptm, Layout::Rgb, 42).unwrap();
        let b = noise(7, 3, Basis::Ptm, Layout::Rgb, 42).unwrap();
        assert_eq!(a.planes(), b.planes());
        assert_ne!(a.planes()[0], a.planes()[1]);
    }

    #[test]
    fn normals_of_a_sphere_are_recovered_within_two_degrees() {
        let (w, h) = (33u32, 33u32);
        let truth = |x: u32, y: u32| {
            let u = (x as f32 - 16.0) / 20.0;
            let v = (16.0 - y as f32) / 20.0;
            let z = (1.0 - u * u - v * v).max(0.0).sqrt();
            let l = (u * u + v * v + z * z).sqrt();
            [u / l, v / l, z / l]
        };
        let map = from_normals(w, h, truth, |_, _| [200, 180, 160]).unwrap();
        let normals = map.normals();
        let mut worst = 0f32;
        for y in 0..h {
            for x in 0..w {
                let t = truth(x, y);
                // Near the rim a one-step quantisation error in n_x is a large angle; the
                // guarantee is for surfaces tilted up to about 75°.
                if t[2] < 0.25 {
                    continue;
                }
                let n = normals.at(x, y);
                let cos: f32 = t.iter().zip(&n).map(|(a, b)| a * b).sum();
                worst = worst.max(cos.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        assert!(worst < 2.0, "worst normal error {worst}°");
    }
}
