//! Surface normals recovered from the reflectance functions.
//!
//! PTM: the light direction that maximises the biquadratic (the paper's eqs. 16–17), with the
//! robust handling of docs/formats.md §2.3: degenerate and near-flat pixels point up, and when
//! the polynomial has no maximum inside the unit disc the maximum on the unit circle is used.
//! That circle maximum is found here by sampling the circle and refining the best bracket by
//! golden-section search, which needs no quartic solver and finds the global maximum because a
//! degree-2 trigonometric polynomial has at most two maxima. RGB maps average the three
//! channel normals. HSH: photometric stereo with three synthetic lights at 45° elevation, as
//! RTIViewer, Relight and OpenLIME do (docs/formats.md §3.3).

use crate::{Basis, Light, MAX_TERMS, ReflectanceMap};

/// One unit normal per pixel, stored as three planes of Q15 fixed point (value · 32767), rows
/// top-down: 6 bytes a pixel instead of 12.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalMap {
    width: u32,
    height: u32,
    planes: [Vec<i16>; 3],
}

/// The fixed-point scale of [`NormalMap`] planes.
pub const NORMAL_ONE: f32 = 32767.0;

const EPSILON: f64 = 1e-5;

impl NormalMap {
    /// Builds a normal map from one vector per pixel (row-major, top-down); the vectors are
    /// normalised, and zero or non-finite ones become (0, 0, 1).
    pub fn from_vectors(width: u32, height: u32, vectors: impl IntoIterator<Item = [f32; 3]>) -> Self {
        let n = width as usize * height as usize;
        let mut planes = [Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n)];
        for v in vectors.into_iter().take(n) {
            let q = quantise(normalise(v.map(f64::from)));
            for (p, c) in planes.iter_mut().zip(q) {
                p.push(c);
            }
        }
        // Pixels the iterator did not cover point straight up.
        for (c, p) in planes.iter_mut().enumerate() {
            p.resize(n, if c == 2 { NORMAL_ONE as i16 } else { 0 });
        }
        Self { width, height, planes }
    }

    /// Computes the normals of a map (all rows; in parallel with the `parallel` feature).
    pub fn compute(map: &ReflectanceMap) -> Self {
        let (width, height) = (map.width(), map.height());
        let w = width as usize;
        let n = map.pixel_count();
        let mut planes = [vec![0i16; n], vec![0i16; n], vec![0i16; n]];
        let solver = PixelNormals::new(map);
        let [px, py, pz] = &mut planes;
        let rows = px.chunks_mut(w).zip(py.chunks_mut(w)).zip(pz.chunks_mut(w)).enumerate();
        type RowPlanes<'p> = ((&'p mut [i16], &'p mut [i16]), &'p mut [i16]);
        let do_row = |(y, ((rx, ry), rz)): (usize, RowPlanes<'_>)| {
            for x in 0..w {
                let q = quantise(solver.normal(y * w + x));
                rx[x] = q[0];
                ry[x] = q[1];
                rz[x] = q[2];
            }
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            rows.par_bridge().for_each(do_row);
        }
        #[cfg(not(feature = "parallel"))]
        rows.for_each(do_row);
        Self { width, height, planes }
    }

    /// Pixels per row.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The unit normal at row-major index `i`.
    #[inline]
    pub fn get(&self, i: usize) -> [f32; 3] {
        [0, 1, 2].map(|c| f32::from(self.planes[c][i]) / NORMAL_ONE)
    }

    /// The unit normal at (x, y).
    pub fn at(&self, x: u32, y: u32) -> [f32; 3] {
        self.get(y as usize * self.width as usize + x as usize)
    }

    /// The x, y and z planes (Q15, see [`NORMAL_ONE`]).
    pub fn planes(&self) -> [&[i16]; 3] {
        [&self.planes[0], &self.planes[1], &self.planes[2]]
    }

    /// Bytes held.
    pub fn bytes_in_memory(&self) -> usize {
        self.planes.iter().map(|p| p.len() * 2).sum()
    }
}

fn normalise([x, y, z]: [f64; 3]) -> [f64; 3] {
    let len = (x * x + y * y + z * z).sqrt();
    if len > 1e-12 && len.is_finite() { [x / len, y / len, z / len] } else { [0.0, 0.0, 1.0] }
}

fn quantise(v: [f64; 3]) -> [i16; 3] {
    v.map(|c| (c.clamp(-1.0, 1.0) * f64::from(NORMAL_ONE)).round() as i16)
}

/// The weights of the three coefficient channels under one light.
type ChannelWeights = [crate::Weights; 3];

/// Per-pixel normal solver for one map, with the per-term byte → value maps hoisted.
struct PixelNormals<'a> {
    map: &'a ReflectanceMap,
    /// One byte → value map per plane (channel · terms + term).
    affine: Vec<crate::Affine>,
    /// For HSH: the inverse of the matrix of the three synthetic light directions, and the
    /// basis weights of those lights.
    photometric: Option<([[f64; 3]; 3], [ChannelWeights; 3])>,
}

impl<'a> PixelNormals<'a> {
    fn new(map: &'a ReflectanceMap) -> Self {
        let terms = map.basis().term_count();
        let channels = map.layout().coefficient_channels();
        let affine = (0..channels * terms).map(|i| map.quantisation().affine(i / terms, i % terms)).collect();
        let photometric = match map.basis() {
            Basis::Ptm => None,
            // HSH, SH and sampled bases: photometric stereo from three synthetic lights.
            _ => {
                let lights = synthetic_lights();
                let dirs = lights.map(|l| l.direction().map(f64::from));
                Some((invert3(dirs), lights.map(|l| map.weights(l))))
            }
        };
        Self { map, affine, photometric }
    }

    fn channel_coefficients(&self, channel: usize, i: usize, out: &mut [f64; MAX_TERMS]) {
        let terms = self.map.basis().term_count();
        for (k, a) in self.affine[channel * terms..][..terms].iter().enumerate() {
            out[k] = f64::from(a.apply(self.map.plane(channel, k)[i]));
        }
    }

    fn normal(&self, i: usize) -> [f64; 3] {
        let channels = self.map.layout().coefficient_channels();
        let mut c = [0.0; MAX_TERMS];
        match &self.photometric {
            None => {
                let mut sum = [0.0; 3];
                for ch in 0..channels {
                    self.channel_coefficients(ch, i, &mut c);
                    let n = ptm_normal(&[c[0], c[1], c[2], c[3], c[4], c[5]]);
                    for (s, v) in sum.iter_mut().zip(n) {
                        *s += v;
                    }
                }
                normalise(sum)
            }
            Some((inverse, weights)) => {
                let mut f = [0.0; 3];
                for ch in 0..channels {
                    self.channel_coefficients(ch, i, &mut c);
                    for (fj, w) in f.iter_mut().zip(weights) {
                        *fj += w[ch].as_slice().iter().zip(&c).map(|(w, a)| f64::from(*w) * a).sum::<f64>();
                    }
                }
                let n = mat_vec(inverse, f);
                if n[2] <= 0.0 { [0.0, 0.0, 1.0] } else { normalise(n) }
            }
        }
    }
}

/// The three synthetic lights of HSH normal recovery: 45° elevation at azimuths 30°, 150°, 270°.
pub fn synthetic_lights() -> [Light; 3] {
    use std::f32::consts::PI;
    [PI / 6.0, 5.0 * PI / 6.0, 3.0 * PI / 2.0].map(|az| Light::from_angles(az, PI / 4.0))
}

/// The unit normal of one PTM pixel from its six coefficients (any common scale).
pub fn ptm_normal(a: &[f64; 6]) -> [f64; 3] {
    // The coefficients are on the 0..255 scale; bring them near unit size so that the fixed
    // tolerance means the same for every file.
    let a = a.map(|v| v / 255.0);
    if a[..5].iter().all(|v| v.abs() < EPSILON) {
        return [0.0, 0.0, 1.0];
    }
    let det = 4.0 * a[0] * a[1] - a[2] * a[2];
    let (mut lu, mut lv) = if det.abs() < EPSILON {
        (0.0, 0.0)
    } else if a[2].abs() < EPSILON {
        (safe_div(-a[3], 2.0 * a[0]), safe_div(-a[4], 2.0 * a[1]))
    } else {
        ((a[2] * a[4] - 2.0 * a[1] * a[3]) / det, (a[2] * a[3] - 2.0 * a[0] * a[4]) / det)
    };
    let is_maximum = det > EPSILON && a[0] < -EPSILON;
    if !is_maximum || lu * lu + lv * lv > 1.0 - EPSILON || !lu.is_finite() || !lv.is_finite() {
        let theta = circle_maximum(&a);
        lu = theta.cos();
        lv = theta.sin();
    }
    let lw = (1.0 - lu * lu - lv * lv).max(0.0).sqrt();
    normalise([lu, lv, lw])
}

fn safe_div(n: f64, d: f64) -> f64 {
    if d.abs() < 1e-12 { 0.0 } else { n / d }
}

/// The angle of the maximum of the biquadratic on the unit circle.
fn circle_maximum(a: &[f64; 6]) -> f64 {
    const SAMPLES: usize = 32;
    let on_circle = |t: f64| {
        let (v, u) = t.sin_cos();
        a[0] * u * u + a[1] * v * v + a[2] * u * v + a[3] * u + a[4] * v
    };
    let step = std::f64::consts::TAU / SAMPLES as f64;
    let best =
        (0..SAMPLES).map(|k| k as f64 * step).max_by(|&s, &t| on_circle(s).total_cmp(&on_circle(t))).unwrap_or(0.0);
    // Golden-section search in the bracket around the best sample.
    let (mut lo, mut hi) = (best - step, best + step);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (on_circle(x1), on_circle(x2));
    for _ in 0..24 {
        if f1 < f2 {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = on_circle(x2);
        } else {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = on_circle(x1);
        }
    }
    0.5 * (lo + hi)
}

fn invert3(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let inv = 1.0 / det;
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let (i1, i2) = ((j + 1) % 3, (j + 2) % 3);
            let (j1, j2) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]) * inv;
        }
    }
    r
}

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    m.map(|row| row[0] * v[0] + row[1] * v[1] + row[2] * v[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
        let d: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        d.clamp(-1.0, 1.0).acos().to_degrees()
    }

    /// Fits the Lambertian reflectance of normal n (L = 255 · max(0, n·l)) near the normal by
    /// the paragraph's construction: a downward paraboloid peaked at (nx, ny).
    fn peaked_at(nx: f64, ny: f64) -> [f64; 6] {
        // L = -k (u - nx)² - k (v - ny)² + c
        let k = 100.0;
        [-k, -k, 0.0, 2.0 * k * nx, 2.0 * k * ny, 200.0 - k * (nx * nx + ny * ny)]
    }

    #[test]
    fn interior_maximum_is_found() {
        let n = ptm_normal(&peaked_at(0.3, -0.2));
        let want = normalise([0.3, -0.2, (1.0f64 - 0.09 - 0.04).sqrt()]);
        assert!(angle_deg(n, want) < 0.01, "{n:?}");
    }

    #[test]
    fn maximum_outside_disc_falls_back_to_circle() {
        // Peak at (2, 0): the maximum on the disc is on its rim at (1, 0).
        let n = ptm_normal(&peaked_at(2.0, 0.0));
        assert!(angle_deg(n, [1.0, 0.0, 0.0]) < 0.05, "{n:?}");
    }

    #[test]
    fn no_maximum_uses_circle() {
        // A saddle, L = u² − v² + 0.5 v (× 100): no interior maximum, so the normal is the best
        // point on the unit circle; compare its value with a brute-force scan of the circle.
        let a = [100.0, -100.0, 0.0, 0.0, 50.0, 0.0];
        let on_circle = |u: f64, v: f64| a[0] * u * u + a[1] * v * v + a[4] * v;
        let n = ptm_normal(&a);
        assert!(n[2].abs() < 1e-6, "{n:?}");
        let best = (0..36000)
            .map(|k| f64::from(k) / 36000.0 * std::f64::consts::TAU)
            .map(|t| on_circle(t.cos(), t.sin()))
            .fold(f64::MIN, f64::max);
        assert!(on_circle(n[0], n[1]) >= best - 1e-6, "{n:?}");
    }

    #[test]
    fn flat_pixel_points_up() {
        assert_eq!(ptm_normal(&[0.0, 0.0, 0.0, 0.0, 0.0, 128.0]), [0.0, 0.0, 1.0]);
    }

    #[test]
    fn inverse_of_light_matrix() {
        let dirs = synthetic_lights().map(|l| l.direction().map(f64::from));
        let inv = invert3(dirs);
        for (i, row) in dirs.iter().enumerate() {
            for j in 0..3 {
                let s: f64 = row.iter().zip(&inv).map(|(a, inv_row)| a * inv_row[j]).sum();
                assert!((s - if i == j { 1.0 } else { 0.0 }).abs() < 1e-9);
            }
        }
    }
}
