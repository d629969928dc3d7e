//! The text header of HP PTM files (docs/formats.md §1.2 and §6).
//!
//! Line 1 is the version, line 2 the format; after that the numbers are collected as tokens
//! across lines, because real writers put width and height, or scale and bias, on one line or
//! on two. CR/LF endings and trailing spaces are accepted. The body starts on the byte right
//! after the newline that ends the line holding the last number; nothing after it is skipped,
//! since a raw body may begin with bytes that look like white space.

use std::io::BufRead;

use crate::header_lines::HeaderLines;
use crate::{ReadContext, ReadError};

/// The fields of a PTM header.
#[derive(Clone, Debug, PartialEq)]
pub struct PtmHeader {
    /// Line 1, trimmed (e.g. `PTM_1.2`).
    pub version: String,
    /// Line 2, trimmed (e.g. `PTM_FORMAT_LRGB`).
    pub format: String,
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Six scales (a0..a5).
    pub scale: [f32; 6],
    /// Six biases (a0..a5); integers in the spec, floats accepted.
    pub bias: [f32; 6],
    /// The extra lines of the JPEG and JPEG-LS formats.
    pub compression: Option<CompressionHeader>,
    /// Where the body starts.
    pub body_offset: u64,
}

/// The header extension of `PTM_FORMAT_JPEG_*` and `PTM_FORMAT_JPEGLS_*` (docs/formats.md §1.2):
/// one value per plane on each line except the first.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CompressionHeader {
    /// The compression parameter (JPEG quality).
    pub parameter: i64,
    /// Per plane: 0 nothing, 1 plane inversion, 2 motion compensation.
    pub transforms: Vec<i64>,
    /// Per plane: motion vector x.
    pub motion_x: Vec<i64>,
    /// Per plane: motion vector y.
    pub motion_y: Vec<i64>,
    /// Per plane: the rank at which it is rebuilt.
    pub order: Vec<i64>,
    /// Per plane: the plane it is predicted from, or −1.
    pub reference: Vec<i64>,
    /// Per plane: bytes of its JPEG stream.
    pub compressed_size: Vec<i64>,
    /// Per plane: bytes of its side information.
    pub side_info_size: Vec<i64>,
}

impl PtmHeader {
    /// Whether the format line names a compressed format.
    pub fn is_compressed_format(format: &str) -> bool {
        format.starts_with("PTM_FORMAT_JPEG")
    }

    /// The number of planes of a compressed format: 9 for LRGB, 18 for RGB.
    pub fn compressed_planes(format: &str) -> usize {
        if format.ends_with("_LRGB") { 9 } else { 18 }
    }
}

/// Whether `head` starts like a PTM file: a `PTM_…` version line and a `PTM_FORMAT_…` line.
/// Returns the trimmed format line.
pub fn probe_format(head: &[u8]) -> Option<&str> {
    let mut lines = head.split(|&b| b == b'\n');
    let version = std::str::from_utf8(lines.next()?).ok()?.trim();
    let format = std::str::from_utf8(lines.next()?).ok()?.trim();
    (version.starts_with("PTM_") && format.starts_with("PTM_FORMAT_")).then_some(format)
}

/// Parses the header from the first byte of the file; on return `input` is at the body.
pub fn parse_header(input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<PtmHeader, ReadError> {
    let mut lines = HeaderLines::new(input, ctx, "PTM");
    let version = lines.next_line("the version (PTM_1.2)")?.trim().to_owned();
    if !version.starts_with("PTM_") {
        return Err(lines.error(format!("expected a version such as PTM_1.2, found \"{version}\"")));
    }
    let format = lines.next_line("the format (PTM_FORMAT_…)")?.trim().to_owned();
    if !format.starts_with("PTM_FORMAT_") {
        return Err(lines.error(format!("expected a format such as PTM_FORMAT_LRGB, found \"{format}\"")));
    }

    // Names of the numbers in order, for messages: width, height, 6 scales, 6 biases, then the
    // compression block.
    let compressed = PtmHeader::is_compressed_format(&format);
    let planes = PtmHeader::compressed_planes(&format);
    let mut names: Vec<String> = vec!["the width".into(), "the height".into()];
    names.extend((0..6).map(|k| format!("scale {k}")));
    names.extend((0..6).map(|k| format!("bias {k}")));
    if compressed {
        names.push("the compression parameter".into());
        for what in [
            "transform",
            "motion vector x",
            "motion vector y",
            "order",
            "reference plane",
            "JPEG size",
            "side-information size",
        ] {
            names.extend((0..planes).map(|p| format!("{what} of plane {p}")));
        }
    }

    // Each value is checked as soon as its line is read, so that a bad or absurd size is
    // refused before anything more of the file is touched.
    let mut ints: Vec<i64> = Vec::with_capacity(names.len());
    let mut scale = [0f32; 6];
    let mut bias = [0f32; 6];
    let mut count = 0;
    while count < names.len() {
        let line = lines.next_line(&names[count])?;
        for t in line.split_whitespace() {
            if count == names.len() {
                return Err(lines.error(format!(
                    "too many values: \"{t}\" follows the last header value ({})",
                    names[names.len() - 1]
                )));
            }
            let name = &names[count];
            if (2..14).contains(&count) {
                let v = t
                    .parse::<f32>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| lines.error(format!("{name} must be a finite number, found \"{t}\"")))?;
                if count < 8 {
                    scale[count - 2] = v
                } else {
                    bias[count - 8] = v
                }
                ints.push(0);
            } else {
                let v = t
                    .parse::<i64>()
                    .map_err(|_| lines.error(format!("{name} must be a whole number, found \"{t}\"")))?;
                ints.push(v);
            }
            count += 1;
            if count == 2 {
                let (w, h) = (ints[0], ints[1]);
                if w <= 0 || h <= 0 {
                    return Err(lines.error(format!("the size must be positive, found {w} × {h}")));
                }
                lines.ctx.check_size(w as u64, h as u64)?;
            }
        }
    }
    let int = |i: usize| ints[i];
    let (w, h) = (int(0), int(1));
    let compression = if compressed {
        let field = |f: usize| -> Vec<i64> { (0..planes).map(|p| int(15 + f * planes + p)).collect() };
        Some(CompressionHeader {
            parameter: int(14),
            transforms: field(0),
            motion_x: field(1),
            motion_y: field(2),
            order: field(3),
            reference: field(4),
            compressed_size: field(5),
            side_info_size: field(6),
        })
    } else {
        None
    };
    Ok(PtmHeader {
        version,
        format,
        width: w as u32,
        height: h as u32,
        scale,
        bias,
        compression,
        body_offset: lines.offset,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Limits, ReadErrorKind};

    fn parse(text: &[u8]) -> Result<PtmHeader, ReadError> {
        let mut ctx = ReadContext::new("test.ptm", Limits::default());
        parse_header(&mut &text[..], &mut ctx)
    }

    #[test]
    fn hp_style_header_with_trailing_spaces() {
        let h = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n8\n5\n0.5 0.5 0.25 0.5 0.25 1.0 \n167 97 0 0 0 0 \nBODY").unwrap();
        assert_eq!((h.width, h.height), (8, 5));
        assert_eq!(h.scale, [0.5, 0.5, 0.25, 0.5, 0.25, 1.0]);
        assert_eq!(h.bias, [167.0, 97.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            h.body_offset as usize,
            b"PTM_1.2\nPTM_FORMAT_LRGB\n8\n5\n0.5 0.5 0.25 0.5 0.25 1.0 \n167 97 0 0 0 0 \n".len()
        );
    }

    #[test]
    fn crlf_shared_lines_and_signed_float_biases() {
        let h = parse(b"PTM_1.2\r\nPTM_FORMAT_RGB\r\n640 480\r\n1 1 1 1 1 1 -3044 2.5 0 0 0 0\r\n\x0a").unwrap();
        assert_eq!((h.width, h.height), (640, 480));
        assert_eq!(h.bias[0], -3044.0);
        assert_eq!(h.bias[1], 2.5);
        assert_eq!(h.body_offset, 65);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n8\nfive\n").unwrap_err();
        assert!(e.to_string().contains("test.ptm: header line 4: the height must be a whole number"), "{e}");
        let e = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n8 5\n1 1 1 1 1 1\n0 0 0 0 0 0 7\n").unwrap_err();
        assert!(e.to_string().contains("line 5: too many values"), "{e}");
        let e = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n8 5\n1 1 1").unwrap_err();
        assert!(e.to_string().contains("ends inside the header"), "{e}");
        let e = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n8 5\n1 1 1 inf 1 1\n").unwrap_err();
        assert!(e.to_string().contains("scale 3 must be a finite number"), "{e}");
    }

    #[test]
    fn absurd_size_is_refused_before_anything_else() {
        let e = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n100000\n100000\n1 1 1 1 1 1\n0 0 0 0 0 0\n").unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::TooLarge { .. }), "{e}");
        let e = parse(b"PTM_1.2\nPTM_FORMAT_LRGB\n99999999999999999999 1\n").unwrap_err();
        assert!(e.to_string().contains("whole number"), "{e}");
    }

    #[test]
    fn compressed_block_is_read() {
        let mut text = b"PTM_1.2\nPTM_FORMAT_JPEG_LRGB\n8\n5\n1 1 1 1 1 1\n0 0 0 0 0 0\n90\n".to_vec();
        for line in [
            "0 0 0 0 0 0 0 0 1",
            "0 0 0 0 0 0 0 0 0",
            "0 0 0 0 0 0 0 0 0",
            "0 1 2 3 4 5 6 7 8",
            "-1 -1 -1 -1 -1 -1 -1 -1 7",
            "10 11 12 13 14 15 16 17 18",
            "0 0 0 0 0 0 0 0 5",
        ] {
            text.extend_from_slice(line.as_bytes());
            text.push(b'\n');
        }
        let h = parse(&text).unwrap();
        let c = h.compression.unwrap();
        assert_eq!(c.parameter, 90);
        assert_eq!(c.transforms[8], 1);
        assert_eq!(c.reference[8], 7);
        assert_eq!(c.compressed_size[0], 10);
        assert_eq!(c.side_info_size[8], 5);
        assert_eq!(h.body_offset as usize, text.len());
    }

    #[test]
    fn probe_wants_both_lines() {
        assert_eq!(probe_format(b"PTM_1.2\r\nPTM_FORMAT_RGB \nxx"), Some("PTM_FORMAT_RGB"));
        assert_eq!(probe_format(b"#HSH1.2\r\n3\r\n"), None);
        assert_eq!(probe_format(b"PTM_1.2"), None);
    }
}
