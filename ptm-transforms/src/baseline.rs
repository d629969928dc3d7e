//! The streaming baseline that benchmarks compare effects with: it reads every byte a pixel of
//! the map holds (9 for LRGB, 18 for RGB, 27 for HSH order 3 RGB) and writes 4, with the same
//! span loops and thread split as the effects, and almost no arithmetic. Its speed is what the
//! memory system allows; an effect's ratio to it says how close it comes.

use ptm_core::ReflectanceMap;

use crate::Region;
use crate::kernels::{CHUNK, Span, SpanKernel, render_spans};

/// Bytes per pixel the baseline reads from `map`.
pub fn bytes_per_pixel(map: &ReflectanceMap) -> usize {
    map.planes().len() + map.albedo().len()
}

/// Streams the whole map into `out` (RGBA8, 4 bytes per pixel): each output byte is the
/// wrapping sum of the pixel's stored bytes, so no plane can be skipped by the optimiser.
pub fn stream(map: &ReflectanceMap, out: &mut [u8]) {
    let region = Region::full(map);
    let width = map.width() as usize;
    let band_rows = (crate::renderer::PIXELS_PER_BAND / width).max(1);
    let render_band = |(band, chunk): (usize, &mut [u8])| {
        let first = (band * band_rows) as u32;
        let rows = (chunk.len() / (width * 4)) as u32;
        stream_rows(map, &region, first..first + rows, chunk);
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        out.par_chunks_mut(band_rows * width * 4).enumerate().for_each(render_band);
    }
    #[cfg(not(feature = "parallel"))]
    out.chunks_mut(band_rows * width * 4).enumerate().for_each(render_band);
}

fn stream_rows(map: &ReflectanceMap, region: &Region, rows: std::ops::Range<u32>, out: &mut [u8]) {
    let planes: Vec<&[u8]> = map.planes().iter().chain(map.albedo()).map(Vec::as_slice).collect();
    render_spans(map.width(), region, rows, out, Stream { planes: &planes });
}

struct Stream<'a> {
    planes: &'a [&'a [u8]],
}

impl SpanKernel for Stream<'_> {
    #[inline(always)]
    fn span(&mut self, span: Span, px: &mut [u8]) {
        let mut sum = [0u8; CHUNK];
        let sum = &mut sum[..span.len];
        for p in self.planes {
            let p = &p[span.start..span.start + span.len];
            for (s, &b) in sum.iter_mut().zip(p) {
                *s = s.wrapping_add(b);
            }
        }
        for (px, &s) in px.chunks_exact_mut(4).zip(sum.iter()) {
            px.copy_from_slice(&[s, s, s, 255]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_byte_counts() {
        let map = ptm_core::synthetic::noise(5, 3, ptm_core::Basis::Ptm, ptm_core::Layout::Lrgb, 1).unwrap();
        let mut out = vec![0u8; 5 * 3 * 4];
        stream(&map, &mut out);
        assert_eq!(bytes_per_pixel(&map), 9);
        let i = 7;
        let want = map.planes().iter().chain(map.albedo()).fold(0u8, |s, p| s.wrapping_add(p[i]));
        assert_eq!(&out[i * 4..i * 4 + 4], &[want, want, want, 255]);
    }
}
