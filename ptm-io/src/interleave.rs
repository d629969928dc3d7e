//! Pixel-interleaved bytes into planes and back: what every reader and writer of a format that
//! stores a pixel's bytes together (the raw PTM blocks, `.rti`, `.hsh`) does between the file
//! and the model's planes.
//!
//! The pixels are taken in tiles of [`TILE`], each tile once for all of its planes, with the
//! pixel size a constant for the sizes the formats have, so that the compiler turns a tile's
//! plane into straight-line byte moves. A plain strided loop (`step_by` over the bytes, one plane
//! at a time) cost six instructions a byte under callgrind, the per-plane loop over a row three,
//! this about two.

/// Pixels a tile.
const TILE: usize = 32;

/// `$tiled::<S>(…)` with the constant `S` equal to `$size` for the pixel sizes the formats have
/// (3, 6, 9: the raw PTM's blocks and its interleaved pixels; 3, 12, 27, 48: `.rti` and `.hsh`,
/// three channels of HSH orders 1–4; 4, 9, 16: one channel), else `$other`.
macro_rules! by_pixel_size {
    ($size:expr, $tiled:ident ($($arg:expr),*), $other:block) => {
        match $size {
            3 => $tiled::<3>($($arg),*),
            4 => $tiled::<4>($($arg),*),
            6 => $tiled::<6>($($arg),*),
            9 => $tiled::<9>($($arg),*),
            12 => $tiled::<12>($($arg),*),
            16 => $tiled::<16>($($arg),*),
            27 => $tiled::<27>($($arg),*),
            48 => $tiled::<48>($($arg),*),
            _ => $other,
        }
    };
}

/// Byte k of every `outs.len()`-byte pixel of `pixels` into `outs[k]`; every out holds
/// `pixels.len() / outs.len()` bytes.
pub(crate) fn deinterleave(pixels: &[u8], outs: &mut [&mut [u8]]) {
    let size = outs.len();
    by_pixel_size!(size, tiled(pixels, outs), {
        for (x, pixel) in pixels.chunks_exact(size.max(1)).enumerate() {
            for (out, &byte) in outs.iter_mut().zip(pixel) {
                out[x] = byte;
            }
        }
    });
}

/// The inverse of [`deinterleave`]: byte k of every `planes.len()`-byte pixel of `pixels` from
/// `planes[k]`; every plane holds at least `pixels.len() / planes.len()` bytes.
pub(crate) fn interleave(planes: &[&[u8]], pixels: &mut [u8]) {
    let size = planes.len();
    by_pixel_size!(size, tiled_back(planes, pixels), {
        for (x, pixel) in pixels.chunks_exact_mut(size.max(1)).enumerate() {
            for (byte, plane) in pixel.iter_mut().zip(planes) {
                *byte = plane[x];
            }
        }
    });
}

#[inline(always)]
fn tiled_back<const S: usize>(planes: &[&[u8]], pixels: &mut [u8]) {
    let (pixels, _) = pixels.as_chunks_mut::<S>();
    let n = pixels.len();
    let planes: [&[u8]; S] = std::array::from_fn(|k| &planes[k][..n]);
    let (tiles, rest) = pixels.as_chunks_mut::<TILE>();
    for (t, tile) in tiles.iter_mut().enumerate() {
        for (k, plane) in planes.iter().enumerate() {
            let plane: &[u8; TILE] = plane[t * TILE..(t + 1) * TILE].try_into().expect("a whole tile");
            for (pixel, &byte) in tile.iter_mut().zip(plane) {
                pixel[k] = byte;
            }
        }
    }
    let whole = n - rest.len();
    for (k, plane) in planes.iter().enumerate() {
        for (pixel, &byte) in rest.iter_mut().zip(&plane[whole..]) {
            pixel[k] = byte;
        }
    }
}

#[inline(always)]
fn tiled<const S: usize>(pixels: &[u8], outs: &mut [&mut [u8]]) {
    let (pixels, _) = pixels.as_chunks::<S>();
    let outs: &mut [&mut [u8]; S] = outs.try_into().expect("one out per byte of a pixel");
    let (tiles, rest) = pixels.as_chunks::<TILE>();
    for (t, tile) in tiles.iter().enumerate() {
        for (k, out) in outs.iter_mut().enumerate() {
            let out: &mut [u8; TILE] = (&mut out[t * TILE..(t + 1) * TILE]).try_into().expect("a whole tile");
            for (o, pixel) in out.iter_mut().zip(tile) {
                *o = pixel[k];
            }
        }
    }
    let whole = tiles.len() * TILE;
    for (k, out) in outs.iter_mut().enumerate() {
        for (o, pixel) in out[whole..].iter_mut().zip(rest) {
            *o = pixel[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pixel size, compiled or not, and lengths around the tile give the planes a plain
    /// loop gives, and interleaving them again gives the pixels back.
    #[test]
    fn planes_hold_each_pixels_bytes_in_order() {
        let mut rng = ptm_core::synthetic::SeededRng::new(5);
        for size in [1, 3, 4, 5, 6, 9, 12, 16, 18, 20, 27, 48] {
            for len in [0, 1, TILE - 1, TILE, TILE + 1, 3 * TILE + 7] {
                let mut pixels = vec![0u8; len * size];
                rng.fill(&mut pixels);
                let mut planes = vec![vec![0u8; len]; size];
                let mut outs: Vec<&mut [u8]> = planes.iter_mut().map(Vec::as_mut_slice).collect();
                deinterleave(&pixels, &mut outs);
                for (k, plane) in planes.iter().enumerate() {
                    let want: Vec<u8> = pixels.iter().skip(k).step_by(size).copied().collect();
                    assert_eq!(plane, &want, "size {size}, {len} pixels, plane {k}");
                }
                // And back.
                let slices: Vec<&[u8]> = planes.iter().map(Vec::as_slice).collect();
                let mut again = vec![0u8; len * size];
                interleave(&slices, &mut again);
                assert_eq!(again, pixels, "size {size}, {len} pixels, interleaved again");
            }
        }
    }
}
