//! Surface normals recovered from the reflectance functions.
//!
//! PTM: the light direction that maximises the biquadratic (the paper's eqs. 16–17), with the
//! robust handling of docs/formats.md §2.3: degenerate and near-flat pixels point up, and when
//! the polynomial has no maximum inside the unit disc the maximum on the unit circle is used.
//! A degree-2 trigonometric polynomial has at most two maxima on the circle, so sampling it at
//! 32 angles brackets the global one; the reference ([`ptm_normal`]) refines that bracket by
//! golden-section search. RGB maps average the three channel normals. HSH: photometric stereo
//! with three synthetic lights at 45° elevation, as RTIViewer, Relight and OpenLIME do
//! (docs/formats.md §3.3).
//!
//! [`NormalMap::compute`] solves blocks of 64 pixels. For PTM every operation is written once
//! on [`Lanes`](crate::lanes) (sixteen pixels to a vector with AVX-512, eight with AVX2 and
//! FMA, plain arrays of eight elsewhere) and done on two vectors side by side ([`Wide`]), so that two
//! independent chains of square roots and reciprocals overlap; divisions are the processor's
//! approximate reciprocals with one Newton step. The interior maximum is selects instead of
//! branches; in the vectors where any pixel needs it, the circle maximum of every pixel comes
//! from the secular equation of the trust-region subproblem ([`circle`]: a fixed number of
//! Newton steps that find the global maximum without sampling). For HSH the photometric stereo
//! is folded into three multiply-adds per coefficient byte. Bands of blocks run in parallel.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

#[cfg(target_arch = "x86_64")]
use crate::lanes::{Avx2, Avx512};
use crate::lanes::{Lanes, Portable, Wide};
use crate::simd::{Loops, Vectors, vectorised};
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

    /// Computes the normals of a map: in bands of pixels (in parallel with the `parallel`
    /// feature), each band in blocks whose loops are vector code (AVX-512 or AVX2 when the
    /// processor has them). The results agree with [`NormalMap::compute_reference`] within 0.5° on every pixel
    /// (tested on real files, generated maps and random bytes) but those where a channel's
    /// circle maximum is a tie, or where the reference's 32 samples lead it to the lower of two
    /// maxima and this solver finds the higher (about 1 pixel in 2000 of random bytes).
    pub fn compute(map: &ReflectanceMap) -> Self {
        let never = AtomicBool::new(false);
        Self::compute_with(map, &|_| {}, &never).expect("a computation nobody cancels finishes")
    }

    /// [`NormalMap::compute`] that says how far it has got and can be stopped: `progress`
    /// gets the fraction of bands done (0–1, from whichever thread finished one), and `cancel`
    /// is read before every band; once it is set no new band starts and the result is `None`.
    /// A band is 65 536 pixels (a millisecond or two of work), so a cancel takes effect
    /// within one band's time.
    pub fn compute_with(map: &ReflectanceMap, progress: &(dyn Fn(f32) + Sync), cancel: &AtomicBool) -> Option<Self> {
        let planes = Self::compute_rows_with(map, 0..map.height(), progress, cancel)?;
        Some(Self { width: map.width(), height: map.height(), planes })
    }

    /// The normals of rows `rows` only, as the three Q15 planes of those rows (row-major, the
    /// first row first): the same solver and the same values as [`NormalMap::compute`], for a
    /// caller that streams the normals through its own work instead of caching them whole on
    /// the map (normal-usm on a map whose normals are not cached yet).
    pub fn compute_rows(map: &ReflectanceMap, rows: std::ops::Range<u32>) -> [Vec<i16>; 3] {
        let never = AtomicBool::new(false);
        Self::compute_rows_with(map, rows, &|_| {}, &never).expect("a computation nobody cancels finishes")
    }

    /// [`NormalMap::compute_rows`] with the progress and cancel of [`NormalMap::compute_with`].
    fn compute_rows_with(
        map: &ReflectanceMap,
        rows: std::ops::Range<u32>,
        progress: &(dyn Fn(f32) + Sync),
        cancel: &AtomicBool,
    ) -> Option<[Vec<i16>; 3]> {
        let width = map.width() as usize;
        let rows = rows.start.min(map.height()) as usize..rows.end.min(map.height()) as usize;
        let n = rows.len() * width;
        let first = rows.start * width;
        let mut planes = [vec![0i16; n], vec![0i16; n], vec![0i16; n]];
        let solver = BlockSolver::new(map);
        let bands = n.div_ceil(BAND).max(1);
        let done = AtomicUsize::new(0);
        let [px, py, pz] = &mut planes;
        type BandPlanes<'p> = ((&'p mut [i16], &'p mut [i16]), &'p mut [i16]);
        let do_band = |(b, ((bx, by), bz)): (usize, BandPlanes<'_>)| {
            if cancel.load(Ordering::Relaxed) {
                return;
            }
            vectorised(BandRun { solver: &solver, start: first + b * BAND, out: [bx, by, bz] });
            let finished = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(finished as f32 / bands as f32);
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            px.par_chunks_mut(BAND)
                .zip(py.par_chunks_mut(BAND))
                .zip(pz.par_chunks_mut(BAND))
                .enumerate()
                .for_each(do_band);
        }
        #[cfg(not(feature = "parallel"))]
        px.chunks_mut(BAND).zip(py.chunks_mut(BAND)).zip(pz.chunks_mut(BAND)).enumerate().for_each(do_band);
        (!cancel.load(Ordering::Relaxed)).then_some(planes)
    }

    /// The normals by the reference solver, one pixel at a time in double precision, with the
    /// circle maximum by golden-section search ([`ptm_normal`]): the specification that
    /// [`NormalMap::compute`] is tested against. About 50 times slower; not for rendering.
    #[doc(hidden)]
    pub fn compute_reference(map: &ReflectanceMap) -> Self {
        let solver = PixelNormals::new(map);
        let n = map.pixel_count();
        let mut planes = [Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n)];
        for i in 0..n {
            for (p, c) in planes.iter_mut().zip(quantise(solver.normal(i))) {
                p.push(c);
            }
        }
        Self { width: map.width(), height: map.height(), planes }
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

/// The reference solver: one pixel at a time, in double precision, with the per-term byte →
/// value maps hoisted.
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

/// Pixels solved together: the structure-of-arrays buffers of one block stay in L1, and every
/// step is a plain loop over the block that the compiler turns into vector code.
const BLOCK: usize = 64;

/// Pixels per parallel band (a multiple of [`BLOCK`]): large enough that scheduling costs
/// nothing, small enough that two cores share a 4096² map evenly.
const BAND: usize = BLOCK * 1024;

/// The per-map constants of the block solver: per-channel byte → value maps, and for HSH the
/// photometric-stereo matrices.
struct BlockSolver<'a> {
    map: &'a ReflectanceMap,
    /// `affine[channel][term]`.
    affine: Vec<Vec<crate::Affine>>,
    photometric: Option<Photometric>,
}

/// HSH normal recovery: the weights of the three synthetic lights and the inverse of the
/// matrix of their directions.
struct Photometric {
    /// `folded[channel][term]`: the normal's (x, y, z) per unit of the term's byte, the lights'
    /// weights (a sampled basis may weigh each channel differently), the inverse of the matrix
    /// of their directions and the byte → value map multiplied together (in double precision,
    /// then rounded once: see [`PHOTOMETRIC_CHUNK`]).
    folded: Vec<Vec<[f32; 3]>>,
    /// The normal's part that no byte changes (the byte → value maps' offsets).
    constant: [f32; 3],
}

/// One block's working set. Structure of arrays: `a[k][i]` is coefficient k of pixel i. PTM
/// pixels are solved in single precision (eight lanes to a vector); HSH's photometric stereo
/// ([`hsh_block`]) needs only `sum`.
struct Block {
    /// The five coefficients of one channel that shape its maximum (a5 only lifts it), / 255.
    a: [[f32; BLOCK]; 5],
    /// The normal summed over the channels and normalised (PTM), or the photometric-stereo
    /// normal (HSH).
    sum: [[f32; BLOCK]; 3],
}

impl<'a> BlockSolver<'a> {
    fn new(map: &'a ReflectanceMap) -> Self {
        let terms = map.basis().term_count();
        let channels = map.layout().coefficient_channels();
        let affine = (0..channels).map(|c| (0..terms).map(|k| map.quantisation().affine(c, k)).collect()).collect();
        let photometric = match map.basis() {
            Basis::Ptm => None,
            // HSH, SH and sampled bases: photometric stereo from three synthetic lights.
            _ => {
                let lights = synthetic_lights();
                let weights: [[[f64; MAX_TERMS]; 3]; 3] = lights.map(|l| {
                    map.weights(l).map(|w| std::array::from_fn(|k| w.as_slice().get(k).map_or(0.0, |&v| f64::from(v))))
                });
                let inverse = invert3(lights.map(|l| l.direction().map(f64::from)));
                let mut constant = [0.0; 3];
                let folded = (0..channels)
                    .map(|ch| {
                        (0..terms)
                            .map(|k| {
                                let af = map.quantisation().affine(ch, k);
                                // f_j per unit of the term's value, then n_c.
                                let per_value: [f64; 3] = std::array::from_fn(|j| weights[j][ch][k]);
                                let n: [f64; 3] = mat_vec(&inverse, per_value);
                                for (c, n) in constant.iter_mut().zip(n) {
                                    *c += n * f64::from(af.add);
                                }
                                n.map(|n| (n * f64::from(af.mul)) as f32)
                            })
                            .collect()
                    })
                    .collect();
                Some(Photometric { folded, constant: constant.map(|c| c as f32) })
            }
        };
        Self { map, affine, photometric }
    }

    /// Solves map pixels `start..start + out[c].len()` into the three output planes.
    #[inline(always)]
    fn band<L: Lanes>(&self, l: L, vectors: Vectors, start: usize, out: [&mut [i16]; 3]) {
        let [ox, oy, oz] = out;
        let mut block = Block { a: [[0.0; BLOCK]; 5], sum: [[0.0; BLOCK]; 3] };
        let band_len = ox.len();
        // HSH: the band's part of every coefficient plane with its folded factors, in the
        // order of `Photometric::folded` (channel, then term), found once per band.
        let terms: Vec<(&[u8], [f32; 3])> = match &self.photometric {
            None => Vec::new(),
            Some(p) => p
                .folded
                .iter()
                .enumerate()
                .flat_map(|(ch, folded)| {
                    folded.iter().enumerate().map(move |(k, &g)| (&self.map.plane(ch, k)[start..start + band_len], g))
                })
                .collect(),
        };
        // The band's part of every plane the blocks read (PTM: the five of each channel that
        // `ptm_block` reads), found once: each is a stream of its own (15 for an RGB PTM, 27
        // for an RGB map of HSH order 3), more than the hardware prefetcher follows, so every
        // block asks for each one's line a few blocks ahead.
        let shaping = block.a.len();
        let streams: Vec<&[u8]> = match &self.photometric {
            None => (0..self.affine.len())
                .flat_map(|ch| (0..shaping).map(move |k| &self.map.plane(ch, k)[start..start + band_len]))
                .collect(),
            Some(_) => terms.iter().map(|&(plane, _)| plane).collect(),
        };
        let blocks = ox.chunks_mut(BLOCK).zip(oy.chunks_mut(BLOCK)).zip(oz.chunks_mut(BLOCK));
        for (b, ((bx, by), bz)) in blocks.enumerate() {
            let len = bx.len();
            let ahead = (b + PREFETCH_BLOCKS) * BLOCK;
            if ahead < band_len {
                let end = (ahead + BLOCK).min(band_len);
                streams.iter().for_each(|plane| vectors.prefetch(&plane[ahead..end]));
            }
            match &self.photometric {
                None => self.ptm_block(l, &mut block, start + b * BLOCK, len),
                Some(p) => hsh_block(&terms, p.constant, &mut block.sum, b * BLOCK, len),
            }
            // A plane at a time: a loop the compiler turns into vector code (three interleaved
            // outputs were stored one i16 at a time).
            for (out, sum) in [bx, by, bz].into_iter().zip(&block.sum) {
                for (o, &s) in out.iter_mut().zip(&sum[..len]) {
                    *o = quantise_one(s);
                }
            }
        }
    }

    /// PTM: each channel's normal (interior maximum, else the circle maximum), summed over the
    /// channels and normalised, into `block.sum`.
    #[inline(always)]
    fn ptm_block<L: Lanes>(&self, l: L, block: &mut Block, first: usize, len: usize) {
        for (ch, affine) in self.affine.iter().enumerate() {
            for (k, (a, af)) in block.a.iter_mut().zip(affine).enumerate() {
                let plane = &self.map.plane(ch, k)[first..first + len];
                // The reference's value / 255, as one multiply-add.
                let (mul, add) = (af.mul * (1.0 / 255.0), af.add * (1.0 / 255.0));
                for (o, &byte) in a[..len].iter_mut().zip(plane) {
                    *o = f32::from(byte) * mul + add;
                }
            }
            let channels = self.affine.len();
            // One channel's normal is a unit vector already; RGB's sum of three is normalised.
            channel_normals(l, block, len, ch > 0, channels > 1 && ch + 1 == channels);
        }
    }
}

/// HSH: photometric stereo with the three synthetic lights for the block's pixels
/// `at..at + len` of the band (`terms`: the band's coefficient planes and their folded
/// factors), into `sum`.
///
/// n_c = Σ_j inverse_cj · f_j with f_j = Σ over channels and terms of weight_jk · value_k and
/// value_k = byte_k · mul_k + add_k: folded into n_c = constant_c + Σ g_ck · byte_k
/// ([`Photometric::folded`]), three multiply-adds per byte, in single precision.
/// [`PHOTOMETRIC_CHUNK`] pixels at a time with every term added in, so that the sums stay in
/// registers instead of going through memory once per term.
#[inline(always)]
fn hsh_block(terms: &[(&[u8], [f32; 3])], constant: [f32; 3], sum: &mut [[f32; BLOCK]; 3], at: usize, len: usize) {
    let full = len - len % PHOTOMETRIC_CHUNK;
    for i in (0..full).step_by(PHOTOMETRIC_CHUNK) {
        photometric_chunk::<PHOTOMETRIC_CHUNK>(terms, constant, sum, at, i);
    }
    for i in full..len {
        photometric_chunk::<1>(terms, constant, sum, at, i);
    }
}

/// Pixels whose photometric-stereo sums are kept in registers together: 3 × 16 floats, six
/// AVX2 registers. Single precision (the folded factors found in double precision, then
/// rounded): on random bytes of orders 2–4 the worst angle to the double-precision reference
/// stays the Q15 rounding's, 0.002°, while eight lanes to a vector instead of four made HSH
/// normals 1.4–2.8 times faster (docs/effects.md).
const PHOTOMETRIC_CHUNK: usize = 16;

/// [`hsh_block`] for the `N` pixels from the block's pixel `i` (the band's `at + i`).
#[inline(always)]
fn photometric_chunk<const N: usize>(
    terms: &[(&[u8], [f32; 3])],
    constant: [f32; 3],
    sum: &mut [[f32; BLOCK]; 3],
    at: usize,
    i: usize,
) {
    let mut x = [constant[0]; N];
    let mut y = [constant[1]; N];
    let mut z = [constant[2]; N];
    for (plane, g) in terms {
        let bytes = &plane[at + i..][..N];
        for l in 0..N {
            let b = f32::from(bytes[l]);
            x[l] += g[0] * b;
            y[l] += g[1] * b;
            z[l] += g[2] * b;
        }
    }
    let [sx, sy, sz] = sum;
    for l in 0..N {
        let (x, y, z) = (x[l], y[l], z[l]);
        let len = (x * x + y * y + z * z).sqrt();
        let inv = 1.0 / len;
        let n = if z > 0.0 && len.is_finite() { [x * inv, y * inv, z * inv] } else { [0.0, 0.0, 1.0] };
        [sx[i + l], sy[i + l], sz[i + l]] = n;
    }
}

/// One channel's normal of every pixel of the block (`block.a` holds its coefficients), into
/// `block.sum` (added to it with `add`, then normalised with `normalise`): `L::N` pixels at a
/// time in registers, the interior maximum first and, in the sets of lanes where any pixel has
/// none, the circle maximum of all of them, taken where needed.
#[inline(always)]
fn channel_normals<L: Lanes>(l: L, block: &mut Block, len: usize, add: bool, normalise: bool) {
    for at in (0..len).step_by(L::N) {
        let [a0, a1, a2, a3, a4] = &block.a;
        let a = [l.load(&a0[at..]), l.load(&a1[at..]), l.load(&a2[at..]), l.load(&a3[at..]), l.load(&a4[at..])];
        let ([mut x, mut y, mut z], on_circle) = interior(l, a);
        if l.any(on_circle) {
            let (u, v) = circle(l, a);
            x = l.select(on_circle, u, x);
            y = l.select(on_circle, v, y);
            // On the circle lw is 0 (the reference's is 0 up to its rounding, 10⁻⁸): not
            // √(1 − u² − v²) of single-precision u and v, whose 3 · 10⁻⁴ would tilt an RGB
            // pixel whose three channel normals nearly cancel.
            z = l.select(on_circle, l.splat(0.0), z);
        }
        let [sx, sy, sz] = &mut block.sum;
        if add {
            (x, y, z) = (l.add(l.load(&sx[at..]), x), l.add(l.load(&sy[at..]), y), l.add(l.load(&sz[at..]), z));
        }
        if normalise {
            // [`normalise`]'s: (0, 0, 1) where the length is below 10⁻¹² or not finite.
            let l2 = l.mul_add(x, x, l.mul_add(y, y, l.mul(z, z)));
            let inv = l.rsqrt(l2);
            let ok = l.and(l.gt(l2, l.splat(1e-24)), l.finite(inv));
            let zero = l.splat(0.0);
            (x, y, z) = (
                l.select(ok, l.mul(x, inv), zero),
                l.select(ok, l.mul(y, inv), zero),
                l.select(ok, l.mul(z, inv), l.splat(1.0)),
            );
        }
        l.store(x, &mut sx[at..]);
        l.store(y, &mut sy[at..]);
        l.store(z, &mut sz[at..]);
    }
}

/// The interior maximum of a set of lanes' pixels ([`ptm_normal`]'s first part, its operations as
/// selects instead of branches, in single precision with the approximate reciprocal), and
/// the pixels that have none and take the circle's maximum.
#[inline(always)]
fn interior<L: Lanes>(l: L, [a0, a1, a2, a3, a4]: [L::F; 5]) -> ([L::F; 3], L::M) {
    let eps = l.splat(EPSILON as f32);
    let small = |x: L::F| l.lt(l.abs(x), eps);
    let flat = l.and(l.and(l.and(small(a0), small(a1)), l.and(small(a2), small(a3))), small(a4));
    let det = l.sub(l.mul(l.mul(l.splat(4.0), a0), a1), l.mul(a2, a2));
    let degenerate = small(det);
    let uncoupled = small(a2);
    let two = l.splat(2.0);
    // The numerator and denominator of the branch taken, then one reciprocal each.
    let nu = l.select(uncoupled, l.neg(a3), l.sub(l.mul(a2, a4), l.mul(l.mul(two, a1), a3)));
    let du = l.select(uncoupled, l.mul(two, a0), det);
    let nv = l.select(uncoupled, l.neg(a4), l.sub(l.mul(a2, a3), l.mul(l.mul(two, a0), a4)));
    let dv = l.select(uncoupled, l.mul(two, a1), det);
    // `safe_div`: a vanishing denominator of the uncoupled case gives 0.
    let vanishing = |d: L::F| l.or(degenerate, l.and(uncoupled, l.lt(l.abs(d), l.splat(1e-12))));
    let zero = l.splat(0.0);
    let lu = l.select(vanishing(du), zero, l.mul(nu, l.recip(du)));
    let lv = l.select(vanishing(dv), zero, l.mul(nv, l.recip(dv)));
    let is_maximum = l.and(l.gt(det, eps), l.lt(a0, l.neg(eps)));
    let r2 = l.mul_add(lu, lu, l.mul(lv, lv));
    // r2 ≤ 1 − ε is false for NaN, and for infinite lu or lv.
    let inside = l.le(r2, l.splat(1.0 - EPSILON as f32));
    let lw = l.sqrt(l.max(l.sub(l.splat(1.0), r2), zero));
    let n = [l.select(flat, zero, lu), l.select(flat, zero, lv), l.select(flat, l.splat(1.0), lw)];
    (n, l.not(l.or(flat, l.and(is_maximum, inside))))
}

/// Newton steps on the secular equation (see [`circle`]): enough to put the point in the right
/// lobe and near its top; measured on 2 · 10⁶ random coefficient sets, the worst angle to the
/// reference after them and [`POLISH_STEPS`] is 0.23°.
const SECULAR_STEPS: usize = 3;

/// Newton steps on f′(θ) = 0 from the secular equation's point (quadratic convergence).
const POLISH_STEPS: usize = 2;

/// The maximum on the unit circle of a set of lanes' biquadratics, as unit vectors (u, v): the
/// same operations for every lane, no branch.
///
/// The maths: on the circle f = xᵀAx + g·x with A = [[a0, a2/2], [a2/2, a1]] and g = (a3, a4). At a
/// stationary point 2Ax + g = 2μx, and the global maximum is the one with μ ≥ λ1, the larger
/// eigenvalue of A (the trust-region subproblem's characterisation): no sampling has to guess
/// which of two maxima is higher. In A's eigenvectors e1, e2 (λ1 − λ2 = δ ≥ 0) with
/// γ = (g·e1, g·e2)/2 and r = μ − λ1 ≥ 0, the point is x1 = γ1/r, x2 = γ2/(r + δ), and r solves
/// the secular equation γ1²/r² + γ2²/(r + δ)² = 1. Newton's method on 1/|x(r)| − 1 (nearly
/// linear and concave in r) from the lower bound max(|γ1|, |γ| − δ) climbs to the root without
/// overshooting. Where γ1 ≈ 0 (the "hard case": two mirror-image maxima and r → 0), x1 comes
/// from |x| = 1 instead, with γ1's sign; that is also the better-conditioned choice whenever
/// x1² δ > r. Then [`POLISH_STEPS`] Newton steps on f′(θ) with the rotation to first order and
/// the vector normalised.
#[inline(always)]
fn circle<L: Lanes>(l: L, [a0, a1, a2, a3, a4]: [L::F; 5]) -> (L::F, L::F) {
    let (zero, half, one) = (l.splat(0.0), l.splat(0.5), l.splat(1.0));
    // A's eigenvector e1 from whichever row of A − λ1 I is the larger (λ1 = (a0 + a1)/2 + s),
    // then normalised; A = λ I (s = 0) has every direction as eigenvector.
    let dd = l.mul(half, l.sub(a0, a1));
    let h = l.mul(half, a2);
    let s = l.sqrt(l.mul_add(dd, dd, l.mul(h, h)));
    let delta = l.add(s, s);
    let upper = l.ge(dd, zero);
    let (ex, ey) = (l.select(upper, l.add(s, dd), h), l.select(upper, h, l.sub(s, dd)));
    let e2 = l.mul_add(ex, ex, l.mul(ey, ey));
    let usable = l.gt(e2, l.splat(1e-30));
    let inv = l.rsqrt(e2);
    let (ex, ey) = (l.select(usable, l.mul(ex, inv), one), l.select(usable, l.mul(ey, inv), zero));
    let g1 = l.mul(half, l.mul_add(a3, ex, l.mul(a4, ey)));
    let g2 = l.mul(half, l.sub(l.mul(a4, ex), l.mul(a3, ey)));
    // r ≥ |γ1| (x1² ≤ 1) and r + δ ≥ |γ| (x1² + x2² ≥ |γ|²/(r + δ)²); the floor keeps the
    // reciprocals finite. Then γ1²/r² ≤ 1 and γ2²/(r + δ)² ≤ 1 at every iterate.
    let (g1s, g2s) = (l.mul(g1, g1), l.mul(g2, g2));
    let lo = l.max(l.max(l.sub(l.sqrt(l.add(g1s, g2s)), delta), l.abs(g1)), l.splat(1e-18));
    // Newton on S^(−1/2) − 1 with S = |x(r)|² = γ1²/r² + γ2²/D² (D = r + δ): the step
    // S (√S − 1) / T with T = γ1²/r³ + γ2²/D³, multiplied through by r³D³ so that it takes
    // one square root and one reciprocal: (√N − rD) N / M with N = γ1²D² + γ2²r² and
    // M = γ1²D³ + γ2²r³. M = 0 only for g = 0, where r stays at the floor.
    let mut r = lo;
    for _ in 0..SECULAR_STEPS {
        let d = l.add(r, delta);
        let (r2, d2) = (l.mul(r, r), l.mul(d, d));
        let (p, q) = (l.mul(g1s, d2), l.mul(g2s, r2));
        let n = l.add(p, q);
        let m = l.mul_add(p, d, l.mul(q, r));
        let next = l.mul_add(l.mul(l.sub(l.sqrt(n), l.mul(r, d)), n), l.recip(m), r);
        r = l.select(l.gt(m, zero), l.max(next, lo), r);
    }
    // The unit vector x(r) in the map's axes.
    let d = l.add(r, delta);
    let q = l.recip(l.mul(r, d));
    let x2 = l.mul(l.mul(g2, r), q);
    let x1_secular = l.mul(l.mul(g1, d), q);
    let c2 = l.max(l.sub(one, l.mul(x2, x2)), zero);
    let x1 = l.select(l.gt(l.mul(c2, delta), r), l.copysign(l.sqrt(c2), g1), x1_secular);
    // Only A = λ I with g = 0 leaves (0, 0): f is constant on the circle and e1 will do.
    let (mut u, mut v) = unit_or(l, l.sub(l.mul(x1, ex), l.mul(x2, ey)), l.mul_add(x1, ey, l.mul(x2, ex)), (ex, ey));
    // Newton on f′(θ) = 0: f(θ) = b cos2θ + c sin2θ + d cosθ + e sinθ + const,
    // f′ = 2 (c cos2θ − b sin2θ) + e cosθ − d sinθ, f″ = −4 (b cos2θ + c sin2θ) − (d cosθ + e sinθ),
    // with b = dd, c = h, d = a3, e = a4.
    let (limit, four) = (l.splat(0.25), l.splat(4.0));
    for _ in 0..POLISH_STEPS {
        let (cos2, sin2) = (l.sub(l.mul(u, u), l.mul(v, v)), l.mul(l.add(u, u), v));
        let t = l.sub(l.mul(h, cos2), l.mul(dd, sin2));
        let d1 = l.add(l.add(t, t), l.sub(l.mul(a4, u), l.mul(a3, v)));
        let d2 = l.sub(l.neg(l.mul(four, l.mul_add(dd, cos2, l.mul(h, sin2)))), l.mul_add(a3, u, l.mul(a4, v)));
        // No step where f is not concave (the point is not near a maximum's top there), none
        // from a NaN, and none long enough to leave the lobe where f″ is nearly 0.
        let x = l.mul(l.neg(d1), l.recip(d2));
        let taken = l.and(l.lt(d2, zero), l.le(x, l.splat(f32::INFINITY)));
        let step = l.select(taken, l.max(l.min(x, limit), l.neg(limit)), zero);
        (u, v) = unit_or(l, l.sub(u, l.mul(step, v)), l.mul_add(step, u, v), (u, v));
    }
    (u, v)
}

/// (u, v) / |(u, v)|, or `fallback` where that is not finite.
#[inline(always)]
fn unit_or<L: Lanes>(l: L, u: L::F, v: L::F, (fu, fv): (L::F, L::F)) -> (L::F, L::F) {
    let l2 = l.mul_add(u, u, l.mul(v, v));
    let inv = l.rsqrt(l2);
    let ok = l.and(l.gt(l2, l.splat(1e-30)), l.finite(inv));
    (l.select(ok, l.mul(u, inv), fu), l.select(ok, l.mul(v, inv), fv))
}

/// [`quantise`] of one coordinate in single precision, rounding to nearest (ties to even; the reference rounds
/// them away from zero, a unit of the last place at exact halves) by [`crate::round_to_i32`],
/// which stays vector code.
#[inline(always)]
fn quantise_one(c: f32) -> i16 {
    // NaN (from a file's non-finite scale) goes to 0, as the reference's conversion does.
    let x = if c.is_nan() { 0.0 } else { c.clamp(-1.0, 1.0) * NORMAL_ONE };
    crate::round_to_i32(x) as i16
}

/// [`quantise_one`] of each coordinate.
#[cfg(test)]
fn quantise_fast(v: [f32; 3]) -> [i16; 3] {
    v.map(quantise_one)
}

/// How many blocks ahead [`BlockSolver::band`] asks for the coefficient planes' lines.
const PREFETCH_BLOCKS: usize = 2;

/// Vectors solved side by side (see [`Wide`]); a divisor of [`BLOCK`] / 16. Two measured
/// fastest with both AVX-512 and AVX2: one leaves the chain of square roots and reciprocals
/// waiting on itself, four run out of registers.
const CHAINS: usize = 2;

/// Runs one band: with [`Avx512`] or [`Avx2`] lanes in the context compiled for that unit
/// when the processor has it ([`crate::simd::vectorised`]), else with [`Portable`] ones.
struct BandRun<'s, 'a, 'o> {
    solver: &'s BlockSolver<'a>,
    start: usize,
    out: [&'o mut [i16]; 3],
}

impl Loops for BandRun<'_, '_, '_> {
    type Output = ();

    #[inline(always)]
    fn run(self, vectors: Vectors) {
        #[cfg(target_arch = "x86_64")]
        if let Some(v4) = vectors.avx512() {
            return self.solver.band(Wide::<_, CHAINS>(Avx512(v4)), vectors, self.start, self.out);
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(v3) = vectors.avx2() {
            return self.solver.band(Wide::<_, CHAINS>(Avx2(v3)), vectors, self.start, self.out);
        }
        self.solver.band(Wide::<_, CHAINS>(Portable), vectors, self.start, self.out);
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

    #[test]
    fn rows_computed_alone_are_the_rows_of_the_whole_map() {
        for basis in [Basis::Ptm, Basis::Hsh { order: 3 }] {
            let (w, h) = (67usize, 41u32);
            let map = crate::synthetic::noise(w as u32, h, basis, crate::Layout::Lrgb, 3).unwrap();
            let whole = NormalMap::compute(&map);
            for rows in [0..h, 5..6, 17..40, 40..41] {
                let part = NormalMap::compute_rows(&map, rows.clone());
                let span = rows.start as usize * w..rows.end as usize * w;
                for (p, all) in part.iter().zip(whole.planes()) {
                    assert!(p[..] == all[span.clone()], "{basis:?} rows {rows:?}");
                }
            }
        }
    }

    /// The angle between two vectors of any length (quantised normals are not exactly unit).
    fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
        let d: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        let c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
        (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt().atan2(d).to_degrees()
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

    /// The circle function of `a` (on the reference's scale) at 36 000 angles, and its range.
    fn circle_scan(a: &[f64; 6]) -> (Vec<f64>, f64) {
        let scan: Vec<f64> = (0..36_000)
            .map(|k| {
                let (v, u) = (f64::from(k) / 36_000.0 * std::f64::consts::TAU).sin_cos();
                a[0] * u * u + a[1] * v * v + a[2] * u * v + a[3] * u + a[4] * v
            })
            .collect();
        let (lo, hi) = scan.iter().fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        (scan, hi - lo)
    }

    /// Whether the choice between two circle maxima is decided by rounding: the function has
    /// two maxima on the circle within 10⁻⁵ of its range of each other. Either answer is then
    /// right, and they may differ by any angle.
    fn circle_tie(a: &[f64; 6]) -> bool {
        let (f, range) = circle_scan(&a.map(|v| v / 255.0));
        let n = f.len();
        let mut maxima: Vec<f64> =
            (0..n).filter(|&k| f[k] >= f[(k + n - 1) % n] && f[k] > f[(k + 1) % n]).map(|k| f[k]).collect();
        maxima.sort_by(|x, y| y.total_cmp(x));
        maxima.len() >= 2 && maxima[0] - maxima[1] <= 1e-5 * range
    }

    /// The six PTM coefficient values of channel `ch` at pixel `i` (the 0..255 scale).
    fn pixel_coefficients(map: &ReflectanceMap, ch: usize, i: usize) -> [f64; 6] {
        std::array::from_fn(|k| f64::from(map.quantisation().affine(ch, k).apply(map.plane(ch, k)[i])))
    }

    /// Whether any coefficient channel of pixel `i` has two circle maxima that tie.
    fn any_channel_ties(map: &ReflectanceMap, i: usize) -> bool {
        (0..map.layout().coefficient_channels()).any(|ch| circle_tie(&pixel_coefficients(map, ch, i)))
    }

    /// The value of the circle function of `a` (on the reference's scale) at (u, v) less the
    /// highest of the scan, in units of the function's range: 0 at the circle's maximum.
    fn below_circle_maximum(a: &[f64; 6], u: f64, v: f64) -> f64 {
        let a = a.map(|v| v / 255.0);
        let (f, range) = circle_scan(&a);
        let best = f.iter().copied().fold(f64::MIN, f64::max);
        (a[0] * u * u + a[1] * v * v + a[2] * u * v + a[3] * u + a[4] * v - best) / range
    }

    /// Whether the reference's circle maximum of `a` is not the highest point of the circle: its
    /// 32 samples put it on the lower of two maxima (samples that tie exactly, as f(π/2) and
    /// f(3π/2) do when a4 = 0, go to the later one). The scan finds a point higher by more
    /// than 10⁻⁵ of the function's range.
    fn reference_misses(a: &[f64; 6]) -> bool {
        let (v, u) = circle_maximum(&a.map(|v| v / 255.0)).sin_cos();
        below_circle_maximum(a, u, v) < -1e-5
    }

    /// Compares the fast solver with the reference on every pixel: within 0.5°, except where
    /// a PTM channel's circle maximum is a tie or the reference's is not the highest point of
    /// the circle (counted; fewer than 1 in 1000 per channel; on a one-channel map the fast
    /// normal must then be the circle's maximum). Returns the worst and the mean angle of the others.
    fn assert_agrees_with_reference(map: &ReflectanceMap) -> (f64, f64) {
        let fast = NormalMap::compute(map);
        let reference = NormalMap::compute_reference(map);
        let terms = map.basis().term_count();
        let (mut worst, mut sum) = (0f64, 0f64);
        let (mut ties, mut misses) = (0, 0);
        for i in 0..map.pixel_count() {
            let (f, r) = (fast.get(i).map(f64::from), reference.get(i).map(f64::from));
            let angle = angle_deg(f, r);
            if angle <= 0.5 {
                worst = worst.max(angle);
                sum += angle;
                continue;
            }
            let coefficients = |ch: usize| pixel_coefficients(map, ch, i);
            let channels = 0..map.layout().coefficient_channels();
            let ptm = map.basis() == Basis::Ptm;
            if ptm && any_channel_ties(map, i) {
                ties += 1;
            } else if ptm && channels.clone().any(|ch| reference_misses(&coefficients(ch))) {
                // With one channel the fast normal is that channel's: it must be the maximum.
                if channels.len() == 1 {
                    // On the unit circle: the quantised normal's length is 1 only to 3 · 10⁻⁵.
                    let l = f[0].hypot(f[1]);
                    let below = below_circle_maximum(&coefficients(0), f[0] / l, f[1] / l);
                    assert!(below > -1e-5, "pixel {i}: fast {f:?} is {below:e} of the range below the maximum");
                }
                misses += 1;
            } else {
                panic!("pixel {i} of {terms}-term map: fast {f:?}, reference {r:?}, {angle:.3}°");
            }
        }
        let others = map.pixel_count() - ties - misses;
        println!(
            "{:?} {:?}: worst {worst:.4}°, mean {:.5}°; {ties} ties and {misses} pixels where the reference misses \
             the circle's maximum, in {} pixels",
            map.basis(),
            map.layout(),
            sum / others.max(1) as f64,
            map.pixel_count()
        );
        let channels = if map.basis() == Basis::Ptm { map.layout().coefficient_channels() } else { 1 };
        assert!(
            (ties + misses) * 1_000 <= map.pixel_count() * channels,
            "{ties} ties, {misses} misses in {} pixels",
            map.pixel_count()
        );
        (worst, sum / others.max(1) as f64)
    }

    /// The agreement on 5 · 10⁶ pixels of random bytes, where the rarer worst cases show: the
    /// worst angles here are 0.08° and 0.31° (one channel) and 0.48° (RGB), the same as the
    /// solver before the vector rewrite (run with `--release --ignored`; 40 s).
    #[test]
    #[ignore]
    fn fast_solver_agrees_with_reference_on_large_random_maps() {
        for seed in [11, 12] {
            let map = crate::synthetic::noise(2048, 1024, Basis::Ptm, crate::Layout::Lum, seed).unwrap();
            assert_agrees_with_reference(&map);
        }
        let map = crate::synthetic::noise(1024, 1024, Basis::Ptm, crate::Layout::Rgb, 13).unwrap();
        assert_agrees_with_reference(&map);
    }

    #[test]
    fn fast_solver_agrees_with_reference_on_random_bytes() {
        for (basis, layout, seed) in [
            (Basis::Ptm, crate::Layout::Lrgb, 1),
            (Basis::Ptm, crate::Layout::Rgb, 2),
            (Basis::Ptm, crate::Layout::Lum, 3),
            (Basis::Hsh { order: 2 }, crate::Layout::Rgb, 4),
            (Basis::Hsh { order: 3 }, crate::Layout::Lrgb, 5),
            (Basis::Hsh { order: 4 }, crate::Layout::Rgb, 6),
        ] {
            // 300 × 217: not a multiple of the block or band size.
            let map = crate::synthetic::noise(300, 217, basis, layout, seed).unwrap();
            assert_agrees_with_reference(&map);
        }
    }

    #[test]
    fn fast_solver_agrees_with_reference_on_wide_quantisation() {
        // Scales that put most pixels far outside the disc or make them saddles, and a map
        // where most pixels are flat or degenerate (every byte near the bias).
        let mut rng = crate::synthetic::SeededRng::new(9);
        let n = 256 * 256;
        for (scale, spread) in [(8.0f32, 255u8), (0.01, 255), (1e-3, 3)] {
            let coefficients = (0..6)
                .map(|_| {
                    let mut p = vec![0u8; n];
                    rng.fill(&mut p);
                    p.iter_mut().for_each(|b| *b = 128u8.wrapping_add(*b % spread.max(1)).wrapping_sub(spread / 2));
                    p
                })
                .collect();
            let map = ReflectanceMap::new(crate::MapParts {
                width: 256,
                height: 256,
                basis: Basis::Ptm,
                layout: crate::Layout::Lum,
                quantisation: crate::Quantisation::ptm(vec![scale; 6], vec![128.0; 6]),
                coefficients,
                albedo: Vec::new(),
                source: crate::SourceInfo::default(),
            })
            .unwrap();
            assert_agrees_with_reference(&map);
        }
    }

    #[test]
    fn fast_solver_agrees_with_reference_on_a_sphere() {
        let truth = |x: u32, y: u32| {
            let u = (x as f32 - 60.0) / 64.0;
            let v = (60.0 - y as f32) / 64.0;
            let z = (1.0 - u * u - v * v).max(0.0).sqrt();
            let l = (u * u + v * v + z * z).sqrt();
            [u / l, v / l, z / l]
        };
        let map = crate::synthetic::from_normals(121, 121, truth, |_, _| [200, 180, 160]).unwrap();
        let (worst, _) = assert_agrees_with_reference(&map);
        // Interior maxima take the reference's operations (to the reciprocal's 2⁻²²); the rim
        // pixels take the circle, solved in single precision: 0.0017° measured (0.012° before
        // the vector rewrite).
        assert!(worst < 0.05, "{worst}°");
    }

    #[test]
    fn progress_reaches_one_and_a_cancel_stops_between_bands() {
        // 5 bands and a bit: the last band is short.
        let map = crate::synthetic::noise(512, 650, Basis::Ptm, crate::Layout::Lrgb, 8).unwrap();
        let reports = std::sync::Mutex::new(Vec::new());
        let go = AtomicBool::new(false);
        let normals = NormalMap::compute_with(&map, &|f| reports.lock().unwrap().push(f), &go).unwrap();
        assert_eq!(normals, NormalMap::compute(&map));
        let mut seen = reports.into_inner().unwrap();
        seen.sort_by(f32::total_cmp);
        assert_eq!(seen.len(), map.pixel_count().div_ceil(BAND));
        assert!(seen[0] > 0.0 && seen[0] < 1.0 && seen.last() == Some(&1.0), "{seen:?}");
        // Cancelled after the first band: no other band starts, and there is no result.
        let stop = AtomicBool::new(false);
        let count = AtomicUsize::new(0);
        let stopped = NormalMap::compute_with(
            &map,
            &|_| {
                count.fetch_add(1, Ordering::Relaxed);
                stop.store(true, Ordering::Relaxed);
            },
            &stop,
        );
        assert!(stopped.is_none());
        // Each thread may have started one band before it saw the flag.
        let threads = if cfg!(feature = "parallel") { rayon::current_num_threads() } else { 1 };
        assert!(count.load(Ordering::Relaxed) <= threads, "{} bands ran", count.load(Ordering::Relaxed));
        assert!(!map.has_normals());
        assert!(map.normals_with(&|_| {}, &AtomicBool::new(true)).is_none() && !map.has_normals());
        assert!(map.normals_with(&|_| {}, &AtomicBool::new(false)).is_some() && map.has_normals());
    }

    /// The portable lanes (every processor without AVX2, and the web build) run the same
    /// solver with exact divisions and square roots: the same normals within a unit of Q15 on
    /// nearly every pixel, and within 0.5° of each other wherever a channel's two circle maxima
    /// do not tie.
    #[test]
    fn portable_lanes_agree_with_the_vectors() {
        for (layout, seed) in [(crate::Layout::Lrgb, 21), (crate::Layout::Rgb, 22)] {
            let map = crate::synthetic::noise(256, 256, Basis::Ptm, layout, seed).unwrap();
            let solver = BlockSolver::new(&map);
            let n = map.pixel_count();
            // Each unit this processor has (AVX-512, AVX2), outside the vector context: the
            // same operations, called instead of inlined.
            let solve = |vectors: Vectors| {
                let mut planes = [vec![0i16; n], vec![0i16; n], vec![0i16; n]];
                let [x, y, z] = &mut planes;
                BandRun { solver: &solver, start: 0, out: [&mut x[..], &mut y[..], &mut z[..]] }.run(vectors);
                planes
            };
            let portable = solve(Vectors::BASELINE);
            let units = [Vectors::detected(), Vectors::detected().without_avx512()];
            for vector in units.map(solve) {
                let mut off = 0;
                for i in 0..n {
                    let (a, b) = ([0, 1, 2].map(|c| vector[c][i]), [0, 1, 2].map(|c| portable[c][i]));
                    if a.iter().zip(&b).any(|(a, b)| (i32::from(*a) - i32::from(*b)).abs() > 1) {
                        off += 1;
                        let angle = angle_deg(a.map(f64::from), b.map(f64::from));
                        // Where two circle maxima tie, the last bits decide between them (the
                        // reciprocal estimate's bits differ between processor makers, too).
                        let tie = any_channel_ties(&map, i);
                        assert!(angle < 0.5 || tie, "{layout:?} pixel {i}: {a:?} against {b:?}, {angle}°");
                    }
                }
                assert!(off * 1000 <= n, "{layout:?}: {off} pixels differ by more than a unit");
            }
        }
    }

    #[test]
    fn fast_rounding_is_round_to_nearest() {
        let mut rng = crate::synthetic::SeededRng::new(3);
        let mut values: Vec<f32> = (0..100_000).map(|_| rng.unit() * 2.0 - 1.0).collect();
        // Exact halves of a step, and their neighbours.
        for k in -32767..=32767 {
            let half = (k as f32 + 0.5) / NORMAL_ONE;
            values.extend([half, half.next_up(), half.next_down()]);
        }
        values.extend([0.0, -0.0, 1.0, -1.0, 1.5, -7.0, f32::INFINITY, f32::NEG_INFINITY]);
        assert_eq!(quantise_fast([f32::NAN; 3]), [0; 3]);
        for v in values {
            let want = (v.clamp(-1.0, 1.0) * NORMAL_ONE).round_ties_even() as i16;
            assert_eq!(quantise_fast([v; 3]), [want; 3], "{v}");
            // Never more than a unit from the reference's rounding.
            let reference = quantise([f64::from(v); 3]);
            assert!((i32::from(quantise_fast([v; 3])[0]) - i32::from(reference[0])).abs() <= 1, "{v}");
        }
    }

    /// Speed of the fast solver on one thread (run with `--release --ignored --nocapture`;
    /// `ptm bench` and the criterion bench are the measurements of record).
    #[test]
    #[ignore]
    fn fast_solver_speed() {
        for (basis, layout) in [
            (Basis::Ptm, crate::Layout::Lrgb),
            (Basis::Ptm, crate::Layout::Rgb),
            (Basis::Hsh { order: 3 }, crate::Layout::Lrgb),
        ] {
            let map = crate::synthetic::noise(2048, 2048, basis, layout, 7).unwrap();
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
            // Processor time of the process (Linux), which a loaded machine distorts less than
            // the wall clock; in clock ticks of 10 ms.
            let cpu = || {
                let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
                let fields: Vec<f64> =
                    stat.rsplit(')').next().unwrap_or("").split(' ').filter_map(|f| f.parse().ok()).collect();
                fields.get(10).copied().unwrap_or(0.0) / 100.0
            };
            let mut best = f64::MAX;
            let c = cpu();
            for _ in 0..5 {
                let t = std::time::Instant::now();
                pool.install(|| std::hint::black_box(NormalMap::compute(&map)));
                best = best.min(t.elapsed().as_secs_f64());
            }
            let mp = map.pixel_count() as f64 / 1e6;
            let fast_cpu = 5.0 * mp / (cpu() - c);
            let c = cpu();
            pool.install(|| std::hint::black_box(NormalMap::compute_reference(&map)));
            let reference_cpu = mp / (cpu() - c);
            println!(
                "{basis:?} {layout:?}: {:.1} Mpixel/s wall, {fast_cpu:.1} per processor second, {:.1}× the reference",
                mp / best,
                fast_cpu / reference_cpu
            );
        }
    }
}
