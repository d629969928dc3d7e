//! The per-pixel least squares, a block of pixels of one row at a time.
//!
//! For every photograph k the block's RGB bytes are widened to f32 once and added, times
//! column k of A⁺, into 3 · terms accumulators per pixel: a_c = A⁺·o_c for each colour channel c
//! (the RGB fit). The loops run over the pixels of the block, so they vectorise; the block's
//! accumulators (3 · 16 · 64 floats at most) stay in L1. With AVX-512 and up to 9 terms, the
//! accumulators of 16 pixels stay in registers through 8 photographs at a time instead
//! ([`Fitter::add_photos_in_registers`]); with FMA, every product is fused into its sum.
//!
//! LRGB is derived from the same sums, in the way of HP's fitter (see `docs/fitting.md`): the
//! luminance function is the fit of Y = 0.299 R + 0.587 G + 0.114 B (Rec. 601), normalised per
//! pixel so that it is 255 at the brightest photograph, and the colour is the least-squares colour
//! for that luminance, rgb_c = 255 · Σ_k o_kc L_k / Σ_k L_k². Both sums come from a_c without a
//! second look at the photographs: Σ_k o_kc L_k = ℓᵀ(AᵀA)a_c and Σ_k L_k² = ℓᵀ(AᵀA)ℓ.

//!
//! With sample rejection ([`crate::Rejection`]), a pixel whose photographs include shadowed or
//! saturated samples is refitted on the others exactly, without a second look at the kept ones:
//! the full fit x = G⁻¹Aᵀo (G = AᵀA) gives Aᵀo = G x, so the fit on the kept set S is
//! x_S = G_S⁻¹ (G x − Σ_{k∉S} a_k o_k) with G_S = G − Σ_{k∉S} a_k a_kᵀ, one small Cholesky
//! solve per affected pixel. LRGB then splits with G_S in place of G.

use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};

use ptm_core::{Layout, MAX_TERMS};

use crate::{Design, Rejection};
use ptm_core::simd::{Loops, Vectors, madd, vectorised};

/// Pixels per block: a multiple of every vector width, small enough for L1.
pub(crate) const BLOCK: usize = 64;

/// Photographs added per sweep: four quarter the loads and stores of the accumulators.
const SWEEP: usize = 4;

/// Rec. 601 luma weights, the luminance that LRGB fits.
pub const LUMA: [f32; 3] = [0.299, 0.587, 0.114];

/// The fitted functions of up to [`BLOCK`] pixels of one row.
pub(crate) struct Block {
    /// Pixels in use.
    pub len: usize,
    /// Coefficient set s, term j, pixel x at `coef[s * terms + j][x]`: three sets (R, G, B) for
    /// RGB, one (the luminance ℓ) for LRGB. Values on the 0..255 intensity scale.
    pub coef: [[f32; BLOCK]; 3 * MAX_TERMS],
    /// LRGB only: the colour of each pixel, 0..=255.
    pub colour: [[f32; BLOCK]; 3],
    /// LRGB only: the brightest luminance observed at each pixel.
    brightest: [f32; BLOCK],
    /// With rejection: whether pixel x was refitted on a subset, and that subset's G_S
    /// (terms × terms from x · MAX_TERMS²).
    refitted: [bool; BLOCK],
    subset_gram: Vec<f32>,
    /// The widened bytes of the photographs of one sweep or group, kept here so that a sweep
    /// does not zero them anew ([`widen`] writes every value).
    values: [[[f32; BLOCK]; 3]; GROUP],
}

impl Block {
    pub(crate) fn new() -> Box<Self> {
        Box::new(Self {
            len: 0,
            coef: [[0.0; BLOCK]; 3 * MAX_TERMS],
            colour: [[0.0; BLOCK]; 3],
            brightest: [0.0; BLOCK],
            refitted: [false; BLOCK],
            // Made on the first refit: 64 KB a block that a fit without rejection never touches.
            subset_gram: Vec::new(),
            values: [[[0.0; BLOCK]; 3]; GROUP],
        })
    }
}

/// The photographs in the fit and how to fit them.
pub(crate) struct Fitter<'a> {
    pub design: &'a Design,
    pub layout: Layout,
    /// Interleaved RGB bytes of each fitted photograph, in the design's light order.
    pub photos: Vec<&'a [u8]>,
    /// Shadowed and saturated samples left out per pixel, with the basis weights of each
    /// fitted light (row k of A).
    pub rejection: Option<(Rejection, Vec<[f32; MAX_TERMS]>)>,
    /// Counts of the rejection: samples left out, pixels refitted, pixels kept on every sample
    /// because too few lights were left.
    pub rejected: [AtomicU64; 3],
}

impl<'a> Fitter<'a> {
    /// A fitter of `photos` (in the design's light order) with `rejection` and the fitted lights.
    pub(crate) fn new(
        design: &'a Design,
        layout: Layout,
        photos: Vec<&'a [u8]>,
        rejection: Option<(Rejection, &[ptm_core::Light])>,
    ) -> Self {
        let rejection = rejection.map(|(r, lights)| {
            let rows = lights
                .iter()
                .map(|&l| {
                    let mut row = [0.0; MAX_TERMS];
                    let w = design.basis().weights(l);
                    row[..design.terms()].copy_from_slice(&w.as_slice()[..design.terms()]);
                    row
                })
                .collect();
            (r, rows)
        });
        Self { design, layout, photos, rejection, rejected: Default::default() }
    }

    /// (samples left out, pixels refitted, pixels with too few lights left) so far.
    pub(crate) fn rejected(&self) -> [u64; 3] {
        self.rejected.each_ref().map(|c| c.load(Ordering::Relaxed))
    }
}

/// A run of blocks' fit, run in the best vector context.
struct FitBlocks<'f, 'a, 'b> {
    fitter: &'f Fitter<'a>,
    start: usize,
    len: usize,
    blocks: &'b mut [Box<Block>],
}

impl Loops for FitBlocks<'_, '_, '_> {
    type Output = ();

    #[inline(always)]
    fn run(self, vectors: Vectors) {
        self.fitter.fit_blocks_here(self.start, self.len, self.blocks, vectors);
    }
}

/// Blocks fitted together: each photograph's bytes of the span are read as one run of
/// `SPAN · BLOCK` pixels, a few photographs at a time, rather than one block of every
/// photograph at a time, which keeps the streams the processor's prefetcher has to follow
/// few and long. The span's accumulators (about 16 KB a block) stay in L2.
pub(crate) const SPAN: usize = 8;

impl Block {
    /// The blocks of one span ([`SPAN`]).
    pub(crate) fn span() -> Vec<Box<Self>> {
        (0..SPAN).map(|_| Self::new()).collect()
    }
}

impl Fitter<'_> {
    /// Fits `len` pixels starting at pixel index `start` (all in one row, at most
    /// `blocks.len() · BLOCK`) into consecutive blocks.
    pub(crate) fn fit_blocks(&self, start: usize, len: usize, blocks: &mut [Box<Block>]) {
        vectorised(FitBlocks { fitter: self, start, len, blocks });
    }

    /// [`Fitter::fit_blocks`] in the caller's vector context.
    #[inline(always)]
    fn fit_blocks_here(&self, start: usize, len: usize, blocks: &mut [Box<Block>], vectors: Vectors) {
        debug_assert!(len <= blocks.len() * BLOCK);
        let blocks = &mut blocks[..len.div_ceil(BLOCK)];
        for (b, block) in blocks.iter_mut().enumerate() {
            block.len = BLOCK.min(len - b * BLOCK);
            block.brightest.fill(0.0);
        }
        if !self.add_photos_in_registers(start, blocks, vectors) {
            if vectors.fused() {
                self.add_photos::<true>(start, len, blocks, vectors);
            } else {
                self.add_photos::<false>(start, len, blocks, vectors);
            }
        }
        self.finish_blocks(start, blocks);
    }

    /// The blocks' fits from their sums: the rejected samples' refits, then for LRGB the split
    /// into luminance and colour.
    #[inline(always)]
    fn finish_blocks(&self, start: usize, blocks: &mut [Box<Block>]) {
        let lrgb = self.layout == Layout::Lrgb;
        for (b, block) in blocks.iter_mut().enumerate() {
            block.refitted = [false; BLOCK];
            if let Some((rejection, rows)) = &self.rejection {
                self.refit_without_rejected(rejection, rows, start + b * BLOCK, block);
            }
            if lrgb {
                self.split_luminance(block);
            }
        }
    }

    /// Adds every photograph's bytes of pixels `start..start + len` into the blocks'
    /// accumulators (zeroed here), [`SWEEP`] photographs at a time, with fused multiply-adds
    /// when `FMA`.
    #[inline(always)]
    fn add_photos<const FMA: bool>(&self, start: usize, len: usize, blocks: &mut [Box<Block>], vectors: Vectors) {
        let terms = self.design.terms();
        for block in blocks.iter_mut() {
            for a in &mut block.coef[..3 * terms] {
                a.fill(0.0);
            }
        }
        let mut groups = self.photos.chunks_exact(SWEEP);
        let mut k = 0;
        prefetch(vectors, &self.photos, start * 3..(start + len) * 3, SWEEP);
        for group in &mut groups {
            prefetch(vectors, &self.photos[(k + SWEEP).min(self.photos.len())..], start * 3..(start + len) * 3, SWEEP);
            for (b, block) in blocks.iter_mut().enumerate() {
                self.sweep::<SWEEP, FMA>(group, k, start + b * BLOCK, block);
            }
            k += SWEEP;
        }
        for photo in groups.remainder() {
            for (b, block) in blocks.iter_mut().enumerate() {
                self.sweep::<1, FMA>(std::slice::from_ref(photo), k, start + b * BLOCK, block);
            }
            k += 1;
        }
    }

    /// [`Fitter::add_photos`] with the sums in registers: each block's photographs are widened
    /// [`GROUP`] at a time (into the block's `values`, as [`Fitter::sweep`] does), then every
    /// [`LANES`] pixels' 3 · `T` sums (which AVX-512's 32 registers hold for up to 9 terms) are
    /// loaded once, take the group's photographs one fused multiply-add each, and are stored
    /// once, instead of a load and a store per sum and [`SWEEP`] photographs. The same sums in
    /// the same order as [`Fitter::add_photos`] with FMA, so the same bits.
    ///
    /// Returns whether it did: only in the AVX-512 context and for 4, 6 and 9 terms (HSH order
    /// 4's 48 sums would not fit in the registers).
    #[inline(always)]
    fn add_photos_in_registers(&self, start: usize, blocks: &mut [Box<Block>], vectors: Vectors) -> bool {
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = vectors.avx512() {
            match self.design.terms() {
                4 => self.sums_in_registers::<4>(simd, start, blocks, vectors),
                6 => self.sums_in_registers::<6>(simd, start, blocks, vectors),
                9 => self.sums_in_registers::<9>(simd, start, blocks, vectors),
                _ => return false,
            }
            return true;
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (start, blocks, vectors);
        false
    }

    /// [`Fitter::add_photos_in_registers`] for `T` terms.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn sums_in_registers<const T: usize>(
        &self,
        simd: pulp::x86::V4,
        start: usize,
        blocks: &mut [Box<Block>],
        vectors: Vectors,
    ) {
        use pulp::f32x16;
        let columns = self.design.columns_of::<T>();
        let pixels = self.photos.first().map_or(0, |p| p.len() / 3);
        // The bytes of `photos` from pixel `from` for a block.
        let ahead = |photos: &[&[u8]], from: usize| {
            let to = (from + BLOCK).min(pixels);
            if from < to {
                prefetch(vectors, photos, from * 3..to * 3, photos.len());
            }
        };
        for b in 0..AHEAD {
            ahead(&self.photos, start + b * BLOCK);
        }
        let mut first = start;
        for block in blocks.iter_mut() {
            for (g, (photos, factors)) in self.photos.chunks(GROUP).zip(columns.chunks(GROUP)).enumerate() {
                // The group's bytes AHEAD blocks on, spread over the groups so that the
                // requests do not queue up at once.
                ahead(photos, first + AHEAD * BLOCK);
                self.widen_photos(photos, first, block);
                let values = &block.values;
                for x in 0..BLOCK / LANES {
                    let mut sums = [[simd.splat_f32x16(0.0); T]; 3];
                    if g > 0 {
                        for (c, sums) in sums.iter_mut().enumerate() {
                            for (j, sum) in sums.iter_mut().enumerate() {
                                *sum = pulp::cast(block.coef[c * T + j].as_chunks::<LANES>().0[x]);
                            }
                        }
                    }
                    for (v, factors) in values.iter().zip(factors) {
                        for (sums, plane) in sums.iter_mut().zip(v) {
                            let v: f32x16 = pulp::cast(plane.as_chunks::<LANES>().0[x]);
                            for (sum, &factor) in sums.iter_mut().zip(factors) {
                                *sum = simd.mul_add_f32x16(v, simd.splat_f32x16(factor), *sum);
                            }
                        }
                    }
                    for (c, sums) in sums.iter().enumerate() {
                        for (j, sum) in sums.iter().enumerate() {
                            block.coef[c * T + j].as_chunks_mut::<LANES>().0[x] = pulp::cast(*sum);
                        }
                    }
                }
            }
            first += block.len;
        }
    }

    /// Widens `photos`' bytes of the block's pixels from `start` into its `values` (and for LRGB
    /// takes each pixel's brightest luminance so far).
    #[inline(always)]
    fn widen_photos(&self, photos: &[&[u8]], start: usize, block: &mut Block) {
        let len = block.len;
        for (v, photo) in block.values.iter_mut().zip(photos) {
            widen(&photo[start * 3..(start + len) * 3], v);
            if self.layout == Layout::Lrgb {
                track_brightest(v, &mut block.brightest);
            }
        }
    }

    /// Refits the pixels of the block that have rejected samples on their kept samples (see the
    /// module notes).
    fn refit_without_rejected(
        &self,
        rejection: &Rejection,
        rows: &[[f32; MAX_TERMS]],
        start: usize,
        block: &mut Block,
    ) {
        let terms = self.design.terms();
        let gram = self.design.gram();
        let needed = terms + 2;
        let mut rejected = Vec::with_capacity(self.photos.len());
        let (mut samples, mut refitted, mut too_few) = (0, 0, 0);
        for x in 0..block.len {
            rejected.clear();
            let mut brightest = 0.0f32;
            for (k, photo) in self.photos.iter().enumerate() {
                let p = &photo[(start + x) * 3..(start + x) * 3 + 3];
                let y = LUMA[0] * f32::from(p[0]) + LUMA[1] * f32::from(p[1]) + LUMA[2] * f32::from(p[2]);
                if y < f32::from(rejection.dark) || y > f32::from(rejection.bright) {
                    rejected.push(k);
                } else {
                    brightest = brightest.max(y);
                }
            }
            if rejected.is_empty() {
                continue;
            }
            if self.photos.len() - rejected.len() < needed {
                too_few += 1;
                continue;
            }
            if block.subset_gram.is_empty() {
                block.subset_gram = vec![0.0; BLOCK * MAX_TERMS * MAX_TERMS];
            }
            let g = &mut block.subset_gram[x * MAX_TERMS * MAX_TERMS..(x + 1) * MAX_TERMS * MAX_TERMS];
            g[..terms * terms].copy_from_slice(&gram[..terms * terms]);
            // Right-hand sides G x_c − Σ a_k o_kc, in f64: the subtraction cancels.
            let mut rhs = [[0.0f64; MAX_TERMS]; 3];
            for (c, r) in rhs.iter_mut().enumerate() {
                for (i, v) in r[..terms].iter_mut().enumerate() {
                    *v = (0..terms)
                        .map(|j| f64::from(gram[i * terms + j]) * f64::from(block.coef[c * terms + j][x]))
                        .sum();
                }
            }
            for &k in &rejected {
                let a = &rows[k];
                let p = &self.photos[k][(start + x) * 3..(start + x) * 3 + 3];
                for i in 0..terms {
                    for j in 0..terms {
                        g[i * terms + j] -= a[i] * a[j];
                    }
                    for (c, r) in rhs.iter_mut().enumerate() {
                        r[i] -= f64::from(a[i]) * f64::from(p[c]);
                    }
                }
            }
            let Some(factor) = cholesky(&g[..terms * terms], terms) else {
                too_few += 1;
                continue;
            };
            for (c, r) in rhs.iter().enumerate() {
                let solved = cholesky_solve(&factor, terms, r);
                for (j, v) in solved[..terms].iter().enumerate() {
                    block.coef[c * terms + j][x] = *v as f32;
                }
            }
            block.brightest[x] = brightest;
            block.refitted[x] = true;
            samples += rejected.len() as u64;
            refitted += 1;
        }
        for (counter, n) in self.rejected.iter().zip([samples, refitted, too_few]) {
            counter.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Adds photographs `first..first + G` (bytes in `photos`) into the block's accumulators.
    #[inline(always)]
    // Indices keep the three nested loops (channel, term, photograph) readable and unrolled.
    #[allow(clippy::needless_range_loop)]
    fn sweep<const G: usize, const FMA: bool>(&self, photos: &[&[u8]], first: usize, start: usize, block: &mut Block) {
        let terms = self.design.terms();
        self.widen_photos(photos, start, block);
        let values = &block.values;
        let columns: [&[f32]; G] = std::array::from_fn(|g| self.design.column(first + g));
        for c in 0..3 {
            for j in 0..terms {
                let factors: [f32; G] = std::array::from_fn(|g| columns[g][j]);
                for (x, a) in block.coef[c * terms + j].iter_mut().enumerate() {
                    let mut sum = *a;
                    for g in 0..G {
                        sum = madd::<FMA>(values[g][c][x], factors[g], sum);
                    }
                    *a = sum;
                }
            }
        }
    }

    /// Turns the three channel fits into HP's normalised luminance and least-squares colour: the
    /// runs of pixels fitted on every sample together with the design's G (their loops run over
    /// the pixels and vectorise), each refitted pixel alone with its own G_S.
    #[inline(always)]
    fn split_luminance(&self, block: &mut Block) {
        let terms = self.design.terms();
        let mut x = 0;
        while x < block.len {
            if block.refitted[x] {
                // A copy: the split writes into the block that holds G_S.
                let (at, n) = (x * MAX_TERMS * MAX_TERMS, terms * terms);
                let mut gram = [0.0f32; MAX_TERMS * MAX_TERMS];
                gram[..n].copy_from_slice(&block.subset_gram[at..at + n]);
                self.split_pixels(block, x..x + 1, &gram[..n]);
                x += 1;
            } else {
                let end = (x..block.len).find(|&e| block.refitted[e]).unwrap_or(block.len);
                self.split_pixels(block, x..end, self.design.gram());
                x = end;
            }
        }
    }

    /// [`Fitter::split_luminance`] of pixels `pixels` of the block with the Gram matrix `gram`
    /// (terms × terms, row-major).
    ///
    /// Every loop runs across the block's pixels, with the sums over terms and channels outside
    /// them (each pixel's sum still taken in term order), so that they vectorise.
    #[inline(always)]
    fn split_pixels(&self, block: &mut Block, pixels: Range<usize>, gram: &[f32]) {
        let terms = self.design.terms();
        let p = pixels;
        let brightest = &block.brightest[p.clone()];
        let mut lum = [[0.0f32; BLOCK]; MAX_TERMS];
        for (j, l) in lum[..terms].iter_mut().enumerate() {
            let l = &mut l[p.clone()];
            l.fill(-0.0);
            for (c, weight) in LUMA.iter().enumerate() {
                for (l, a) in l.iter_mut().zip(&block.coef[c * terms + j][p.clone()]) {
                    *l += weight * a;
                }
            }
            for (l, b) in l.iter_mut().zip(brightest) {
                *l *= 255.0 / b;
            }
        }
        let mut gram_lum = [[0.0f32; BLOCK]; MAX_TERMS];
        for (i, g) in gram_lum[..terms].iter_mut().enumerate() {
            let g = &mut g[p.clone()];
            g.fill(-0.0);
            for (j, l) in lum[..terms].iter().enumerate() {
                let factor = gram[i * terms + j];
                for (g, l) in g.iter_mut().zip(&l[p.clone()]) {
                    *g += factor * l;
                }
            }
        }
        let mut energy = [-0.0f32; BLOCK];
        let energy = &mut energy[p.clone()];
        for (l, g) in lum[..terms].iter().zip(&gram_lum[..terms]) {
            for ((e, l), g) in energy.iter_mut().zip(&l[p.clone()]).zip(&g[p.clone()]) {
                *e += l * g;
            }
        }
        let mut colour = [[-0.0f32; BLOCK]; 3];
        for (c, out) in colour.iter_mut().enumerate() {
            let along = &mut out[p.clone()];
            for (j, g) in gram_lum[..terms].iter().enumerate() {
                for ((a, v), g) in along.iter_mut().zip(&block.coef[c * terms + j][p.clone()]).zip(&g[p.clone()]) {
                    *a += v * g;
                }
            }
            for (a, &e) in along.iter_mut().zip(energy.iter()) {
                *a = if e > 1e-6 { (255.0 * *a / e).max(0.0) } else { 0.0 };
            }
        }
        // Below half a grey level every photograph is black there: no colour to recover, and
        // the luminance is zero (the other values of such a pixel are computed and dropped).
        // The colour must fit in a byte; moving the excess into the luminance keeps the
        // product, which is all a render sees.
        let mut peak = [0.0f32; BLOCK];
        let peak = &mut peak[p.clone()];
        for (x, m) in peak.iter_mut().enumerate() {
            let x = p.start + x;
            *m = colour[0][x].max(colour[1][x]).max(colour[2][x]).max(0.0);
        }
        for (c, out) in colour.iter().enumerate() {
            let values = out[p.clone()].iter().zip(peak.iter()).zip(brightest);
            for (o, ((&v, &m), &b)) in block.colour[c][p.clone()].iter_mut().zip(values) {
                *o = if b < 0.5 {
                    0.0
                } else if m > 255.0 {
                    v * (255.0 / m)
                } else {
                    v
                };
            }
        }
        for (j, l) in lum[..terms].iter().enumerate() {
            let values = l[p.clone()].iter().zip(peak.iter()).zip(brightest);
            for (o, ((&v, &m), &b)) in block.coef[j][p.clone()].iter_mut().zip(values) {
                *o = if b < 0.5 {
                    0.0
                } else if m > 255.0 {
                    v * (m / 255.0)
                } else {
                    v
                };
            }
        }
    }
}

/// The lower Cholesky factor of a symmetric `n` × `n` matrix (row-major), or `None` when it is
/// not safely positive definite (a pivot below 1e-9 of the largest diagonal entry).
fn cholesky(m: &[f32], n: usize) -> Option<[f64; MAX_TERMS * MAX_TERMS]> {
    let mut l = [0.0f64; MAX_TERMS * MAX_TERMS];
    let scale = (0..n).map(|i| f64::from(m[i * n + i])).fold(0.0, f64::max);
    for i in 0..n {
        for j in 0..=i {
            let sum: f64 = f64::from(m[i * n + j]) - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
            if i == j {
                if sum <= 1e-9 * scale {
                    return None;
                }
                l[i * n + i] = sum.sqrt();
            } else {
                l[i * n + j] = sum / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// Solves L Lᵀ x = b for the factor of [`cholesky`].
fn cholesky_solve(l: &[f64; MAX_TERMS * MAX_TERMS], n: usize, b: &[f64; MAX_TERMS]) -> [f64; MAX_TERMS] {
    let mut y = [0.0f64; MAX_TERMS];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
    }
    let mut x = [0.0f64; MAX_TERMS];
    for i in (0..n).rev() {
        x[i] = (y[i] - (i + 1..n).map(|k| l[k * n + i] * x[k]).sum::<f64>()) / l[i * n + i];
    }
    x
}

/// Pixels summed together in registers by [`Fitter::add_photos_in_registers`]: one AVX-512
/// vector.
#[cfg(target_arch = "x86_64")]
const LANES: usize = 16;

/// How many blocks ahead [`Fitter::add_photos_in_registers`] asks for the photographs' bytes.
#[cfg(target_arch = "x86_64")]
const AHEAD: usize = 2;

/// Photographs widened together by [`Fitter::add_photos_in_registers`] between a load and a
/// store of the sums.
const GROUP: usize = 8;

/// Asks the processor to bring bytes `range` of the first `count` of `photos` into the cache.
#[inline(always)]
pub(crate) fn prefetch(vectors: Vectors, photos: &[&[u8]], range: Range<usize>, count: usize) {
    for photo in photos.iter().take(count) {
        vectors.prefetch(&photo[range.clone()]);
    }
}

/// Widens interleaved RGB bytes (at most [`BLOCK`] pixels) into three planes of floats; the
/// tail past the pixels is zero.
///
/// A whole block goes through a loop of constant length over an array of pixels, which LLVM
/// turns into byte shuffles and 8-lane conversions; the general loop, whose length it cannot
/// see, stays a byte at a time, so it only serves a row's last, partial block.
#[inline(always)]
pub(crate) fn widen(rgb: &[u8], out: &mut [[f32; BLOCK]; 3]) {
    let (pixels, _) = rgb.as_chunks::<3>();
    if let Ok(block) = <&[[u8; 3]; BLOCK]>::try_from(pixels) {
        widen_pixels(block, 0, out);
        return;
    }
    let len = pixels.len().min(BLOCK);
    for (x, p) in pixels[..len].iter().enumerate() {
        widen_pixels(std::array::from_ref(p), x, out);
    }
    for plane in out.iter_mut() {
        plane[len..].fill(0.0);
    }
}

/// Pixels `at..at + N` of [`widen`]'s planes from `N` interleaved pixels.
#[inline(always)]
fn widen_pixels<const N: usize>(pixels: &[[u8; 3]; N], at: usize, out: &mut [[f32; BLOCK]; 3]) {
    for (x, p) in pixels.iter().enumerate() {
        for (plane, &v) in out.iter_mut().zip(p) {
            plane[at + x] = f32::from(v);
        }
    }
}

#[inline(always)]
fn track_brightest(values: &[[f32; BLOCK]; 3], brightest: &mut [f32; BLOCK]) {
    for (x, b) in brightest.iter_mut().enumerate() {
        let y = LUMA[0] * values[0][x] + LUMA[1] * values[1][x] + LUMA[2] * values[2][x];
        *b = b.max(y);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both ways of summing, in one vector context: `sweeps` through [`Fitter::add_photos`],
    /// else in registers where the context has AVX-512 (`None` when it has not).
    struct Sums<'f, 'a> {
        fitter: &'f Fitter<'a>,
        start: usize,
        len: usize,
        sweeps: bool,
    }

    impl Loops for Sums<'_, '_> {
        type Output = Option<Vec<Box<Block>>>;

        #[inline(always)]
        fn run(self, vectors: Vectors) -> Self::Output {
            let Self { fitter, start, len, sweeps } = self;
            let mut blocks = Block::span();
            let blocks_used = len.div_ceil(BLOCK);
            for (b, block) in blocks[..blocks_used].iter_mut().enumerate() {
                block.len = BLOCK.min(len - b * BLOCK);
            }
            let used = &mut blocks[..blocks_used];
            if sweeps {
                fitter.add_photos::<true>(start, len, used, vectors);
                return Some(blocks);
            }
            fitter.add_photos_in_registers(start, used, vectors).then_some(blocks)
        }
    }

    /// The sums taken in registers are the sweeps' bits (the same fused additions in the same
    /// order) for every term count that takes them, LRGB's brightest luminance too, over whole
    /// and partial blocks, with a photograph count that leaves a partial group and sweep.
    #[test]
    fn sums_in_registers_are_the_sweeps_bits() {
        if !Vectors::detected().fused() {
            eprintln!("no FMA here: the sweeps add unfused, nothing to compare");
            return;
        }
        let (width, height, count) = (203usize, 3usize, 27usize);
        let mut rng = ptm_core::synthetic::SeededRng::new(11);
        let photos: Vec<Vec<u8>> = (0..count)
            .map(|_| {
                let mut p = vec![0u8; width * height * 3];
                rng.fill(&mut p);
                p
            })
            .collect();
        let lights = crate::synthetic::spread_lights(count, 0.2);
        for basis in [ptm_core::Basis::Hsh { order: 2 }, ptm_core::Basis::Ptm, ptm_core::Basis::Hsh { order: 3 }] {
            let design = Design::new(basis, &lights).expect("spread lights");
            for layout in [Layout::Lrgb, Layout::Rgb] {
                let fitter = Fitter::new(&design, layout, photos.iter().map(Vec::as_slice).collect(), None);
                for (start, len) in [(0, SPAN * BLOCK), (width, width), (2 * width + 150, 53)] {
                    let sweeps = vectorised(Sums { fitter: &fitter, start, len, sweeps: true }).expect("sweeps");
                    let Some(registers) = vectorised(Sums { fitter: &fitter, start, len, sweeps: false }) else {
                        eprintln!("no AVX-512 here: the sums are never taken in registers");
                        return;
                    };
                    for (b, (s, r)) in sweeps.iter().zip(&registers).enumerate().take(len.div_ceil(BLOCK)) {
                        for x in 0..s.len {
                            let what = format!("{basis:?} {layout:?} from {start}: block {b}, pixel {x}");
                            for (row, (sr, rr)) in s.coef.iter().zip(&r.coef).enumerate().take(3 * design.terms()) {
                                assert_eq!(sr[x].to_bits(), rr[x].to_bits(), "{what}, sum {row}");
                            }
                            if layout == Layout::Lrgb {
                                assert_eq!(s.brightest[x].to_bits(), r.brightest[x].to_bits(), "{what}, brightest");
                            }
                        }
                    }
                }
            }
        }
    }

    /// The whole-block loop and the byte-at-a-time loop (a row's last block) give the same
    /// planes, and the tail past the pixels is zero.
    #[test]
    fn widen_splits_every_block_length_alike() {
        let mut rng = ptm_core::synthetic::SeededRng::new(7);
        let mut rgb = vec![0u8; BLOCK * 3];
        rng.fill(&mut rgb);
        for len in [BLOCK, BLOCK - 1, 37, 1, 0] {
            let mut out = [[f32::NAN; BLOCK]; 3];
            widen(&rgb[..len * 3], &mut out);
            for (c, plane) in out.iter().enumerate() {
                for (x, &v) in plane.iter().enumerate() {
                    let expected = if x < len { f32::from(rgb[x * 3 + c]) } else { 0.0 };
                    assert_eq!(v.to_bits(), expected.to_bits(), "len {len}, channel {c}, pixel {x}");
                }
            }
        }
    }
}
