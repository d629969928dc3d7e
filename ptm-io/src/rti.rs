//! Universal RTI files (`.rti`) holding hemispherical harmonics (docs/formats.md §3.1–3.2, §6.10).
//!
//! The text header is `#` comment lines, then the RTI type (3 = HSH), `width height bands`, and
//! `terms basis_type element_size`, with LF or CR/LF endings. Then come `terms` little-endian f32
//! scales, `terms` f32 biases, and one byte per coefficient: rows top-down, each pixel
//! R[terms] G[terms] B[terms]. A value is byte / 255 · scale + bias (on the 0..1 scale), which is
//! [`Quantisation::unit`]. An XMP packet may follow the data; it is noted and skipped.
//!
//! Quirks followed because RTIViewer follows them: a term count of 1 or 2 is the order 2 or 3
//! that some writers stored instead (4 and 9 terms); the basis type is not trusted (the data is
//! always per channel).
//!
//! The module also holds what the `.hsh` reader and writer share with it: the per-pixel
//! interleaved body, and turning any HSH map into per-channel planes with one scale and bias per
//! term.

use std::borrow::Cow;
use std::io::{BufRead, Read, Write};

use ptm_core::{Basis, Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};

use crate::header_lines::HeaderLines;
use crate::{FormatReader, FormatWriter, ReadContext, ReadError, ReadErrorKind, WriteErrorKind, WriteOptions};

/// The most header lines (comments included) before the numbers must have appeared.
const MAX_HEADER_LINES: usize = 10_000;

/// RTI type numbers of the URTI draft (docs/formats.md §3.1).
const RTI_TYPE_HSH: i64 = 3;

/// How many trailing bytes are inspected for metadata after the coefficients.
const TRAILER_PEEK: u64 = 64 * 1024;

/// Reads Universal RTI files of the HSH type.
pub struct RtiReader;

/// Writes HSH maps as Universal RTI files, as RTIViewer reads them.
pub struct RtiWriter;

/// The header fields of a Universal RTI file.
#[derive(Clone, Debug, PartialEq)]
pub struct RtiHeader {
    /// The text of the `#` comment lines, without the `#`.
    pub comments: Vec<String>,
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Colour bands per pixel (3 = RGB, 1 = luminance).
    pub bands: u32,
    /// Coefficients per band, after the order-for-terms quirk.
    pub terms: usize,
    /// The term count as the file wrote it.
    pub stored_terms: i64,
    /// The basis type field (2 = RGB in the draft; not trusted).
    pub basis_type: i64,
    /// Where the scales start.
    pub body_offset: u64,
}

impl RtiHeader {
    /// The HSH basis these terms make.
    pub fn basis(&self) -> Basis {
        Basis::Hsh { order: hsh_order(self.terms).unwrap_or(0) }
    }
}

/// The HSH order with `terms` terms, if there is one.
pub(crate) fn hsh_order(terms: usize) -> Option<u8> {
    (1..=4u8).find(|&o| usize::from(o * o) == terms)
}

/// The names of the seven header numbers, in order.
const FIELDS: [&str; 7] = [
    "the RTI type",
    "the width",
    "the height",
    "the number of colour bands",
    "the number of basis terms",
    "the basis type",
    "the element size",
];

/// Parses the header; on return `input` is at the first scale. Sizes are checked against the
/// limits as soon as they are read.
pub fn parse_header(input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<RtiHeader, ReadError> {
    let mut lines = HeaderLines::new(input, ctx, "RTI");
    let mut comments = Vec::new();
    let mut values: Vec<i64> = Vec::with_capacity(FIELDS.len());
    while values.len() < FIELDS.len() {
        if lines.line >= MAX_HEADER_LINES {
            return Err(lines.error(format!("no RTI header numbers in the first {MAX_HEADER_LINES} lines")));
        }
        let line = lines.next_line(FIELDS[values.len()])?;
        if let Some(comment) = line.strip_prefix('#') {
            comments.push(comment.trim().to_owned());
            continue;
        }
        for token in line.split_whitespace() {
            let Some(name) = FIELDS.get(values.len()) else {
                return Err(lines.error(format!("too many values: \"{token}\" follows the element size")));
            };
            let v = token
                .parse::<i64>()
                .map_err(|_| lines.error(format!("{name} must be a whole number, found \"{token}\"")))?;
            values.push(v);
            check_field(&lines, &values)?;
        }
    }
    let stored_terms = values[4];
    let terms = match stored_terms {
        // RTIViewer's quirk: some writers stored the order instead of the term count.
        1 => 4,
        2 => 9,
        t => t as usize,
    };
    let body_offset = lines.offset;
    if stored_terms != terms as i64 {
        ctx.warn(format!("the header gives {stored_terms} basis terms, read as {terms} terms as RTIViewer does"));
    }
    let basis_type = values[5];
    if basis_type != 2 {
        ctx.warn(format!(
            "basis type {basis_type} is not 2 (per-channel RGB); the coefficients are read per channel, as RTIViewer does"
        ));
    }
    Ok(RtiHeader {
        comments,
        width: values[1] as u32,
        height: values[2] as u32,
        bands: values[3] as u32,
        terms,
        stored_terms,
        basis_type,
        body_offset,
    })
}

/// Checks the value just read, so that an unsupported type or absurd size stops the read at once.
fn check_field(lines: &HeaderLines<'_, '_, '_>, values: &[i64]) -> Result<(), ReadError> {
    let v = values[values.len() - 1];
    let unsupported =
        |reason: String| lines.ctx.error(ReadErrorKind::Unsupported { format: "Universal RTI".into(), reason });
    match values.len() {
        1 if v != RTI_TYPE_HSH => {
            let what = match v {
                0 => "type 0 is reserved".to_owned(),
                1 => "type 1 (PTM inside an .rti container) is not read yet; only type 3 (HSH) is".to_owned(),
                2 => "type 2 (spherical harmonics) is not read yet; only type 3 (HSH) is".to_owned(),
                4 => "type 4 (adaptive basis) is not read yet; only type 3 (HSH) is".to_owned(),
                _ => format!("RTI type {v} does not exist (the types are 0 to 4; only 3, HSH, is read)"),
            };
            Err(unsupported(what))
        }
        3 => {
            let (w, h) = (values[1], values[2]);
            if w <= 0 || h <= 0 {
                return Err(lines.error(format!("the size must be positive, found {w} × {h}")));
            }
            lines.ctx.check_size(w as u64, h as u64).map(|_| ())
        }
        4 if v != 3 && v != 1 => {
            Err(unsupported(format!("{v} colour bands per pixel; only 3 (RGB) and 1 (luminance) are supported")))
        }
        5 if !matches!(v, 1 | 2 | 4 | 9 | 16) => Err(lines.error(format!(
            "{v} basis terms is not a hemispherical-harmonics size (4, 9 or 16 terms; 1 and 2 mean orders 2 and 3)"
        ))),
        7 if v != 1 => Err(unsupported(format!("{v}-byte coefficients; only 1-byte coefficients are supported"))),
        _ => Ok(()),
    }
}

/// Reads `n` little-endian f32 values.
pub(crate) fn read_f32s(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    n: usize,
    what: &str,
    offset: u64,
) -> Result<Vec<f32>, ReadError> {
    let mut bytes = vec![0u8; n * 4];
    read_exactly(input, ctx, &mut bytes, what, offset)?;
    let values: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(ctx.error(ReadErrorKind::Corrupt {
            offset: Some(offset + 4 * k as u64),
            problem: format!("{what}: value {k} is not a finite number"),
        }));
    }
    Ok(values)
}

/// Fills `buf`, or reports how much was there.
pub(crate) fn read_exactly(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    buf: &mut [u8],
    what: &str,
    offset: u64,
) -> Result<(), ReadError> {
    let mut filled = 0;
    while filled < buf.len() {
        match input.read(&mut buf[filled..]) {
            Ok(0) => {
                return Err(ctx.error(ReadErrorKind::Truncated {
                    what: what.to_owned(),
                    offset,
                    expected: buf.len() as u64,
                    found: filled as u64,
                }));
            }
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(ctx.error(e.into())),
        }
    }
    Ok(())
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
    if let Some(len) = ctx.input_len.filter(|&len| len < offset.saturating_add(body)) {
        return Err(ctx.error(ReadErrorKind::Truncated {
            what: "the coefficients".into(),
            offset,
            expected: body,
            found: len.saturating_sub(offset),
        }));
    }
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
        let buf = &*buf;
        let spread = |(p, plane): (usize, &mut Vec<u8>)| plane.extend(buf.iter().skip(p).step_by(per_pixel));
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            planes.par_iter_mut().enumerate().for_each(spread);
        }
        #[cfg(not(feature = "parallel"))]
        planes.iter_mut().enumerate().for_each(spread);
        y += rows;
        ctx.report(y as u64, u64::from(height));
    }
    Ok(planes)
}

/// Notes what follows the coefficients (an XMP packet, usually) in the source details.
pub(crate) fn note_trailer(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    details: &mut Vec<(String, String)>,
) -> Result<(), ReadError> {
    let mut peek = Vec::new();
    Read::take(&mut *input, TRAILER_PEEK).read_to_end(&mut peek).map_err(|e| ctx.error(e.into()))?;
    if peek.is_empty() {
        return Ok(());
    }
    let more = std::io::copy(input, &mut std::io::sink()).map_err(|e| ctx.error(e.into()))?;
    let total = peek.len() as u64 + more;
    let is_xmp = peek.windows(9).any(|w| w == b"x:xmpmeta") || peek.starts_with(b"<?xpacket");
    let what = if is_xmp { "XMP metadata" } else { "trailing data, ignored" };
    details.push(("metadata".into(), format!("{what}, {total} bytes after the coefficients")));
    Ok(())
}

impl FormatReader for RtiReader {
    fn name(&self) -> &'static str {
        "Universal RTI (HSH)"
    }

    fn signatures(&self) -> Vec<String> {
        vec!["Universal RTI: '#' comments, then type 3 (HSH), 'W H 3', 'terms 2 1'".into()]
    }

    fn probe(&self, head: &[u8]) -> bool {
        // After the comments: a line with the type number alone, then three whole numbers.
        let mut lines = head.split(|&b| b == b'\n').filter(|l| !l.starts_with(b"#"));
        let tokens = |line: Option<&[u8]>| -> Option<Vec<i64>> {
            let text = std::str::from_utf8(line?).ok()?;
            text.split_whitespace().map(|t| t.parse::<i64>().ok()).collect()
        };
        let (Some(kind), Some(size)) = (tokens(lines.next()), tokens(lines.next())) else {
            return false;
        };
        kind.len() == 1 && (0..=4).contains(&kind[0]) && size.len() == 3 && size.iter().all(|&v| v > 0)
    }

    fn read(&self, input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let header = parse_header(input, ctx)?;
        let terms = header.terms;
        let mut offset = header.body_offset;
        let scale = read_f32s(input, ctx, terms, "the scales", offset)?;
        offset += 4 * terms as u64;
        let bias = read_f32s(input, ctx, terms, "the biases", offset)?;
        offset += 4 * terms as u64;
        let channels = header.bands as usize;
        let coefficients = read_interleaved(input, ctx, (header.width, header.height), channels, terms, offset)?;
        let mut details = vec![
            ("RTI type".into(), "3 (hemispherical harmonics)".into()),
            ("terms".into(), format!("{terms} per colour band (stored as {})", header.stored_terms)),
            ("bands".into(), header.bands.to_string()),
            ("rows".into(), "top-down".into()),
        ];
        details.extend(header.comments.iter().skip(1).map(|c| ("comment".to_owned(), c.clone())));
        note_trailer(input, ctx, &mut details)?;
        let source = SourceInfo {
            format: "Universal RTI (HSH)".into(),
            version: header.comments.first().cloned().unwrap_or_default(),
            details,
        };
        let layout = if channels == 3 { Layout::Rgb } else { Layout::Lum };
        ReflectanceMap::new(MapParts {
            width: header.width,
            height: header.height,
            basis: header.basis(),
            layout,
            quantisation: Quantisation::unit(scale, bias),
            coefficients,
            albedo: Vec::new(),
            source,
        })
        .map_err(|e| ctx.error(e.into()))
    }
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

/// Writes the per-pixel interleaved body: rows top-down, each pixel R[terms] G[terms] B[terms].
pub(crate) fn write_interleaved(
    out: &mut dyn Write,
    planes: &[Cow<'_, [u8]>],
    width: u32,
    height: u32,
) -> std::io::Result<()> {
    let w = width as usize;
    let mut row = vec![0u8; w * planes.len()];
    for y in 0..height as usize {
        for (p, plane) in planes.iter().enumerate() {
            let src = &plane[y * w..(y + 1) * w];
            for (d, s) in row.iter_mut().skip(p).step_by(planes.len()).zip(src) {
                *d = *s;
            }
        }
        out.write_all(&row)?;
    }
    Ok(())
}

fn write_f32s(out: &mut dyn Write, values: &[f32]) -> std::io::Result<()> {
    for v in values {
        out.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

impl FormatWriter for RtiWriter {
    fn name(&self) -> &'static str {
        "rti"
    }

    fn description(&self) -> &'static str {
        "Universal RTI (.rti) with hemispherical harmonics, as RTIViewer reads it (HSH maps only)"
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, _options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let hsh = UnitRgb::from_map(map, self.name())?;
        // CR/LF as the URTI draft asks and as the real files have (docs/formats.md §3.2).
        write!(out, "#HSH1.2\r\n3\r\n{} {} 3\r\n{} 2 1\r\n", map.width(), map.height(), hsh.terms)?;
        write_f32s(out, &hsh.scale)?;
        write_f32s(out, &hsh.bias)?;
        write_interleaved(out, &hsh.planes, map.width(), map.height())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Limits;
    use ptm_core::synthetic;

    fn read(bytes: &[u8]) -> Result<(ReflectanceMap, Vec<String>), ReadError> {
        let mut ctx = ReadContext::new("test.rti", Limits::default());
        let map = RtiReader.read(&mut &bytes[..], &mut ctx)?;
        Ok((map, ctx.warnings))
    }

    fn written(map: &ReflectanceMap) -> Vec<u8> {
        let mut out = Vec::new();
        RtiWriter.write(map, &mut out, &WriteOptions::default()).unwrap();
        out
    }

    #[test]
    fn hand_made_file_is_read_pixel_by_pixel() {
        // 2 × 1 pixels, order 2 (4 terms), LF endings as Relight writes them.
        let mut f = b"#HSH1.2\n#made by hand\n3\n2 1 3\n4 2 1\n".to_vec();
        for s in [1.0f32, 2.0, 3.0, 4.0] {
            f.extend(s.to_le_bytes());
        }
        for b in [0.0f32, -0.5, 0.25, 0.0] {
            f.extend(b.to_le_bytes());
        }
        f.extend(0u8..24);
        let (map, warnings) = read(&f).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(
            (map.width(), map.height(), map.basis(), map.layout()),
            (2, 1, Basis::Hsh { order: 2 }, Layout::Rgb)
        );
        // Pixel 1, green, term 2 is byte 12 + 4 + 2 = 18.
        assert_eq!(map.plane(1, 2)[1], 18);
        let mut c = [0.0; 4];
        map.coefficients_at(1, 1, 0, &mut c);
        assert!((c[2] - (18.0 / 255.0 * 3.0 + 0.25) * 255.0).abs() < 1e-3);
        assert_eq!(map.source().version, "HSH1.2");
    }

    #[test]
    fn order_for_terms_quirk_and_crlf() {
        let mut f = b"#HSH1.2\r\n3\r\n1 1 3\r\n2 2 1\r\n".to_vec();
        f.extend([0u8; 72]);
        f.extend([7u8; 27]);
        let (map, warnings) = read(&f).unwrap();
        assert_eq!(map.basis(), Basis::Hsh { order: 3 });
        assert!(warnings[0].contains("read as 9 terms"), "{warnings:?}");
    }

    #[test]
    fn round_trip_keeps_bytes_and_quantisation() {
        let map = synthetic::noise(5, 3, Basis::Hsh { order: 3 }, Layout::Rgb, 7).unwrap();
        let (back, _) = read(&written(&map)).unwrap();
        assert_eq!(back.planes(), map.planes());
        assert_eq!(back.quantisation(), map.quantisation());
    }

    #[test]
    fn other_types_and_sizes_are_refused_clearly() {
        for (text, needle) in [
            ("#x\n1\n2 2 3\n6 2 1\n", "type 1 (PTM"),
            ("2\n2 2 3\n9 2 1\n", "spherical harmonics"),
            ("4\n2 2 3\n9 2 1\n", "adaptive basis"),
            ("3\n2 2 3\n5 2 1\n", "5 basis terms"),
            ("3\n2 2 3\n9 2 4\n", "4-byte coefficients"),
            ("3\n2 2 2\n9 2 1\n", "2 colour bands"),
            ("3\n100000 100000 3\n9 2 1\n", "exceed the limit"),
            ("3\n2 x 3\n", "line 2: the height must be a whole number"),
            ("3\n2 2 3\n9 2 1 7\n", "too many values"),
        ] {
            let e = read(text.as_bytes()).unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
            assert!(e.starts_with("test.rti: "), "{e}");
        }
    }

    #[test]
    fn truncation_names_the_offset() {
        let map = synthetic::noise(4, 4, Basis::Hsh { order: 2 }, Layout::Rgb, 1).unwrap();
        let f = written(&map);
        let e = read(&f[..f.len() - 5]).unwrap_err();
        match e.kind {
            ReadErrorKind::Truncated { offset, expected, found, .. } => {
                assert_eq!(offset, f.len() as u64 - 4 * 4 * 12);
                assert_eq!((expected, found), (4 * 4 * 12, 4 * 4 * 12 - 5));
            }
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn trailing_xmp_is_noted() {
        let map = synthetic::noise(3, 2, Basis::Hsh { order: 2 }, Layout::Rgb, 2).unwrap();
        let mut f = written(&map);
        f.extend(b"<?xpacket begin=''?><x:xmpmeta xmlns:x='adobe:ns:meta/'></x:xmpmeta>");
        let (back, _) = read(&f).unwrap();
        assert!(back.source().details.iter().any(|(k, v)| k == "metadata" && v.starts_with("XMP")));
    }

    #[test]
    fn probe_takes_rti_but_not_ptm_or_hsh() {
        assert!(RtiReader.probe(b"#HSH1.2\r\n3\r\n300 460 3\r\n9 2 1\r\n"));
        assert!(RtiReader.probe(b"1\n2 2 3\n"));
        assert!(!RtiReader.probe(b"PTM_1.2\nPTM_FORMAT_LRGB\n"));
        assert!(!RtiReader.probe(b"#HSH\n\x2c\x01\x00\x00\xcc\x01\x00\x00\x03\x00\x00\x00"));
    }

    #[test]
    fn lrgb_and_order_one_are_converted_for_writing() {
        let lrgb = synthetic::noise(4, 3, Basis::Hsh { order: 2 }, Layout::Lrgb, 3).unwrap();
        let (back, _) = read(&written(&lrgb)).unwrap();
        let light = ptm_core::Light::new(0.3, 0.2);
        let weights = back.basis().weights(light);
        // Each byte is off by at most half a step, so each value by half its scale (0..255 scale).
        let bound: f32 =
            weights.as_slice().iter().zip(back.quantisation().scale(0)).map(|(w, s)| 0.5 * (w * s).abs()).sum();
        for (x, y) in [(0, 0), (3, 2), (1, 1)] {
            let (a, b) = (lrgb.evaluate(x, y, light), back.evaluate(x, y, light));
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() <= bound + 1e-3, "{a:?} {b:?} bound {bound}");
            }
        }
        let one = synthetic::noise(2, 2, Basis::Hsh { order: 1 }, Layout::Rgb, 4).unwrap();
        let (back, _) = read(&written(&one)).unwrap();
        assert_eq!(back.basis(), Basis::Hsh { order: 2 });
        let l = ptm_core::Light::new(-0.4, 0.1);
        assert_eq!(one.evaluate(1, 1, l), back.evaluate(1, 1, l));
    }

    #[test]
    fn ptm_maps_are_not_written_as_rti() {
        let ptm = synthetic::noise(2, 2, Basis::Ptm, Layout::Lrgb, 1).unwrap();
        let e = RtiWriter.write(&ptm, &mut Vec::new(), &WriteOptions::default()).unwrap_err();
        assert!(e.to_string().contains("hemispherical harmonics only"), "{e}");
    }
}
