//! The pixel loops that the effects share.
//!
//! Output rows are cut into spans of at most [`CHUNK`] pixels. Per span, each plane is read as
//! one contiguous slice (or gathered into a small stack buffer when the region is reduced), and
//! the loops run over whole slices of equal length, so that bounds checks vanish and the
//! compiler vectorises them. Nothing here allocates: a frame costs no heap traffic.
//!
//! [`render_spans`] runs an effect's [`SpanKernel`] in a context compiled for AVX2 when the
//! processor has it (through `pulp`'s safe run-time dispatch), so the same plain loops use
//! 8-lane vectors there and SSE2 elsewhere. The kernel is a struct with an `#[inline(always)]`
//! method rather than a closure: a closure called from both the AVX2 and the fallback path is
//! inlined into neither and would run as SSE2 code.

use std::ops::Range;

use ptm_core::{FoldedWeights, Layout, MAX_TERMS, ReflectanceMap};

use crate::Region;

/// Output pixels handled together: small enough that the per-span buffers stay in L1.
pub const CHUNK: usize = 256;

/// One run of output pixels inside one output row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    /// Row-major map index of the first pixel.
    pub start: usize,
    /// Map pixels between successive output pixels.
    pub step: usize,
    /// Output pixels (≤ [`CHUNK`]).
    pub len: usize,
    /// Map column of the first pixel.
    pub x: u32,
    /// Map row.
    pub y: u32,
}

impl Span {
    /// The span's values of `plane`: a slice of it at full resolution, else gathered into `buf`.
    #[inline(always)]
    pub fn read<'a, T: Copy>(&self, plane: &'a [T], buf: &'a mut [T; CHUNK]) -> &'a [T] {
        if self.step == 1 {
            &plane[self.start..self.start + self.len]
        } else {
            for (i, b) in buf[..self.len].iter_mut().enumerate() {
                *b = plane[self.start + i * self.step];
            }
            &buf[..self.len]
        }
    }
}

/// The per-span work of one frame of an effect.
pub trait SpanKernel {
    /// Renders one span into its RGBA8 bytes. Implementations mark this `#[inline(always)]`,
    /// so that it is compiled inside the vectorised context of [`render_spans`].
    fn span(&mut self, span: Span, out: &mut [u8]);
}

/// Runs `kernel` over every span of output rows `rows` of `region`, compiled for the best
/// vector unit the processor has (AVX2 on x86-64 when present, through `pulp`'s safe run-time
/// dispatch; SSE2 otherwise).
pub fn render_spans<K: SpanKernel>(map_width: u32, region: &Region, rows: Range<u32>, out: &mut [u8], kernel: K) {
    let run = Run { map_width, region, rows, out, kernel };
    #[cfg(target_arch = "x86_64")]
    pulp::Arch::new().dispatch(run);
    #[cfg(not(target_arch = "x86_64"))]
    run.go();
}

/// AVX2 with FMA, if the processor has them, detected once (detection tests a dozen features,
/// which would cost more than a span's work).
#[cfg(target_arch = "x86_64")]
fn v3() -> Option<pulp::x86::V3> {
    static V3: std::sync::OnceLock<Option<pulp::x86::V3>> = std::sync::OnceLock::new();
    *V3.get_or_init(pulp::x86::V3::try_new)
}

struct Run<'a, K> {
    map_width: u32,
    region: &'a Region,
    rows: Range<u32>,
    out: &'a mut [u8],
    kernel: K,
}

impl<K: SpanKernel> Run<'_, K> {
    #[inline(always)]
    fn go(mut self) {
        let region = self.region;
        let width = region.output_width() as usize;
        for (row_out, j) in self.out.chunks_exact_mut(width * 4).zip(self.rows.clone()) {
            let y = region.source_row(j);
            let row_start = y as usize * self.map_width as usize;
            for (c, px) in row_out.chunks_mut(CHUNK * 4).enumerate() {
                let x = region.source_column((c * CHUNK) as u32);
                let span = Span { start: row_start + x as usize, step: region.step as usize, len: px.len() / 4, x, y };
                self.kernel.span(span, px);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl<K: SpanKernel> pulp::WithSimd for Run<'_, K> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.go();
    }
}

/// `out[i] = constant + Σ_k factors[k] · planes[k][i]`; every plane holds `out.len()` values.
#[inline(always)]
pub fn weighted_sum<T: Copy + Into<f32>>(planes: &[&[T]], factors: &[f32], constant: f32, out: &mut [f32]) {
    let mut base = 0;
    // Up to six planes per pass: one pass covers a PTM, and the accumulator stays in registers.
    while base < planes.len() {
        let first = base == 0;
        let p = &planes[base..];
        let f = &factors[base..];
        base += match p.len() {
            1 => fused::<T, 1>(p, f, first, constant, out),
            2 => fused::<T, 2>(p, f, first, constant, out),
            3 => fused::<T, 3>(p, f, first, constant, out),
            4 => fused::<T, 4>(p, f, first, constant, out),
            5 => fused::<T, 5>(p, f, first, constant, out),
            _ => fused::<T, 6>(p, f, first, constant, out),
        };
    }
    if planes.is_empty() {
        out.fill(constant);
    }
}

#[inline(always)]
fn fused<T: Copy + Into<f32>, const K: usize>(
    planes: &[&[T]],
    factors: &[f32],
    first: bool,
    constant: f32,
    out: &mut [f32],
) -> usize {
    let n = out.len();
    let planes: [&[T]; K] = std::array::from_fn(|k| &planes[k][..n]);
    let factors: [f32; K] = std::array::from_fn(|k| factors[k]);
    if first {
        for (i, o) in out.iter_mut().enumerate() {
            let mut acc = constant;
            for k in 0..K {
                acc += planes[k][i].into() * factors[k];
            }
            *o = acc;
        }
    } else {
        for (i, o) in out.iter_mut().enumerate() {
            let mut acc = *o;
            for k in 0..K {
                acc += planes[k][i].into() * factors[k];
            }
            *o = acc;
        }
    }
    K
}

/// Rounds (to nearest, ties to even) and saturates a 0..255 intensity to a byte; NaN gives 0.
#[inline(always)]
pub fn to_byte(v: f32) -> u8 {
    // LLVM turns every saturating float-to-integer `as` into one scalar conversion per lane,
    // which cost more than the whole lighting sum. Clamped first (the comparisons also send NaN
    // to 0), the value plus 2^23 is a float whose unit in the last place is 1, so its low
    // mantissa byte is the rounded value: an add and a bit cast, both vector instructions.
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < 255.0 { v } else { 255.0 };
    (v + 8_388_608.0).to_bits() as u8
}

/// The output bytes as RGBA pixels. Loops that store one `[u8; 4]` per pixel through this
/// compile to whole-vector stores; packing into a word buffer and copying it out afterwards
/// measured 20 % slower on the directional light.
#[inline(always)]
pub fn pixels(out: &mut [u8]) -> &mut [[u8; 4]] {
    out.as_chunks_mut::<4>().0
}

/// One opaque RGBA pixel. Packed as a little-endian word first, so that the arithmetic loop
/// has no byte shuffles and vectorises.
#[inline(always)]
pub fn rgba(r: f32, g: f32, b: f32) -> [u8; 4] {
    (u32::from(to_byte(r)) | u32::from(to_byte(g)) << 8 | u32::from(to_byte(b)) << 16 | 0xff00_0000).to_le_bytes()
}

/// Writes RGBA pixels (alpha 255) from three channel slices of `out.len() / 4` values.
#[inline(always)]
pub fn store_rgb(out: &mut [u8], r: &[f32], g: &[f32], b: &[f32]) {
    let out = pixels(out);
    let n = out.len();
    let (r, g, b) = (&r[..n], &g[..n], &b[..n]);
    for (i, px) in out.iter_mut().enumerate() {
        *px = rgba(r[i], g[i], b[i]);
    }
}

/// Writes RGBA pixels `colour_c · value · scale`, the LRGB rule (colour bytes times a luminance).
#[inline(always)]
pub fn store_modulated(out: &mut [u8], value: &[f32], colour: [&[u8]; 3], scale: f32) {
    let out = pixels(out);
    let n = out.len();
    let v = &value[..n];
    let [r, g, b] = colour.map(|c| &c[..n]);
    for (i, px) in out.iter_mut().enumerate() {
        let l = v[i] * scale;
        *px = rgba(f32::from(r[i]) * l, f32::from(g[i]) * l, f32::from(b[i]) * l);
    }
}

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
    /// Quantises `planes` (one per term, `width × height` values each, rows top-down).
    pub fn quantise(planes: &[Vec<f32>], width: usize) -> Self {
        let terms = planes.len();
        let n = planes.first().map_or(0, Vec::len);
        let height = n.checked_div(width).unwrap_or(0);
        let mut pairs = vec![vec![[0i8; 2]; n]; terms.div_ceil(2)];
        let mut scale = vec![1.0f32; height * terms];
        for (k, values) in planes.iter().enumerate() {
            for (y, row) in values.chunks_exact(width.max(1)).enumerate() {
                let largest = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                let step = if largest > 0.0 { largest / 127.0 } else { 1.0 };
                scale[y * terms + k] = step;
                for (pair, &v) in pairs[k / 2][y * width..(y + 1) * width].iter_mut().zip(row) {
                    pair[k % 2] = (v / step).round().clamp(-127.0, 127.0) as i8;
                }
            }
        }
        Self { pairs, scale, terms }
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

/// One row's weights of [`PairedPlanes`], as integers.
#[derive(Clone, Copy, Debug)]
pub struct PairWeights {
    pairs: [[i16; 2]; MAX_PAIRS],
    len: usize,
    unit: f32,
}

/// `out[i] = unit · Σ_p (a_p · W_2p + b_p · W_2p+1)` over the span, for `P` pairs.
#[inline(always)]
fn paired_sum<const P: usize>(planes: &[&[[i8; 2]]], weights: &PairWeights, out: &mut [f32]) {
    let n = out.len();
    let planes: [&[[i8; 2]]; P] = std::array::from_fn(|p| &planes[p][..n]);
    let w: [[i16; 2]; P] = std::array::from_fn(|p| weights.pairs[p]);
    let unit = weights.unit;
    #[cfg(target_arch = "x86_64")]
    let done = match v3() {
        Some(simd) => paired_sum_avx2(simd, &planes, &w, unit, out),
        None => 0,
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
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
pub fn sum_pairs(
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
        1 => paired_sum::<1>(slices, &weights, out),
        2 => paired_sum::<2>(slices, &weights, out),
        3 => paired_sum::<3>(slices, &weights, out),
        4 => paired_sum::<4>(slices, &weights, out),
        5 => paired_sum::<5>(slices, &weights, out),
        6 => paired_sum::<6>(slices, &weights, out),
        7 => paired_sum::<7>(slices, &weights, out),
        _ => paired_sum::<8>(slices, &weights, out),
    }
}

/// How a high-pass value d enters an LRGB span: colour · (L + `into_luminance` · d) / 255 +
/// `added` · d.
#[derive(Clone, Copy, Debug)]
pub struct DetailMix {
    /// How much of d is added to the luminance before the colour multiplies it.
    pub into_luminance: f32,
    /// How much of d is added to every channel afterwards.
    pub added: f32,
}

/// A per-pixel value that the one-pass LRGB relighting ([`Scratch::relight_lrgb`]) mixes in.
#[derive(Clone, Copy, Debug)]
pub enum PerPixel<'a> {
    /// Nothing: colour · L / 255.
    Nothing,
    /// A high-pass value d per pixel, mixed in as the [`DetailMix`] says.
    Detail(&'a [f32], DetailMix),
    /// A factor s per pixel: colour · L · s / 255.
    Shade(&'a [f32]),
}

/// The `MODE`s of [`relight_lrgb`], one per [`PerPixel`] case.
const PLAIN: u8 = 0;
const DETAIL: u8 = 1;
const SHADE: u8 = 2;

/// Relighting of an LRGB span in one pass, for bases of `K` terms:
/// `colour_c · L / 255` with L = constant + Σ_k byte_k · factor_k, and with the per-pixel
/// `values` mixed in as `MODE` says ([`PerPixel`]). Keeping L in a register instead of a buffer
/// between loops is what brings the PTM case to the memory limit.
#[inline(always)]
fn relight_lrgb<const K: usize, const MODE: u8>(
    (planes, factors, constant): (&[&[u8]], &[f32], f32),
    (values, mix): (&[f32], DetailMix),
    colour: [&[u8]; 3],
    out: &mut [u8],
) {
    let n = out.len() / 4;
    let planes: [&[u8]; K] = std::array::from_fn(|k| &planes[k][..n]);
    let factors: [f32; K] = std::array::from_fn(|k| factors[k] / 255.0);
    let constant = constant / 255.0;
    let values = if MODE == PLAIN { &[][..] } else { &values[..n] };
    let (into_luminance, added) = (mix.into_luminance / 255.0, mix.added);
    let [r, g, b] = colour.map(|c| &c[..n]);
    for (i, px) in pixels(out)[..n].iter_mut().enumerate() {
        let mut l = constant;
        for k in 0..K {
            l += f32::from(planes[k][i]) * factors[k];
        }
        // `MODE` is a constant, so only one arm is compiled into each copy; the plain one makes
        // no additions of 0 (x + 0.0 is not free in floating point).
        *px = match MODE {
            DETAIL => {
                l += values[i] * into_luminance;
                let extra = values[i] * added;
                rgba(f32::from(r[i]) * l + extra, f32::from(g[i]) * l + extra, f32::from(b[i]) * l + extra)
            }
            SHADE => {
                l *= values[i];
                rgba(f32::from(r[i]) * l, f32::from(g[i]) * l, f32::from(b[i]) * l)
            }
            _ => rgba(f32::from(r[i]) * l, f32::from(g[i]) * l, f32::from(b[i]) * l),
        };
    }
}

/// Relighting of an RGB span in one pass, for bases of `K` terms: channel c is
/// constant_c + Σ_k byte_{c,k} · factor_{c,k}, with `planes` channel-major (c · K + k), and the
/// three sums go straight to the pixel store.
#[inline(always)]
fn relight_rgb<const K: usize>(planes: &[&[u8]], folded: [(&[f32], f32); 3], out: &mut [u8]) {
    let n = out.len() / 4;
    let planes: [[&[u8]; K]; 3] = std::array::from_fn(|c| std::array::from_fn(|k| &planes[c * K + k][..n]));
    let factors: [[f32; K]; 3] = folded.map(|(f, _)| std::array::from_fn(|k| f[k]));
    let constants = folded.map(|(_, c)| c);
    for (i, px) in pixels(out)[..n].iter_mut().enumerate() {
        let mut v = constants;
        for c in 0..3 {
            for k in 0..K {
                v[c] += f32::from(planes[c][k][i]) * factors[c][k];
            }
        }
        *px = rgba(v[0], v[1], v[2]);
    }
}

/// Per-span working memory: gather buffers and channel values, on the stack of the caller.
pub struct Scratch {
    /// Room for every plane of an RGB map of sixteen terms.
    gather: [[u8; CHUNK]; 3 * MAX_TERMS],
    colour: [[u8; CHUNK]; 3],
    /// One value row per coefficient channel (the lit intensities, 0..255 scale).
    pub lit: [[f32; CHUNK]; 3],
}

impl Default for Scratch {
    fn default() -> Self {
        Self { gather: [[0; CHUNK]; 3 * MAX_TERMS], colour: [[0; CHUNK]; 3], lit: [[0.0; CHUNK]; 3] }
    }
}

impl Scratch {
    /// The gather buffers of the coefficient planes, for kernels with their own one-pass loop.
    #[inline(always)]
    pub fn gather_mut(&mut self) -> &mut [[u8; CHUNK]; 3 * MAX_TERMS] {
        &mut self.gather
    }

    /// Evaluates every coefficient channel of `map` under `weights` over the span into
    /// `self.lit[channel][..span.len]`.
    #[inline(always)]
    pub fn light(&mut self, map: &ReflectanceMap, weights: &[FoldedWeights; 3], span: Span) {
        let terms = map.basis().term_count();
        for (ch, w) in weights.iter().enumerate().take(map.layout().coefficient_channels()) {
            let mut planes: [&[u8]; MAX_TERMS] = [&[]; MAX_TERMS];
            for ((p, buf), k) in planes.iter_mut().zip(self.gather.iter_mut()).zip(0..terms) {
                *p = span.read(map.plane(ch, k), buf);
            }
            weighted_sum(&planes[..terms], w.factors(), w.constant, &mut self.lit[ch][..span.len]);
        }
    }

    /// Relights the span under `weights` and writes it as colour: [`Self::light`] then
    /// [`Self::store_lit`], in one pass where the layout allows (LRGB and RGB with 1, 4, 6, 9
    /// or 16 terms: every PTM and HSH map).
    #[inline(always)]
    pub fn relight(&mut self, map: &ReflectanceMap, weights: &[FoldedWeights; 3], span: Span, out: &mut [u8]) {
        if !self.relight_lrgb(map, weights, PerPixel::Nothing, span, out) && !self.relight_rgb(map, weights, span, out)
        {
            self.light(map, weights, span);
            self.store_lit(map, span, out);
        }
    }

    /// The one-pass relighting of an RGB span, each channel under its own folded weights
    /// (`weights[c]`: the file's scale and bias may differ per channel); false (nothing written)
    /// for other layouts and term counts.
    #[inline(always)]
    pub fn relight_rgb(
        &mut self,
        map: &ReflectanceMap,
        weights: &[FoldedWeights; 3],
        span: Span,
        out: &mut [u8],
    ) -> bool {
        let terms = map.basis().term_count();
        if map.layout() != Layout::Rgb || !matches!(terms, 1 | 4 | 6 | 9 | 16) {
            return false;
        }
        let mut planes: [&[u8]; 3 * MAX_TERMS] = [&[]; 3 * MAX_TERMS];
        for (i, (p, buf)) in planes.iter_mut().zip(self.gather.iter_mut()).take(3 * terms).enumerate() {
            *p = span.read(map.plane(i / terms, i % terms), buf);
        }
        let planes = &planes[..3 * terms];
        let folded = weights.each_ref().map(|w| (w.factors(), w.constant));
        match terms {
            1 => relight_rgb::<1>(planes, folded, out),
            4 => relight_rgb::<4>(planes, folded, out),
            6 => relight_rgb::<6>(planes, folded, out),
            9 => relight_rgb::<9>(planes, folded, out),
            _ => relight_rgb::<16>(planes, folded, out),
        }
        true
    }

    /// The one-pass relighting of an LRGB span with 1, 4, 6, 9 or 16 terms, with `per_pixel` (values
    /// for each pixel of the span) mixed in; false (nothing written) for other maps, which take
    /// the general path.
    #[inline(always)]
    pub fn relight_lrgb(
        &mut self,
        map: &ReflectanceMap,
        weights: &[FoldedWeights; 3],
        per_pixel: PerPixel,
        span: Span,
        out: &mut [u8],
    ) -> bool {
        let terms = map.basis().term_count();
        if map.layout() != Layout::Lrgb || !matches!(terms, 1 | 4 | 6 | 9 | 16) {
            return false;
        }
        let Self { gather, colour, .. } = self;
        let mut planes: [&[u8]; MAX_TERMS] = [&[]; MAX_TERMS];
        for ((p, buf), k) in planes.iter_mut().zip(gather.iter_mut()).zip(0..terms) {
            *p = span.read(map.plane(0, k), buf);
        }
        let colour = Self::colour(colour, map, span);
        let planes = &planes[..terms];
        // Factors go in as slices: passing `&FoldedWeights` into the loops measured 15 % slower.
        let (factors, constant) = (weights[0].factors(), weights[0].constant);
        let lum = (planes, factors, constant);
        let no_mix = DetailMix { into_luminance: 0.0, added: 0.0 };
        match (terms, per_pixel) {
            (1, PerPixel::Nothing) => relight_lrgb::<1, PLAIN>(lum, (&[], no_mix), colour, out),
            (4, PerPixel::Nothing) => relight_lrgb::<4, PLAIN>(lum, (&[], no_mix), colour, out),
            (6, PerPixel::Nothing) => relight_lrgb::<6, PLAIN>(lum, (&[], no_mix), colour, out),
            (9, PerPixel::Nothing) => relight_lrgb::<9, PLAIN>(lum, (&[], no_mix), colour, out),
            (_, PerPixel::Nothing) => relight_lrgb::<16, PLAIN>(lum, (&[], no_mix), colour, out),
            (1, PerPixel::Detail(d, mix)) => relight_lrgb::<1, DETAIL>(lum, (d, mix), colour, out),
            (4, PerPixel::Detail(d, mix)) => relight_lrgb::<4, DETAIL>(lum, (d, mix), colour, out),
            (6, PerPixel::Detail(d, mix)) => relight_lrgb::<6, DETAIL>(lum, (d, mix), colour, out),
            (9, PerPixel::Detail(d, mix)) => relight_lrgb::<9, DETAIL>(lum, (d, mix), colour, out),
            (_, PerPixel::Detail(d, mix)) => relight_lrgb::<16, DETAIL>(lum, (d, mix), colour, out),
            (1, PerPixel::Shade(s)) => relight_lrgb::<1, SHADE>(lum, (s, no_mix), colour, out),
            (4, PerPixel::Shade(s)) => relight_lrgb::<4, SHADE>(lum, (s, no_mix), colour, out),
            (6, PerPixel::Shade(s)) => relight_lrgb::<6, SHADE>(lum, (s, no_mix), colour, out),
            (9, PerPixel::Shade(s)) => relight_lrgb::<9, SHADE>(lum, (s, no_mix), colour, out),
            (_, PerPixel::Shade(s)) => relight_lrgb::<16, SHADE>(lum, (s, no_mix), colour, out),
        }
        true
    }

    /// Evaluates the span's relit colour (0..255, not clamped) into `self.lit[0..3]`: LRGB
    /// colour × L / 255, RGB per channel, LUM grey.
    #[inline(always)]
    pub fn relit(&mut self, map: &ReflectanceMap, weights: &[FoldedWeights; 3], span: Span) {
        self.light(map, weights, span);
        let n = span.len;
        let [first, second, third] = &mut self.lit;
        let (first, second, third) = (&mut first[..n], &mut second[..n], &mut third[..n]);
        match map.layout() {
            Layout::Lrgb => {
                let [r, g, b] = Self::colour(&mut self.colour, map, span);
                for (i, ((l0, l1), l2)) in first.iter_mut().zip(second.iter_mut()).zip(third.iter_mut()).enumerate() {
                    let l = *l0 * (1.0 / 255.0);
                    (*l0, *l1, *l2) = (f32::from(r[i]) * l, f32::from(g[i]) * l, f32::from(b[i]) * l);
                }
            }
            Layout::Rgb => {}
            Layout::Lum => {
                second.copy_from_slice(first);
                third.copy_from_slice(first);
            }
        }
    }

    /// The span's colour bytes of an LRGB map (R, G, B).
    #[inline(always)]
    pub fn colour<'a>(colour: &'a mut [[u8; CHUNK]; 3], map: &'a ReflectanceMap, span: Span) -> [&'a [u8]; 3] {
        let albedo = map.albedo();
        let [r, g, b] = colour;
        [span.read(&albedo[0], r), span.read(&albedo[1], g), span.read(&albedo[2], b)]
    }

    /// Writes the lit values of the span (`self.lit`) as colour: LRGB colour × L / 255, RGB per
    /// channel, LUM grey.
    #[inline(always)]
    pub fn store_lit(&mut self, map: &ReflectanceMap, span: Span, out: &mut [u8]) {
        let n = span.len;
        match map.layout() {
            Layout::Lrgb => {
                let colour = Self::colour(&mut self.colour, map, span);
                store_modulated(out, &self.lit[0][..n], colour, 1.0 / 255.0);
            }
            Layout::Rgb => store_rgb(out, &self.lit[0][..n], &self.lit[1][..n], &self.lit[2][..n]),
            Layout::Lum => store_rgb(out, &self.lit[0][..n], &self.lit[0][..n], &self.lit[0][..n]),
        }
    }
}

/// The span's Q15 normals, as f32 in −1..1, into `out[0..3][..span.len]`.
#[inline(always)]
pub fn read_normals(planes: [&[i16]; 3], span: Span, gather: &mut [[i16; CHUNK]; 3], out: &mut [[f32; CHUNK]; 3]) {
    for ((plane, buf), o) in planes.into_iter().zip(gather.iter_mut()).zip(out.iter_mut()) {
        let s = span.read(plane, buf);
        for (o, &v) in o[..span.len].iter_mut().zip(s) {
            *o = f32::from(v) * (1.0 / ptm_core::NORMAL_ONE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_sum_matches_a_plain_dot_product_for_every_term_count() {
        let mut rng = ptm_core::synthetic::SeededRng::new(3);
        for terms in [1usize, 4, 6, 9, 16] {
            let planes: Vec<Vec<u8>> = (0..terms)
                .map(|_| {
                    let mut p = vec![0u8; 37];
                    rng.fill(&mut p);
                    p
                })
                .collect();
            let factors: Vec<f32> = (0..terms).map(|k| k as f32 * 0.25 - 1.0).collect();
            let slices: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
            let mut out = [0f32; 37];
            weighted_sum(&slices, &factors, 7.0, &mut out);
            for (i, o) in out.iter().enumerate() {
                let want: f32 = 7.0 + (0..terms).map(|k| f32::from(planes[k][i]) * factors[k]).sum::<f32>();
                assert!((o - want).abs() < 1e-3, "terms {terms} pixel {i}: {o} vs {want}");
            }
        }
    }

    #[test]
    fn spans_cover_reduced_regions() {
        let region = Region { x: 3, y: 2, width: 600, height: 5, step: 2 };
        let mut out = vec![0u8; region.output_len()];
        struct Record(Vec<Span>);
        impl SpanKernel for &mut Record {
            fn span(&mut self, span: Span, out: &mut [u8]) {
                assert_eq!(out.len(), span.len * 4);
                self.0.push(span);
            }
        }
        let mut record = Record(Vec::new());
        render_spans(1000, &region, 0..region.output_height(), &mut out, &mut record);
        let seen = record.0;
        assert_eq!(seen.len(), 3 * 2);
        assert_eq!(seen[0], Span { start: 2 * 1000 + 3, step: 2, len: CHUNK, x: 3, y: 2 });
        assert_eq!(seen[1].x, 3 + 2 * CHUNK as u32);
        assert_eq!(seen[1].len, 300 - CHUNK);
        assert_eq!(seen[2].y, 4);
    }

    #[test]
    fn bytes_round_and_saturate() {
        let values = [-3.0, 0.49, 0.51, 1.5, 2.5, 127.4, 254.6, 255.0, 900.0, f32::INFINITY, f32::NEG_INFINITY];
        // Ties go to the even neighbour (1.5 → 2, 2.5 → 2).
        assert_eq!(values.map(to_byte), [0, 0, 1, 2, 2, 127, 255, 255, 255, 255, 0]);
        assert_eq!(to_byte(f32::NAN), 0);
        // Every value in range rounds to the nearest byte.
        for i in 0..=25_500 {
            let v = i as f32 / 100.0;
            assert!((f32::from(to_byte(v)) - v).abs() <= 0.5, "{v}");
        }
    }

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
            let span = Span { start: y * width, step: 1, len: width, x: 0, y: y as u32 };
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
