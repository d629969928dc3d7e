//! Span iteration and SIMD dispatch: output rows cut into spans of at most [`CHUNK`] pixels, and
//! an effect's [`SpanKernel`] run over them in a context compiled for AVX2 when the processor has
//! it ([`ptm_core::simd::vectorised`]), so the same plain loops use 8-lane vectors there and SSE2
//! elsewhere. The kernel is a struct with an `#[inline(always)]` method rather than a
//! closure: a closure called from both the AVX2 and the fallback path is inlined into neither and
//! would run as SSE2 code.

use std::ops::Range;

use ptm_core::simd::{Loops, Vectors, vectorised};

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
    /// The vector unit of [`render_spans`]'s context: whether the loops may fuse multiply-adds
    /// (`mul_add` is one instruction there, elsewhere a library call per lane), and the AVX2
    /// token for loops that call vector operations themselves.
    pub vectors: Vectors,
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

    /// At full resolution, asks the processor to bring the bytes of `plane` that follow the
    /// span's into the cache while it is worked on ([`Vectors::prefetch`]): the next span's of
    /// the row, or at a row's end those of the next row when the region is as wide as the map
    /// (else bytes nobody reads, which a hint may ask for).
    #[inline(always)]
    pub fn prefetch_next(&self, plane: &[u8]) {
        if self.step == 1 {
            let from = (self.start + self.len).min(plane.len());
            let to = (from + self.len).min(plane.len());
            self.vectors.prefetch(&plane[from..to]);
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
/// vector unit the processor has ([`ptm_core::simd::vectorised`]: AVX2 on x86-64 when present,
/// SSE2 otherwise).
pub fn render_spans<K: SpanKernel>(map_width: u32, region: &Region, rows: Range<u32>, out: &mut [u8], kernel: K) {
    vectorised(Run { map_width, region, rows, out, kernel });
}

struct Run<'a, K> {
    map_width: u32,
    region: &'a Region,
    rows: Range<u32>,
    out: &'a mut [u8],
    kernel: K,
}

impl<K: SpanKernel> Loops for Run<'_, K> {
    type Output = ();

    #[inline(always)]
    fn run(mut self, vectors: Vectors) {
        let region = self.region;
        let width = region.output_width() as usize;
        for (row_out, j) in self.out.chunks_exact_mut(width * 4).zip(self.rows.clone()) {
            let y = region.source_row(j);
            let row_start = y as usize * self.map_width as usize;
            for (c, px) in row_out.chunks_mut(CHUNK * 4).enumerate() {
                let x = region.source_column((c * CHUNK) as u32);
                let (start, step, len) = (row_start + x as usize, region.step as usize, px.len() / 4);
                let span = Span { start, step, len, x, y, vectors };
                self.kernel.span(span, px);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!(seen[0], Span { start: 2 * 1000 + 3, step: 2, len: CHUNK, x: 3, y: 2, vectors: seen[0].vectors });
        assert_eq!(seen[1].x, 3 + 2 * CHUNK as u32);
        assert_eq!(seen[1].len, 300 - CHUNK);
        assert_eq!(seen[2].y, 4);
    }
}
