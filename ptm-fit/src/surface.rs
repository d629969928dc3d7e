//! The surface recovered from a map: normals in the conventions other tools use, albedo, and a
//! height map integrated from the normals, with a mesh of it.
//!
//! **Height.** The normals give the gradient of the height z(x, y): ∂z/∂x = −nx/nz and, with
//! image rows running down while y points up, ∂z/∂row = ny/nz. The surface whose gradient is
//! closest to it in the least-squares sense is found in the Fourier domain (Frankot and
//! Chellappa, "A method for enforcing integrability in shape from shading algorithms", IEEE
//! PAMI 10(4), 1988): Z(u, v) = −i (u P + v Q) / (u² + v²). The gradient field is mirrored to
//! twice its size first, which makes it periodic without a jump at the borders: the solution is
//! then that of the Poisson equation with Neumann borders (the cosine-transform variant), so the
//! borders do not bend. Heights are in pixels (one unit of height = one pixel's width) and
//! have zero mean; the absolute height, like any constant, cannot be recovered from normals.

use std::io::Write;

use ptm_core::{Layout, Light, NormalMap, ReflectanceMap};
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlannerAvx, FftPlannerScalar};

/// A steep normal's gradient is clamped at this slope (about 84°), so a pixel seen edge-on does
/// not throw the height of the whole image.
pub const MAX_SLOPE: f32 = 10.0;

/// Which way the green channel of a normal map points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NormalConvention {
    /// y up (OpenGL, Blender, most RTI tools).
    #[default]
    OpenGl,
    /// y down (DirectX, Unreal).
    DirectX,
}

impl NormalConvention {
    /// The normal at row-major index `i` of `normals`, in this convention.
    #[inline]
    pub fn normal(self, normals: &NormalMap, i: usize) -> [f32; 3] {
        let [x, y, z] = normals.get(i);
        match self {
            Self::OpenGl => [x, y, z],
            Self::DirectX => [x, -y, z],
        }
    }
}

/// A normal map as bytes: 255 · (n + 1) / 2 per channel (8 bits) or 65535 · (n + 1) / 2
/// (16 bits, native-endian `u16`), RGB interleaved.
pub fn encode_normals_u8(normals: &NormalMap, convention: NormalConvention) -> Vec<u8> {
    let n = normals.width() as usize * normals.height() as usize;
    (0..n)
        .into_par_iter()
        .flat_map_iter(|i| convention.normal(normals, i).map(|c| ((c + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8))
        .collect()
}

/// See [`encode_normals_u8`]; 16 bits per channel.
pub fn encode_normals_u16(normals: &NormalMap, convention: NormalConvention) -> Vec<u16> {
    let n = normals.width() as usize * normals.height() as usize;
    (0..n)
        .into_par_iter()
        .flat_map_iter(|i| {
            convention.normal(normals, i).map(|c| ((c + 1.0) * 32767.5).round().clamp(0.0, 65535.0) as u16)
        })
        .collect()
}

/// The normals as floats in −1..1, RGB interleaved.
pub fn normals_f32(normals: &NormalMap, convention: NormalConvention) -> Vec<f32> {
    let n = normals.width() as usize * normals.height() as usize;
    (0..n).into_par_iter().flat_map_iter(|i| convention.normal(normals, i)).collect()
}

/// The albedo, RGB interleaved bytes: for LRGB the colour block (the colour the fit separated
/// from the luminance); for RGB, luminance-only and HSH maps the reflectance under the light
/// along each pixel's normal, where a Lambertian surface is brightest.
pub fn albedo(map: &ReflectanceMap) -> Vec<u8> {
    let (w, n) = (map.width() as usize, map.pixel_count());
    if map.layout() == Layout::Lrgb {
        let planes = map.albedo();
        return (0..n).flat_map(|i| [planes[0][i], planes[1][i], planes[2][i]]).collect();
    }
    let normals = map.normals();
    (0..n)
        .into_par_iter()
        .flat_map_iter(|i| {
            let [x, y, z] = normals.get(i);
            let light = Light::from_direction(x, y, z.max(0.0));
            map.evaluate((i % w) as u32, (i / w) as u32, light).map(|v| v.round().clamp(0.0, 255.0) as u8)
        })
        .collect()
}

/// A height field: one value per pixel, rows top-down, in pixel units.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightMap {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// width · height heights, mean zero.
    pub values: Vec<f32>,
}

impl HeightMap {
    /// Integrates `normals` (Frankot–Chellappa with mirrored borders; see the module notes).
    pub fn integrate(normals: &NormalMap) -> Self {
        let (w, h) = (normals.width() as usize, normals.height() as usize);
        let slope = |i: usize| {
            let [x, y, z] = normals.get(i);
            let z = z.max(1.0 / MAX_SLOPE);
            ((-x / z).clamp(-MAX_SLOPE, MAX_SLOPE), (y / z).clamp(-MAX_SLOPE, MAX_SLOPE))
        };
        // The mirrored field, 2w × 2h: p (∂z/∂column) changes sign in the copies mirrored left to
        // right, q (∂z/∂row) in those mirrored top to bottom.
        let (mw, mh) = (2 * w, 2 * h);
        let mut p = vec![Complex::new(0.0f64, 0.0); mw * mh];
        let mut q = p.clone();
        p.par_chunks_mut(mw).zip(q.par_chunks_mut(mw)).enumerate().for_each(|(my, (prow, qrow))| {
            let (y, flip_y) = if my < h { (my, 1.0) } else { (mh - 1 - my, -1.0) };
            for mx in 0..mw {
                let (x, flip_x) = if mx < w { (mx, 1.0) } else { (mw - 1 - mx, -1.0) };
                let (gx, gy) = slope(y * w + x);
                prow[mx] = Complex::new(f64::from(gx) * flip_x, 0.0);
                qrow[mx] = Complex::new(f64::from(gy) * flip_y, 0.0);
            }
        });
        let mut planner = Planner::new();
        fft_2d(&mut planner, &mut p, mw, mh, false);
        fft_2d(&mut planner, &mut q, mw, mh, false);
        // Z = −i (u P + v Q) / (u² + v²) with the angular frequencies u, v of rustfft's
        // forward transform (e^(−iωn)): differentiation multiplies by iω.
        let freq = |k: usize, n: usize| {
            let k = if k <= n / 2 { k as f64 } else { k as f64 - n as f64 };
            std::f64::consts::TAU * k / n as f64
        };
        p.par_chunks_mut(mw).zip(q.par_chunks(mw)).enumerate().for_each(|(ky, (prow, qrow))| {
            let v = freq(ky, mh);
            for (kx, (pz, &qv)) in prow.iter_mut().zip(qrow).enumerate() {
                let u = freq(kx, mw);
                let d = u * u + v * v;
                *pz = if d < 1e-12 { Complex::new(0.0, 0.0) } else { Complex::new(0.0, -1.0) * (*pz * u + qv * v) / d };
            }
        });
        fft_2d(&mut planner, &mut p, mw, mh, true);
        let scale = 1.0 / (mw * mh) as f64;
        let mut values: Vec<f32> = (0..w * h).map(|i| (p[(i / w) * mw + i % w].re * scale) as f32).collect();
        let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / values.len().max(1) as f64;
        values.iter_mut().for_each(|v| *v -= mean as f32);
        Self { width: normals.width(), height: normals.height(), values }
    }

    /// The lowest and highest heights.
    pub fn range(&self) -> (f32, f32) {
        self.values.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
    }

    /// The heights scaled to 0..=65535 over their range (for a 16-bit grey PNG), and the height
    /// of one step in pixels.
    pub fn to_u16(&self) -> (Vec<u16>, f32) {
        let (lo, hi) = self.range();
        let step = ((hi - lo) / 65535.0).max(f32::MIN_POSITIVE);
        (self.values.iter().map(|&v| ((v - lo) / step).round().clamp(0.0, 65535.0) as u16).collect(), step)
    }

    /// Subtracts the least-squares plane a + b·x + c·y, which normals cannot pin down well at
    /// low frequencies (and which differs between any two integrations).
    pub fn remove_plane(&mut self) {
        let w = self.width as usize;
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        for (i, &v) in self.values.iter().enumerate() {
            let row = nalgebra::Vector3::new(1.0, (i % w) as f64, (i / w) as f64);
            ata += row * row.transpose();
            atb += row * f64::from(v);
        }
        let Some(c) = ata.lu().solve(&atb) else { return };
        for (i, v) in self.values.iter_mut().enumerate() {
            *v -= (c[0] + c[1] * (i % w) as f64 + c[2] * (i / w) as f64) as f32;
        }
    }

    /// Writes a mesh of every `step`-th pixel (a grid of vertices, two triangles a cell) as
    /// binary PLY: x right, y up, z the height, all in pixels.
    pub fn write_ply(&self, out: &mut impl Write, step: usize) -> std::io::Result<()> {
        let (columns, rows, vertices) = self.grid(step);
        let faces = 2 * (columns - 1) * (rows - 1);
        write!(
            out,
            "ply\nformat binary_little_endian 1.0\ncomment ptm surface: heights integrated from the normals\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             element face {faces}\nproperty list uchar uint vertex_indices\nend_header\n",
            vertices.len()
        )?;
        for v in &vertices {
            for c in v {
                out.write_all(&c.to_le_bytes())?;
            }
        }
        for [a, b, c] in triangles(columns, rows) {
            out.write_all(&[3])?;
            for i in [a, b, c] {
                out.write_all(&(i as u32).to_le_bytes())?;
            }
        }
        Ok(())
    }

    /// Writes the mesh of [`Self::write_ply`] as Wavefront OBJ (text, 1-based indices).
    pub fn write_obj(&self, out: &mut impl Write, step: usize) -> std::io::Result<()> {
        let (columns, rows, vertices) = self.grid(step);
        writeln!(out, "# ptm surface: heights integrated from the normals, in pixels")?;
        for [x, y, z] in &vertices {
            writeln!(out, "v {x} {y} {z}")?;
        }
        for [a, b, c] in triangles(columns, rows) {
            writeln!(out, "f {} {} {}", a + 1, b + 1, c + 1)?;
        }
        Ok(())
    }

    /// The vertices of every `step`-th pixel: (columns, rows, vertices).
    fn grid(&self, step: usize) -> (usize, usize, Vec<[f32; 3]>) {
        let step = step.max(1);
        let (w, h) = (self.width as usize, self.height as usize);
        let xs: Vec<usize> = (0..w).step_by(step).collect();
        let ys: Vec<usize> = (0..h).step_by(step).collect();
        let vertices = ys
            .iter()
            .flat_map(|&y| xs.iter().map(move |&x| [x as f32, (h - 1 - y) as f32, self.values[y * w + x]]))
            .collect();
        (xs.len(), ys.len(), vertices)
    }
}

/// Two counter-clockwise triangles (seen from +z) per grid cell.
fn triangles(columns: usize, rows: usize) -> impl Iterator<Item = [usize; 3]> {
    (0..rows.saturating_sub(1)).flat_map(move |r| {
        (0..columns.saturating_sub(1)).flat_map(move |c| {
            let (a, b) = (r * columns + c, r * columns + c + 1);
            let (d, e) = (a + columns, b + columns);
            // Row r is above row r + 1 (y up), so a, d, b turns counter-clockwise.
            [[a, d, b], [b, d, e]]
        })
    })
}

/// rustfft's AVX planner where the processor has AVX and FMA, its scalar one elsewhere.
///
/// Not rustfft's `FftPlanner`, which also carries an SSE planner: each planner's algorithms are
/// compiled into this crate for `f64`, and the three together were over half of ptm-fit's
/// compile time (twice over: the library and its tests), for a transform that runs once per
/// height map. Every x86-64 processor of the last decade takes the AVX path.
enum Planner {
    Avx(FftPlannerAvx<f64>),
    Scalar(FftPlannerScalar<f64>),
}

impl Planner {
    fn new() -> Self {
        FftPlannerAvx::new().map_or_else(|_| Self::Scalar(FftPlannerScalar::new()), Self::Avx)
    }

    fn plan(&mut self, len: usize, inverse: bool) -> std::sync::Arc<dyn Fft<f64>> {
        match (self, inverse) {
            (Self::Avx(p), false) => p.plan_fft_forward(len),
            (Self::Avx(p), true) => p.plan_fft_inverse(len),
            (Self::Scalar(p), false) => p.plan_fft_forward(len),
            (Self::Scalar(p), true) => p.plan_fft_inverse(len),
        }
    }
}

/// In-place 2-D FFT of a row-major `w` × `h` grid (rows, then columns).
fn fft_2d(planner: &mut Planner, data: &mut [Complex<f64>], w: usize, h: usize, inverse: bool) {
    let rows = planner.plan(w, inverse);
    data.par_chunks_mut(w).for_each(|row| rows.process(row));
    let columns = planner.plan(h, inverse);
    let mut transposed = vec![Complex::new(0.0, 0.0); w * h];
    transposed.par_chunks_mut(h).enumerate().for_each(|(x, column)| {
        for (y, c) in column.iter_mut().enumerate() {
            *c = data[y * w + x];
        }
        columns.process(column);
    });
    data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, v) in row.iter_mut().enumerate() {
            *v = transposed[x * h + y];
        }
    });
}
