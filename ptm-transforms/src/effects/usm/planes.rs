//! The unsharp-masking modes' high-pass planes: signed values at 8 bits with a scale per row
//! and term, two terms to a pixel, and their weighted sum under a light as 16-bit integer
//! multiply-adds (`vpmaddwd` on AVX2).

use ptm_core::MAX_TERMS;
use ptm_core::simd::Vectors;

use crate::kernels::{CHUNK, Span};

/// Most pairs of terms a basis has (sixteen terms).
pub const MAX_PAIRS: usize = MAX_TERMS / 2;

/// Precomputed signed planes (the unsharp-masking modes' high-pass planes), 8 bits a value
/// with a scale per row and term, stored two terms to a pixel: `pairs[p][i]` holds terms 2p
/// and 2p + 1 of pixel i (the second is 0 when the term count is odd), and term k of a pixel
/// in row y is q · `scale[y · terms + k]`.
///
/// Why this shape: a light move reads these planes on top of the map; stored at 16 bits they
/// made such a frame cost 2.0–2.2 directional frames (measured on one thread), at 8 bits it is
/// 1.6–1.7. 8 bits is what the file's own coefficients have, and each row's own scale makes the
/// step finer where the detail is small (tests/integration/effects.rs bounds the result against
/// the float formula). The pairing lets the weighted sum run as
/// 16-bit multiply-adds of adjacent lanes (`vpmaddwd`), two terms per instruction.
pub struct PairedPlanes {
    /// ⌈terms / 2⌉ planes of pixel pairs.
    pub pairs: Vec<Vec<[i8; 2]>>,
    /// `height × terms` scales, row by row.
    pub scale: Vec<f32>,
    terms: usize,
}

impl PairedPlanes {
    /// Quantises `planes` (one per term, `width × height` values each, rows top-down): what the
    /// streamed build must equal (the preparation itself fills [`PairPlane`]s row by row).
    #[cfg(test)]
    pub fn quantise(planes: &[Vec<f32>], width: usize) -> Self {
        let n = planes.first().map_or(0, Vec::len);
        let height = n.checked_div(width).unwrap_or(0);
        let pairs = planes
            .chunks(2)
            .map(|pair| {
                let mut plane = PairPlane::new(width, height);
                for (slot, values) in pair.iter().enumerate() {
                    for (y, row) in values.chunks_exact(width.max(1)).enumerate() {
                        plane.set_row(slot, y, row);
                    }
                }
                plane
            })
            .collect();
        Self::from_pairs(pairs, planes.len())
    }

    /// Assembles the planes of `terms` terms from their pairs (terms 2p and 2p + 1 in `pairs[p]`).
    pub fn from_pairs(pairs: Vec<PairPlane>, terms: usize) -> Self {
        let height = pairs.first().map_or(0, |p| p.scale[0].len());
        let mut scale = vec![1.0f32; height * terms];
        for y in 0..height {
            for k in 0..terms {
                scale[y * terms + k] = pairs[k / 2].scale[k % 2][y];
            }
        }
        Self { pairs: pairs.into_iter().map(|p| p.values).collect(), scale, terms }
    }

    /// Bytes that the planes of `terms` terms over `pixels` pixels in `rows` rows hold.
    pub fn bytes_for(pixels: usize, rows: usize, terms: usize) -> usize {
        terms.div_ceil(2) * pixels * 2 + rows * terms * 4
    }

    /// Bytes held.
    pub fn bytes_in_memory(&self) -> usize {
        self.pairs.iter().map(|p| p.len() * 2).sum::<usize>() + self.scale.len() * 4
    }

    /// The integer weights of row `y` under the light weights `weights`:
    /// Σ_k weight_k · value_k = unit · Σ_k q_k · W_k.
    #[inline(always)]
    pub fn weights(&self, weights: &[f32], y: u32) -> PairWeights {
        let terms = self.terms.min(weights.len());
        let scale = &self.scale[y as usize * self.terms..][..terms];
        let mut factors = [0.0f32; MAX_TERMS];
        for ((f, w), s) in factors.iter_mut().zip(weights).zip(scale) {
            *f = w * s;
        }
        let largest = factors.iter().fold(0.0f32, |m, f| m.max(f.abs()));
        // |q| ≤ 127 and |W| ≤ 16384 keep each 16-bit lane and the 32-bit sum far from overflow.
        let unit = if largest > 0.0 { largest / 16384.0 } else { 1.0 };
        let mut pairs = [[0i16; 2]; MAX_PAIRS];
        for (k, f) in factors[..terms].iter().enumerate() {
            pairs[k / 2][k % 2] = (f / unit).round() as i16;
        }
        PairWeights { pairs, len: terms.div_ceil(2), unit }
    }
}

/// One plane of [`PairedPlanes`] (two terms to a pixel) with its two terms' row scales, filled
/// row by row: the planes are built as the blurred rows come out, never from whole float planes.
pub struct PairPlane {
    values: Vec<[i8; 2]>,
    /// Per slot (term 2p, 2p + 1), the step of each row.
    scale: [Vec<f32>; 2],
    width: usize,
}

impl PairPlane {
    /// A plane of zeros for a `width × height` map (a missing second term stays 0).
    pub fn new(width: usize, height: usize) -> Self {
        Self { values: vec![[0; 2]; width * height], scale: [vec![1.0; height], vec![1.0; height]], width }
    }

    /// Quantises row `y` of the term in `slot` (0 or 1): 8 bits with the row's own step, the
    /// largest magnitude mapped to ±127.
    pub fn set_row(&mut self, slot: usize, y: usize, row: &[f32]) {
        let largest = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let step = if largest > 0.0 { largest / 127.0 } else { 1.0 };
        self.scale[slot][y] = step;
        let width = self.width;
        for (pair, &v) in self.values[y * width..(y + 1) * width].iter_mut().zip(row) {
            pair[slot] = (v / step).round().clamp(-127.0, 127.0) as i8;
        }
    }
}

/// One row's weights of [`PairedPlanes`], as integers.
#[derive(Clone, Copy, Debug)]
pub struct PairWeights {
    pairs: [[i16; 2]; MAX_PAIRS],
    len: usize,
    unit: f32,
}

/// `out[i] = unit · Σ_p (a_p · W_2p + b_p · W_2p+1)` over the span, for `P` pairs.
#[inline(always)]
fn paired_sum<const P: usize>(planes: &[&[[i8; 2]]], weights: &PairWeights, vectors: Vectors, out: &mut [f32]) {
    let n = out.len();
    let planes: [&[[i8; 2]]; P] = std::array::from_fn(|p| &planes[p][..n]);
    let w: [[i16; 2]; P] = std::array::from_fn(|p| weights.pairs[p]);
    let unit = weights.unit;
    #[cfg(target_arch = "x86_64")]
    let done = match vectors.avx2() {
        Some(simd) => paired_sum_avx2(simd, &planes, &w, unit, out),
        None => 0,
    };
    #[cfg(not(target_arch = "x86_64"))]
    let (done, _) = (0, vectors);
    for (i, o) in out.iter_mut().enumerate().skip(done) {
        let mut acc = 0i32;
        for p in 0..P {
            let [a, b] = planes[p][i];
            acc += i32::from(a) * i32::from(w[p][0]) + i32::from(b) * i32::from(w[p][1]);
        }
        *o = acc as f32 * unit;
    }
}

/// [`paired_sum`] eight pixels at a time with `vpmaddwd`, which LLVM does not find in the plain
/// loop (it widens and uses 32-bit multiplies). Returns how many pixels it wrote (a multiple
/// of 8). pulp's wrappers keep this free of `unsafe`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn paired_sum_avx2<const P: usize>(
    simd: pulp::x86::V3,
    planes: &[&[[i8; 2]]; P],
    weights: &[[i16; 2]; P],
    unit: f32,
    out: &mut [f32],
) -> usize {
    use pulp::{f32x8, i8x16, i16x16, i32x8};
    let lanes: [i16x16; P] = std::array::from_fn(|p| pulp::cast([weights[p]; 8]));
    let unit = simd.splat_f32x8(unit);
    let mut done = 0;
    for (block, o) in out.chunks_exact_mut(8).enumerate() {
        let i = block * 8;
        let mut acc: i32x8 = pulp::cast([0i32; 8]);
        for p in 0..P {
            let pairs: [[i8; 2]; 8] = planes[p][i..i + 8].try_into().expect("eight pixels");
            let wide = simd.convert_i8x16_to_i16x16(pulp::cast::<_, i8x16>(pairs));
            acc = simd.wrapping_add_i32x8(acc, simd.multiply_wrapping_add_adjacent_i16x16(wide, lanes[p]));
        }
        let value: f32x8 = simd.mul_f32x8(simd.convert_i32x8_to_f32x8(acc), unit);
        o.copy_from_slice(&pulp::cast::<f32x8, [f32; 8]>(value));
        done = i + 8;
    }
    done
}

/// The span's values of `planes` under the light weights `weights` into `out[..span.len]`.
/// `row` keeps the integer weights of the last row: a row's spans share them.
#[inline(always)]
pub(crate) fn sum_pairs(
    span: Span,
    (planes, weights): (&PairedPlanes, &[f32]),
    row: &mut Option<(u32, PairWeights)>,
    gather: &mut [[[i8; 2]; CHUNK]; MAX_PAIRS],
    out: &mut [f32],
) {
    let weights = match *row {
        Some((y, w)) if y == span.y => w,
        _ => {
            let w = planes.weights(weights, span.y);
            *row = Some((span.y, w));
            w
        }
    };
    let mut slices: [&[[i8; 2]]; MAX_PAIRS] = [&[]; MAX_PAIRS];
    for ((s, buf), p) in slices.iter_mut().zip(gather.iter_mut()).zip(&planes.pairs) {
        *s = span.read(p, buf);
    }
    let (slices, out) = (&slices[..weights.len], &mut out[..span.len]);
    match weights.len {
        1 => paired_sum::<1>(slices, &weights, span.vectors, out),
        2 => paired_sum::<2>(slices, &weights, span.vectors, out),
        3 => paired_sum::<3>(slices, &weights, span.vectors, out),
        4 => paired_sum::<4>(slices, &weights, span.vectors, out),
        5 => paired_sum::<5>(slices, &weights, span.vectors, out),
        6 => paired_sum::<6>(slices, &weights, span.vectors, out),
        7 => paired_sum::<7>(slices, &weights, span.vectors, out),
        _ => paired_sum::<8>(slices, &weights, span.vectors, out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_planes_give_the_weighted_sum_of_their_values() {
        let (width, height, terms) = (37usize, 3usize, 6usize);
        let mut rng = ptm_core::synthetic::SeededRng::new(11);
        // Row 1 has detail a hundred times smaller than the others: its own scale keeps it precise.
        let planes: Vec<Vec<f32>> = (0..terms)
            .map(|_| {
                (0..width * height)
                    .map(|i| {
                        let size = if i / width == 1 { 0.4 } else { 40.0 };
                        (rng.unit() * 2.0 - 1.0) * size
                    })
                    .collect()
            })
            .collect();
        let paired = PairedPlanes::quantise(&planes, width);
        let weights = [0.3f32, -0.2, 0.05, 0.6, -0.7, 1.0];
        let mut gather = [[[0i8; 2]; CHUNK]; MAX_PAIRS];
        for y in 0..height {
            let span = Span { start: y * width, step: 1, len: width, x: 0, y: y as u32, vectors: Vectors::detected() };
            let mut out = [0.0f32; CHUNK];
            sum_pairs(span, (&paired, &weights), &mut None, &mut gather, &mut out);
            // Each value is off by at most half a step of its row's scale.
            let bound: f32 = (0..terms).map(|k| weights[k].abs() * paired.scale[y * terms + k] / 2.0).sum();
            for x in 0..width {
                let want: f32 = (0..terms).map(|k| weights[k] * planes[k][y * width + x]).sum();
                assert!((out[x] - want).abs() <= bound * 1.01 + 1e-4, "row {y} x {x}: {} vs {want}", out[x]);
            }
            if y == 1 {
                assert!(bound < 0.01, "the quiet row keeps its precision: {bound}");
            }
        }
    }
}
