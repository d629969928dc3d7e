//! What `.rti` and `.hsh` share: the per-pixel interleaved coefficient body (read and
//! written), the HSH order of a term count, the note on trailing data, and [`UnitRgb`], any HSH
//! map brought into per-channel planes with one scale and bias per term.

use std::borrow::Cow;
use std::io::{BufRead, Read, Write};

use ptm_core::{Basis, Layout, ReflectanceMap};

use crate::body::read_exactly;
use crate::interleave::{deinterleave, interleave};
use crate::{ReadContext, ReadError, ReadErrorKind, WriteErrorKind};

/// How many trailing bytes are inspected for metadata after the coefficients.
const TRAILER_PEEK: u64 = 64 * 1024;

/// How far a stream of unknown length is followed past the coefficients to count its trailer.
const TRAILER_COUNT_LIMIT: u64 = 64 << 20;

/// The HSH order with `terms` terms, if there is one.
pub(crate) fn hsh_order(terms: usize) -> Option<u8> {
    (1..=4u8).find(|&o| usize::from(o * o) == terms)
}

/// Reads the per-pixel interleaved coefficient bytes shared by `.rti` and `.hsh`: rows top-down,
/// each pixel `channels` groups of `terms` bytes. Returns the planes, channel-major.
pub(crate) fn read_interleaved(
    input: &mut dyn BufRead,
    ctx: &mut ReadContext<'_>,
    (width, height): (u32, u32),
    channels: usize,
    terms: usize,
    offset: u64,
) -> Result<Vec<Vec<u8>>, ReadError> {
    let pixels = ctx.check_size(u64::from(width), u64::from(height))?;
    let w = width as usize;
    let per_pixel = channels * terms;
    let row_bytes = w.checked_mul(per_pixel).ok_or_else(|| {
        ctx.error(ReadErrorKind::TooLarge { width: width.into(), height: height.into(), limit: ctx.limits.max_pixels })
    })?;
    let body = pixels.checked_mul(per_pixel).ok_or_else(|| {
        ctx.error(ReadErrorKind::TooLarge { width: width.into(), height: height.into(), limit: ctx.limits.max_pixels })
    })? as u64;
    // A header that claims more than the file holds is refused before the planes are allocated.
    ctx.check_body("the coefficients", offset, body)?;
    // Rows are read in bands of about 8 MiB and spread over the planes, one plane per task. When
    // the input's length is unknown (a stream), the planes grow with the data that arrives
    // instead of trusting the header's size.
    let band_rows = (8usize << 20).div_ceil(row_bytes.max(1)).clamp(1, height as usize);
    let capacity = if ctx.input_len.is_some() { pixels } else { pixels.min(band_rows * w) };
    let mut planes: Vec<Vec<u8>> = (0..per_pixel).map(|_| Vec::with_capacity(capacity)).collect();
    let mut chunk = vec![0u8; band_rows * row_bytes];
    let mut y = 0usize;
    while y < height as usize {
        let rows = band_rows.min(height as usize - y);
        let buf = &mut chunk[..rows * row_bytes];
        let at = offset + (y * row_bytes) as u64;
        read_exactly(input, ctx, buf, &format!("the coefficients of rows {y} to {}", y + rows - 1), at)?;
        spread(buf, &mut planes, rows * w);
        y += rows;
        ctx.report(y as u64, u64::from(height));
    }
    Ok(planes)
}

/// Appends the `count` pixels of `band` (interleaved, `planes.len()` bytes a pixel) to the
/// planes, byte k of a pixel to plane k: the band cut into runs of about 256 KiB, one task a
/// run, each de-interleaving its pixels into all the planes at once (so the band is read once).
fn spread(band: &[u8], planes: &mut [Vec<u8>], count: usize) {
    let per_pixel = planes.len();
    let old = planes.first().map_or(0, Vec::len);
    // Pixels a task: about 256 KiB of the band, so that a task's bytes stay in L2.
    let run = ((256 << 10) / per_pixel.max(1)).max(1);
    let mut tails: Vec<&mut [u8]> = planes
        .iter_mut()
        .map(|p| {
            p.resize(old + count, 0);
            &mut p[old..]
        })
        .collect();
    // One list of the planes' slices per run.
    let mut runs: Vec<(&[u8], Vec<&mut [u8]>)> = Vec::with_capacity(count.div_ceil(run));
    let mut at = 0;
    while at < count {
        let n = run.min(count - at);
        let outs = tails
            .iter_mut()
            .map(|t| {
                let (head, rest) = std::mem::take(t).split_at_mut(n);
                *t = rest;
                head
            })
            .collect();
        runs.push((&band[at * per_pixel..(at + n) * per_pixel], outs));
        at += n;
    }
    let each = |(pixels, outs): &mut (&[u8], Vec<&mut [u8]>)| deinterleave(pixels, outs);
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        runs.par_iter_mut().for_each(each);
    }
    #[cfg(not(feature = "parallel"))]
    runs.iter_mut().for_each(each);
}

/// Notes what follows the coefficients (an XMP packet, usually) in the source details.
/// `end_offset` is the byte offset just after the coefficients.
pub(crate) fn note_trailer(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    end_offset: u64,
    details: &mut Vec<(String, String)>,
) -> Result<(), ReadError> {
    let mut peek = Vec::new();
    Read::take(&mut *input, TRAILER_PEEK).read_to_end(&mut peek).map_err(|e| ctx.error(e.into()))?;
    if peek.is_empty() {
        return Ok(());
    }
    // The size of what follows comes from the input's length when it is known: a file padded to
    // gigabytes is not read to count them. A stream is followed only up to a bound.
    let (total, at_least) = match ctx.input_len {
        Some(len) => (len.saturating_sub(end_offset), ""),
        None => {
            let more = std::io::copy(&mut Read::take(&mut *input, TRAILER_COUNT_LIMIT), &mut std::io::sink())
                .map_err(|e| ctx.error(e.into()))?;
            (peek.len() as u64 + more, if more == TRAILER_COUNT_LIMIT { "at least " } else { "" })
        }
    };
    let is_xmp = peek.windows(9).any(|w| w == b"x:xmpmeta") || peek.starts_with(b"<?xpacket");
    let what = if is_xmp { "XMP metadata" } else { "trailing data, ignored" };
    details.push(("metadata".into(), format!("{what}, {at_least}{total} bytes after the coefficients")));
    Ok(())
}

/// An HSH map as three colour channels of planes with one scale and bias per term in the
/// byte / 255 · scale + bias form: what `.rti` and `.hsh` store.
pub(crate) struct UnitRgb<'m> {
    /// Terms per channel (4, 9 or 16).
    pub terms: usize,
    /// `3 × terms` planes, channel-major.
    pub planes: Vec<Cow<'m, [u8]>>,
    /// Scale per term (0..1 value scale).
    pub scale: Vec<f32>,
    /// Bias per term (0..1 value scale).
    pub bias: Vec<f32>,
}

impl<'m> UnitRgb<'m> {
    /// Brings any HSH map into this form. RGB and luminance maps keep their bytes exactly (any
    /// byte → value map is affine, so it has a unit scale and bias). LRGB maps are multiplied out
    /// per channel and quantised again over each term's range. Order 1 is padded to order 2 with
    /// zero terms, because a term count of 1 means order 2 to RTIViewer.
    pub fn from_map(map: &'m ReflectanceMap, format: &str) -> Result<Self, WriteErrorKind> {
        let Basis::Hsh { order } = map.basis() else {
            return Err(WriteErrorKind::Incompatible {
                what: map.basis().label(),
                format: format.to_owned(),
                reason: "this format holds hemispherical harmonics only; write PTMs as a PTM format or as relight, \
                         or fit HSH from the images with `ptm fit --basis hsh3`"
                    .into(),
            });
        };
        let terms = usize::from(order) * usize::from(order);
        let unit = |q: &ptm_core::Quantisation, k: usize| {
            let a = q.affine(0, k);
            (a.mul, a.add / 255.0)
        };
        let mut out = match map.layout() {
            // .rti and .hsh hold one scale and bias per term for every channel: a map with its
            // own per channel (a Relight map) is quantised again to the shared form.
            Layout::Rgb if !map.quantisation().is_shared() => {
                let shared = map.with_shared_quantisation().into_owned();
                let (scale, bias) = (0..terms).map(|k| unit(shared.quantisation(), k)).unzip();
                let planes = shared.into_parts().coefficients.into_iter().map(Cow::Owned).collect();
                UnitRgb { terms, planes, scale, bias }
            }
            Layout::Rgb | Layout::Lum => {
                let channels = map.layout().coefficient_channels();
                let planes = (0..3).flat_map(|c| (0..terms).map(move |k| (c.min(channels - 1), k)));
                let planes = planes.map(|(c, k)| Cow::Borrowed(map.plane(c, k))).collect();
                let (scale, bias) = (0..terms).map(|k| unit(map.quantisation(), k)).unzip();
                UnitRgb { terms, planes, scale, bias }
            }
            Layout::Lrgb => requantised_lrgb(map, terms),
        };
        if terms == 1 {
            let n = map.pixel_count();
            let mut planes = Vec::with_capacity(12);
            for c in 0..3 {
                planes.push(std::mem::take(&mut out.planes[c]));
                planes.extend((0..3).map(|_| Cow::Owned(vec![0u8; n])));
            }
            out.planes = planes;
            out.scale.extend([0.0; 3]);
            out.bias.extend([0.0; 3]);
            out.terms = 4;
        }
        Ok(out)
    }
}

/// Per-channel HSH planes from an LRGB HSH map: value_c = colour_c / 255 · L, quantised over
/// each term's range across the three channels.
fn requantised_lrgb(map: &ReflectanceMap, terms: usize) -> UnitRgb<'static> {
    let n = map.pixel_count();
    let albedo = map.albedo();
    let mut planes = vec![Cow::Owned(Vec::new()); 3 * terms];
    let mut scale = vec![0.0; terms];
    let mut bias = vec![0.0; terms];
    for k in 0..terms {
        let a = map.quantisation().affine(0, k);
        let lum = map.plane(0, k);
        let value = |c: usize, i: usize| f32::from(albedo[c][i]) / 255.0 * a.apply(lum[i]) / 255.0;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for c in 0..3 {
            for i in 0..n {
                let v = value(c, i);
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        let step = (hi - lo) / 255.0;
        scale[k] = hi - lo;
        bias[k] = lo;
        for c in 0..3 {
            let bytes = (0..n)
                .map(|i| if step > 0.0 { ((value(c, i) - lo) / step).round().clamp(0.0, 255.0) as u8 } else { 0 })
                .collect();
            planes[c * terms + k] = Cow::Owned(bytes);
        }
    }
    UnitRgb { terms, planes, scale, bias }
}

/// Writes the per-pixel interleaved body: rows top-down, each pixel `R[terms] G[terms] B[terms]`.
pub(crate) fn write_interleaved(
    out: &mut dyn Write,
    planes: &[Cow<'_, [u8]>],
    width: u32,
    height: u32,
) -> std::io::Result<()> {
    let w = width as usize;
    let mut row = vec![0u8; w * planes.len()];
    let mut rows: Vec<&[u8]> = Vec::with_capacity(planes.len());
    for y in 0..height as usize {
        rows.clear();
        rows.extend(planes.iter().map(|p| &p[y * w..(y + 1) * w]));
        interleave(&rows, &mut row);
        out.write_all(&row)?;
    }
    Ok(())
}

/// Writes little-endian f32 values.
pub(crate) fn write_f32s(out: &mut dyn Write, values: &[f32]) -> std::io::Result<()> {
    for v in values {
        out.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}
