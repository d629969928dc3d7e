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

use ptm_core::{ColorLayout, FoldedWeights, MAX_TERMS, ReflectanceMap};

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

/// Rounds and saturates a 0..255 intensity to a byte (NaN gives 0).
#[inline(always)]
pub fn to_byte(v: f32) -> u8 {
    // `as` saturates and maps NaN to 0.
    (v + 0.5) as u8
}

/// Writes packed RGBA words to the output bytes.
#[inline(always)]
fn store_words(out: &mut [u8], words: &[u32]) {
    for (px, w) in out.chunks_exact_mut(4).zip(words) {
        px.copy_from_slice(&w.to_le_bytes());
    }
}

/// One opaque RGBA pixel as a little-endian word.
#[inline(always)]
fn word(r: f32, g: f32, b: f32) -> u32 {
    u32::from(to_byte(r)) | u32::from(to_byte(g)) << 8 | u32::from(to_byte(b)) << 16 | 0xff00_0000
}

/// Writes RGBA pixels (alpha 255) from three channel slices of `out.len() / 4` values.
#[inline(always)]
pub fn store_rgb(out: &mut [u8], r: &[f32], g: &[f32], b: &[f32]) {
    let n = out.len() / 4;
    let (r, g, b) = (&r[..n], &g[..n], &b[..n]);
    let mut words = [0u32; CHUNK];
    // Packing into words first keeps the arithmetic loop free of byte shuffles, so it vectorises.
    for (i, w) in words[..n].iter_mut().enumerate() {
        *w = word(r[i], g[i], b[i]);
    }
    store_words(out, &words[..n]);
}

/// Writes RGBA pixels `colour_c · value · scale`, the LRGB rule (colour bytes times a luminance).
#[inline(always)]
pub fn store_modulated(out: &mut [u8], value: &[f32], colour: [&[u8]; 3], scale: f32) {
    let n = out.len() / 4;
    let v = &value[..n];
    let [r, g, b] = colour.map(|c| &c[..n]);
    let mut words = [0u32; CHUNK];
    for (i, w) in words[..n].iter_mut().enumerate() {
        let l = v[i] * scale;
        *w = word(f32::from(r[i]) * l, f32::from(g[i]) * l, f32::from(b[i]) * l);
    }
    store_words(out, &words[..n]);
}

/// Per-span working memory: gather buffers and channel values, on the stack of the caller.
pub struct Scratch {
    gather: [[u8; CHUNK]; MAX_TERMS],
    colour: [[u8; CHUNK]; 3],
    /// One value row per coefficient channel (the lit intensities, 0..255 scale).
    pub lit: [[f32; CHUNK]; 3],
}

impl Default for Scratch {
    fn default() -> Self {
        Self { gather: [[0; CHUNK]; MAX_TERMS], colour: [[0; CHUNK]; 3], lit: [[0.0; CHUNK]; 3] }
    }
}

impl Scratch {
    /// Evaluates every coefficient channel of `map` under `weights` over the span into
    /// `self.lit[channel][..span.len]`.
    #[inline(always)]
    pub fn light(&mut self, map: &ReflectanceMap, weights: &FoldedWeights, span: Span) {
        let terms = map.basis().term_count();
        for ch in 0..map.layout().coefficient_channels() {
            let mut planes: [&[u8]; MAX_TERMS] = [&[]; MAX_TERMS];
            for ((p, buf), k) in planes.iter_mut().zip(self.gather.iter_mut()).zip(0..terms) {
                *p = span.read(map.plane(ch, k), buf);
            }
            weighted_sum(&planes[..terms], weights.factors(), weights.constant, &mut self.lit[ch][..span.len]);
        }
    }

    /// Evaluates arbitrary planes (for example precomputed ones) under factors into `out`.
    #[inline(always)]
    pub fn sum_planes<T: Copy + Into<f32>>(
        span: Span,
        planes: &[Vec<T>],
        factors: &[f32],
        constant: f32,
        gather: &mut [[T; CHUNK]],
        out: &mut [f32],
    ) {
        let mut slices: [&[T]; MAX_TERMS] = [&[]; MAX_TERMS];
        let n = planes.len().min(MAX_TERMS);
        for ((s, buf), p) in slices.iter_mut().zip(gather.iter_mut()).zip(planes) {
            *s = span.read(p, buf);
        }
        weighted_sum(&slices[..n], &factors[..n], constant, &mut out[..span.len]);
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
            ColorLayout::Lrgb => {
                let colour = Self::colour(&mut self.colour, map, span);
                store_modulated(out, &self.lit[0][..n], colour, 1.0 / 255.0);
            }
            ColorLayout::Rgb => store_rgb(out, &self.lit[0][..n], &self.lit[1][..n], &self.lit[2][..n]),
            ColorLayout::Lum => store_rgb(out, &self.lit[0][..n], &self.lit[0][..n], &self.lit[0][..n]),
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
        assert_eq!([to_byte(-3.0), to_byte(0.49), to_byte(0.5), to_byte(254.6), to_byte(900.0)], [0, 0, 1, 255, 255]);
        assert_eq!(to_byte(f32::NAN), 0);
    }
}
