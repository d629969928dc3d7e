//! Universal RTI files (`.rti`) holding hemispherical harmonics (docs/formats.md §3.1–3.2, §6.10).
//!
//! The text header is `#` comment lines, then the RTI type (3 = HSH), `width height bands`, and
//! `terms basis_type element_size`, with LF or CR/LF endings. Then come `terms` little-endian f32
//! scales, `terms` f32 biases, and one byte per coefficient: rows top-down, each pixel
//! `R[terms] G[terms] B[terms]`. A value is byte / 255 · scale + bias (on the 0..1 scale), which is
//! [`Quantisation::unit`](ptm_core::Quantisation::unit). An XMP packet may follow the data; it is noted and skipped.
//!
//! Quirks followed because RTIViewer follows them: a term count of 1 or 2 is the order 2 or 3
//! that some writers stored instead (4 and 9 terms); the basis type is not trusted (the data is
//! always per channel).
//!
//! `read.rs` holds the reader and `write.rs` the writer; the body they share with `.hsh` is in
//! [`crate::hsh_body`].

mod read;
mod write;

pub use read::RtiReader;
pub use write::RtiWriter;

use std::io::BufRead;

use ptm_core::Basis;

use crate::header_lines::HeaderLines;
// Re-exported for relight/, which still names it here; new code uses `crate::hsh_body`.
pub(crate) use crate::hsh_body::hsh_order;
use crate::{ReadContext, ReadError, ReadErrorKind};

/// The most header lines (comments included) before the numbers must have appeared.
const MAX_HEADER_LINES: usize = 10_000;

/// RTI type numbers of the URTI draft (docs/formats.md §3.1).
const RTI_TYPE_HSH: i64 = 3;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FormatReader, FormatWriter, Limits, ReadErrorKind, WriteOptions};
    use ptm_core::{Layout, ReflectanceMap, synthetic};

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
