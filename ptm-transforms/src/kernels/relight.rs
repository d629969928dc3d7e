//! The one-pass relighting loops: the lighting sum of a span kept in a register and stored as
//! colour in the same loop, for every term count a PTM or HSH map has (1, 4, 6, 9, 16), on LRGB
//! (with a per-pixel value mixed in, [`PerPixel`]) and on RGB. Keeping the sum in a register instead
//! of a buffer between two loops is what brings directional relighting to the memory limit.

use ptm_core::for_term_count;
use ptm_core::simd::madd;

use super::span::CHUNK;
use super::sum::{pixels, rgba};

/// How a high-pass value d enters an LRGB span: colour · (L + `into_luminance` · d) / 255 +
/// `added` · d.
#[derive(Clone, Copy, Debug)]
pub struct DetailMix {
    /// How much of d is added to the luminance before the colour multiplies it.
    pub into_luminance: f32,
    /// How much of d is added to every channel afterwards.
    pub added: f32,
}

/// A per-pixel value that the one-pass LRGB relighting ([`super::Scratch::relight_lrgb`]) mixes in.
#[derive(Clone, Copy, Debug)]
pub enum PerPixel<'a> {
    /// Nothing: colour · L / 255.
    Nothing,
    /// A high-pass value d per pixel, mixed in as the [`DetailMix`] says.
    Detail(&'a [f32], DetailMix),
    /// A factor s per pixel: colour · L · s / 255.
    Shade(&'a [f32]),
}

// The loops below use fused multiply-adds when the span says so (`Span::fused`: where the
// processor has AVX2 and FMA, which is when `render_spans` runs them in its AVX2 context), so that
// `mul_add` is one instruction there (elsewhere it would be a library call per lane). One
// rounding instead of two per term: a pixel may differ from the unfused sum by a level where it
// falls on a rounding boundary (the precision tests allow one level against the float formula),
// and the LRGB loop takes 6 instructions fewer per 8 pixels.

/// What the LRGB loop does with the luminance L of pixel `i` (already divided by 255) and the
/// pixel's colour bytes. One type per [`PerPixel`] case, so that each compiled copy of the loop
/// holds one rule: the plain one makes no additions of 0 (x + 0.0 is not free in floating point).
trait LumMix: Copy {
    /// The values of pixels `start..start + n` only, so that indexing them in a block of `n`
    /// pixels needs no checks.
    fn window(self, start: usize, n: usize) -> Self;
    /// The pixel `i` of luminance `l` and colour `(r, g, b)`.
    fn pixel(self, i: usize, l: f32, r: f32, g: f32, b: f32) -> [u8; 4];
}

#[derive(Clone, Copy)]
struct Plain;

impl LumMix for Plain {
    #[inline(always)]
    fn window(self, _start: usize, _n: usize) -> Self {
        self
    }

    #[inline(always)]
    fn pixel(self, _i: usize, l: f32, r: f32, g: f32, b: f32) -> [u8; 4] {
        rgba(r * l, g * l, b * l)
    }
}

/// d per pixel, with [`DetailMix`]'s `into_luminance` already divided by 255.
#[derive(Clone, Copy)]
struct Detail<'a> {
    values: &'a [f32],
    into_luminance: f32,
    added: f32,
}

impl LumMix for Detail<'_> {
    #[inline(always)]
    fn window(self, start: usize, n: usize) -> Self {
        Self { values: &self.values[start..start + n], ..self }
    }

    #[inline(always)]
    fn pixel(self, i: usize, l: f32, r: f32, g: f32, b: f32) -> [u8; 4] {
        let d = self.values[i];
        let l = l + d * self.into_luminance;
        let extra = d * self.added;
        rgba(r * l + extra, g * l + extra, b * l + extra)
    }
}

#[derive(Clone, Copy)]
struct Shade<'a>(&'a [f32]);

impl LumMix for Shade<'_> {
    #[inline(always)]
    fn window(self, start: usize, n: usize) -> Self {
        Self(&self.0[start..start + n])
    }

    #[inline(always)]
    fn pixel(self, i: usize, l: f32, r: f32, g: f32, b: f32) -> [u8; 4] {
        let l = l * self.0[i];
        rgba(r * l, g * l, b * l)
    }
}

/// Relights an LRGB span in one pass: `colour_c · L / 255` with L = constant + Σ_k byte_k ·
/// factor_k over `planes` (one per term), with `per_pixel` mixed in, fused multiply-adds when
/// `fused`. `planes` has 1, 4, 6, 9 or 16 entries
/// ([`compiled_term_count`](ptm_core::simd::compiled_term_count)).
#[inline(always)]
pub fn relight_lrgb(
    (planes, factors, constant): (&[&[u8]], &[f32], f32),
    per_pixel: PerPixel,
    colour: [&[u8]; 3],
    fused: bool,
    out: &mut [u8],
) {
    let lum = (planes, factors, constant);
    match per_pixel {
        PerPixel::Nothing => {
            for_term_count!(planes.len(), lrgb_loop::<K, Plain>(lum, Plain, colour, fused, out))
        }
        PerPixel::Detail(values, mix) => {
            let mix = Detail { values, into_luminance: mix.into_luminance / 255.0, added: mix.added };
            for_term_count!(planes.len(), lrgb_loop::<K, Detail>(lum, mix, colour, fused, out))
        }
        PerPixel::Shade(values) => {
            for_term_count!(planes.len(), lrgb_loop::<K, Shade>(lum, Shade(values), colour, fused, out))
        }
    }
}

#[inline(always)]
fn lrgb_loop<const K: usize, M: LumMix>(
    lum: (&[&[u8]], &[f32], f32),
    mix: M,
    colour: [&[u8]; 3],
    fused: bool,
    out: &mut [u8],
) {
    if fused {
        lrgb_loop_with::<K, M, true>(lum, mix, colour, out)
    } else {
        lrgb_loop_with::<K, M, false>(lum, mix, colour, out)
    }
}

#[inline(always)]
fn lrgb_loop_with<const K: usize, M: LumMix, const FMA: bool>(
    (planes, factors, constant): (&[&[u8]], &[f32], f32),
    mix: M,
    colour: [&[u8]; 3],
    out: &mut [u8],
) {
    let n = out.len() / 4;
    let mut body = LrgbBody::<K, M, FMA> {
        planes: std::array::from_fn(|k| &planes[k][..n]),
        factors: std::array::from_fn(|k| factors[k] / 255.0),
        constant: constant / 255.0,
        mix,
        colour: colour.map(|c| &c[..n]),
    };
    in_blocks(&mut body, out);
}

/// The LRGB loop's inputs for one span, with the factors and constant already divided by 255.
struct LrgbBody<'a, const K: usize, M, const FMA: bool> {
    planes: [&'a [u8]; K],
    factors: [f32; K],
    constant: f32,
    mix: M,
    colour: [&'a [u8]; 3],
}

impl<const K: usize, M: LumMix, const FMA: bool> Block for LrgbBody<'_, K, M, FMA> {
    #[inline(always)]
    fn block<const N: usize>(&mut self, start: usize, out: &mut [[u8; 4]; N]) {
        // `from_fn` rather than `map`: `map` went through an outlined `try_map` per block.
        let planes: [&[u8; N]; K] = std::array::from_fn(|k| window(self.planes[k], start));
        let [r, g, b]: [&[u8; N]; 3] = std::array::from_fn(|c| window(self.colour[c], start));
        let mix = self.mix.window(start, N);
        for (i, px) in out.iter_mut().enumerate() {
            let mut l = self.constant;
            for (p, &f) in planes.iter().zip(&self.factors) {
                l = madd::<FMA>(f32::from(p[i]), f, l);
            }
            *px = mix.pixel(i, l, f32::from(r[i]), f32::from(g[i]), f32::from(b[i]));
        }
    }
}

/// Relights an RGB span in one pass: channel c is constant_c + Σ_k byte_{c,k} · factor_{c,k},
/// with `planes` channel-major (c · K + k, K = `planes.len() / 3` one of
/// [`compiled_term_count`](ptm_core::simd::compiled_term_count)'s), and the three sums go
/// straight to the pixel store, fused multiply-adds when `fused`.
///
/// `lit` holds the three channels' sums between the two loops of a block: the caller's rows, so
/// that no block zeroes a buffer of its own first (a 3 KB `memset` per span was 5 % of a frame of
/// a 512² RGB PTM under `perf`).
#[inline(always)]
pub fn relight_rgb(
    planes: &[&[u8]],
    folded: [(&[f32], f32); 3],
    fused: bool,
    lit: &mut [[f32; CHUNK]; 3],
    out: &mut [u8],
) {
    for_term_count!(planes.len() / 3, rgb_loop::<K>(planes, folded, fused, lit, out))
}

#[inline(always)]
fn rgb_loop<const K: usize>(
    planes: &[&[u8]],
    folded: [(&[f32], f32); 3],
    fused: bool,
    lit: &mut [[f32; CHUNK]; 3],
    out: &mut [u8],
) {
    if fused {
        rgb_loop_with::<K, true>(planes, folded, lit, out)
    } else {
        rgb_loop_with::<K, false>(planes, folded, lit, out)
    }
}

#[inline(always)]
fn rgb_loop_with<const K: usize, const FMA: bool>(
    planes: &[&[u8]],
    folded: [(&[f32], f32); 3],
    lit: &mut [[f32; CHUNK]; 3],
    out: &mut [u8],
) {
    let n = out.len() / 4;
    let mut body = RgbBody::<K, FMA> {
        planes: std::array::from_fn(|c| std::array::from_fn(|k| &planes[c * K + k][..n])),
        // `from_fn` rather than `map`, as in the LRGB loop: `map` went through an outlined
        // `try_map` per span.
        factors: std::array::from_fn(|c| std::array::from_fn(|k| folded[c].0[k])),
        constants: std::array::from_fn(|c| folded[c].1),
        lit,
    };
    in_blocks(&mut body, out);
}

/// The RGB loop's inputs for one span: per channel, its planes, factors and constant; and the
/// rows its sums go through.
struct RgbBody<'a, const K: usize, const FMA: bool> {
    planes: [[&'a [u8]; K]; 3],
    factors: [[f32; K]; 3],
    constants: [f32; 3],
    lit: &'a mut [[f32; CHUNK]; 3],
}

impl<const K: usize, const FMA: bool> Block for RgbBody<'_, K, FMA> {
    #[inline(always)]
    fn block<const N: usize>(&mut self, start: usize, out: &mut [[u8; 4]; N]) {
        // A channel at a time into a block of sums in L1, then one store loop: a channel's
        // planes and factors fit in registers (all three channels' did not, so every
        // multiply-add reloaded its factor and every few its plane's address).
        for (c, lit) in self.lit.iter_mut().enumerate() {
            let lit: &mut [f32; N] = window_mut(lit, 0);
            let planes: [&[u8; N]; K] = std::array::from_fn(|k| window(self.planes[c][k], start));
            let factors = self.factors[c];
            for (i, v) in lit.iter_mut().enumerate() {
                let mut acc = self.constants[c];
                for (p, &f) in planes.iter().zip(&factors) {
                    acc = madd::<FMA>(f32::from(p[i]), f, acc);
                }
                *v = acc;
            }
        }
        let [r, g, b]: [&[f32; N]; 3] = std::array::from_fn(|c| window(&self.lit[c], 0));
        for (i, px) in out.iter_mut().enumerate() {
            *px = rgba(r[i], g[i], b[i]);
        }
    }
}

/// A one-pass loop body over the pixels of a span, run a block of `N` pixels at a time
/// ([`in_blocks`]; the effects with loops of their own use it too, e.g. specular's store pass).
///
/// The loops are written for blocks of a length known at compile time, because over a run-time
/// length LLVM kept a bounds check of the array of plane slices in the loop and so always ran the
/// last 1–8 pixels of a span in a scalar copy of it (for 16–18 terms that tail cost 13 % of the
/// frame under `perf`); with `&[u8; N]` planes the vector loop covers the block and nothing is
/// left over.
pub(crate) trait Block {
    /// Writes pixels `start..start + N` of the span into `out`.
    fn block<const N: usize>(&mut self, start: usize, out: &mut [[u8; 4]; N]);
}

/// Pixels per block of a span shorter than [`CHUNK`] (the end of a row).
const BLOCK: usize = 32;

/// Runs `body` over the whole span `out`: one block when the span is a whole [`CHUNK`] (every span
/// but a row's last), else blocks of [`BLOCK`] with the last one moved back to end at the span's
/// end (it recomputes a few pixels, to the same values, rather than running a scalar tail), and
/// pixel by pixel only in spans shorter than a block.
#[inline(always)]
pub(crate) fn in_blocks<B: Block>(body: &mut B, out: &mut [u8]) {
    let out = pixels(out);
    let n = out.len();
    if let Ok(all) = <&mut [[u8; 4]; CHUNK]>::try_from(&mut *out) {
        body.block(0, all);
    } else if n < BLOCK {
        for (i, px) in out.iter_mut().enumerate() {
            body.block::<1>(i, std::array::from_mut(px));
        }
    } else {
        let mut start = 0;
        while start < n {
            let at = start.min(n - BLOCK);
            body.block::<BLOCK>(at, window_mut(out, at));
            start += BLOCK;
        }
    }
}

/// `N` values of `values` from `start`, as an array reference.
#[inline(always)]
pub(crate) fn window<T, const N: usize>(values: &[T], start: usize) -> &[T; N] {
    values[start..start + N].try_into().expect("a block lies inside its span")
}

#[inline(always)]
fn window_mut<T, const N: usize>(values: &mut [T], start: usize) -> &mut [T; N] {
    (&mut values[start..start + N]).try_into().expect("a block lies inside its span")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `count` planes of `n` random bytes.
    fn random_planes(rng: &mut ptm_core::synthetic::SeededRng, count: usize, n: usize) -> Vec<Vec<u8>> {
        (0..count)
            .map(|_| {
                let mut p = vec![0u8; n];
                rng.fill(&mut p);
                p
            })
            .collect()
    }

    /// Both LRGB and RGB loops of `K` terms, fused and not, over `n` pixels of random bytes.
    fn fused_and_unfused<const K: usize>(rng: &mut ptm_core::synthetic::SeededRng, n: usize) -> [[Vec<u8>; 2]; 2] {
        let planes = random_planes(rng, 3 * K, n);
        let slices: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
        // Sums that cover the byte range and beyond, of either sign.
        let factors: Vec<f32> = (0..3 * K).map(|_| (rng.unit() * 2.4 - 0.4) / K as f32).collect();
        let colour = [slices[0], slices[1], slices[2]];
        let lum = (&slices[..K], &factors[..K], 3.5f32);
        let folded = [0, 1, 2].map(|c| (&factors[c * K..(c + 1) * K], 3.5 - c as f32));
        let mut out = [[vec![0u8; n * 4], vec![0u8; n * 4]], [vec![0u8; n * 4], vec![0u8; n * 4]]];
        lrgb_loop_with::<K, Plain, true>(lum, Plain, colour, &mut out[0][0]);
        lrgb_loop_with::<K, Plain, false>(lum, Plain, colour, &mut out[0][1]);
        rgb_loop_with::<K, true>(&slices, folded, &mut [[0.0; CHUNK]; 3], &mut out[1][0]);
        rgb_loop_with::<K, false>(&slices, folded, &mut [[0.0; CHUNK]; 3], &mut out[1][1]);
        out
    }

    #[test]
    fn fused_loops_are_within_one_level_of_the_unfused_sums() {
        let mut rng = ptm_core::synthetic::SeededRng::new(11);
        let n = 20_000;
        let runs = [
            fused_and_unfused::<1>(&mut rng, n),
            fused_and_unfused::<4>(&mut rng, n),
            fused_and_unfused::<6>(&mut rng, n),
            fused_and_unfused::<9>(&mut rng, n),
            fused_and_unfused::<16>(&mut rng, n),
        ];
        let mut changed = 0;
        for [fused, unfused] in runs.iter().flatten() {
            for (a, b) in fused.iter().zip(unfused) {
                assert!(a.abs_diff(*b) <= 1, "{a} against {b}");
                changed += usize::from(a != b);
            }
        }
        // A fused sum rounds once instead of once a term: only values on a rounding boundary
        // move, so a few bytes in ten thousand.
        let bytes = runs.len() * 2 * n * 4;
        assert!(changed * 100 < bytes, "{changed} of {bytes} bytes changed");
        println!("{changed} of {bytes} bytes changed by a level");
    }

    /// The LRGB and RGB loops of `K` terms (fused and not) at span length `n` against the sum
    /// in double precision, rounded: within one level at every pixel, whichever of the block
    /// paths the length takes (a whole [`CHUNK`], blocks of [`BLOCK`] with the last moved back,
    /// or pixel by pixel).
    fn against_the_float_sum<const K: usize>(rng: &mut ptm_core::synthetic::SeededRng, n: usize) {
        let planes = random_planes(rng, 3 * K, n);
        let slices: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
        let factors: Vec<f32> = (0..3 * K).map(|_| (rng.unit() * 2.4 - 0.4) / K as f32).collect();
        let constants = [3.5f32, -20.0, 40.0];
        let sum = |c: usize, i: usize| {
            let terms = (0..K).map(|k| f64::from(planes[c * K + k][i]) * f64::from(factors[c * K + k]));
            f64::from(constants[c]) + terms.sum::<f64>()
        };
        let level = |v: f64| v.clamp(0.0, 255.0).round();
        let colour = [slices[0], slices[1], slices[2]];
        let lum = (&slices[..K], &factors[..K], constants[0]);
        let folded = [0, 1, 2].map(|c| (&factors[c * K..(c + 1) * K], constants[c]));
        for fused in [false, true] {
            let (mut lrgb, mut rgb) = (vec![0u8; n * 4], vec![0u8; n * 4]);
            if fused {
                lrgb_loop_with::<K, Plain, true>(lum, Plain, colour, &mut lrgb);
                rgb_loop_with::<K, true>(&slices, folded, &mut [[0.0; CHUNK]; 3], &mut rgb);
            } else {
                lrgb_loop_with::<K, Plain, false>(lum, Plain, colour, &mut lrgb);
                rgb_loop_with::<K, false>(&slices, folded, &mut [[0.0; CHUNK]; 3], &mut rgb);
            }
            for i in 0..n {
                let l = sum(0, i) / 255.0;
                let want_lrgb = [0, 1, 2].map(|c| level(f64::from(colour[c][i]) * l));
                let want_rgb = [0, 1, 2].map(|c| level(sum(c, i)));
                for c in 0..3 {
                    let (got_lrgb, got_rgb) = (f64::from(lrgb[i * 4 + c]), f64::from(rgb[i * 4 + c]));
                    assert!(
                        (got_lrgb - want_lrgb[c]).abs() <= 1.0,
                        "LRGB K {K} n {n} px {i}: {got_lrgb} vs {}",
                        want_lrgb[c]
                    );
                    assert!(
                        (got_rgb - want_rgb[c]).abs() <= 1.0,
                        "RGB K {K} n {n} px {i}: {got_rgb} vs {}",
                        want_rgb[c]
                    );
                }
                assert_eq!((lrgb[i * 4 + 3], rgb[i * 4 + 3]), (255, 255));
            }
        }
    }

    #[test]
    fn block_loops_are_within_one_level_of_the_float_sum_at_every_span_length() {
        let mut rng = ptm_core::synthetic::SeededRng::new(5);
        for n in [1, 7, BLOCK - 1, BLOCK, BLOCK + 1, 3 * BLOCK - 5, CHUNK - 1, CHUNK] {
            against_the_float_sum::<1>(&mut rng, n);
            against_the_float_sum::<4>(&mut rng, n);
            against_the_float_sum::<6>(&mut rng, n);
            against_the_float_sum::<9>(&mut rng, n);
            against_the_float_sum::<16>(&mut rng, n);
        }
    }
}
