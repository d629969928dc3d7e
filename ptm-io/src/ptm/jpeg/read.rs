//! The reader of JPEG-compressed PTMs: the body's streams and side information are read whole
//! (bounded by the header's sizes and the file's length), decoded on all cores, then rebuilt.

use std::io::{BufRead, Read};

use ptm_core::{Basis, Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;

use super::rebuild::RebuildPlan;
use super::{JPEG_LRGB, JPEG_RGB, for_each_plane};
use crate::ptm::header::{CompressionHeader, PtmHeader, parse_header, probe_format};
use crate::{FormatReader, ReadContext, ReadError, ReadErrorKind};

/// Formats that are known but that no reader implements, with the reason given to the user.
const REFUSED: [(&str, &str); 4] = [
    (
        "PTM_FORMAT_JPEGLS_RGB",
        "its planes are JPEG-LS streams, for which there is no reference reader and no known sample file",
    ),
    (
        "PTM_FORMAT_JPEGLS_LRGB",
        "its planes are JPEG-LS streams, for which there is no reference reader and no known sample file",
    ),
    ("PTM_FORMAT_PTM_LUT", "the layout of its colour lookup table is not documented by any reader or writer"),
    (
        "PTM_FORMAT_PTM_C_LUT",
        "the layout of its compressed colour lookup table is not documented by any reader or writer",
    ),
];

/// Reads `PTM_FORMAT_JPEG_LRGB` and `PTM_FORMAT_JPEG_RGB`.
#[derive(Clone, Copy, Debug, Default)]
pub struct JpegPtmReader;

/// Takes the PTM formats no reader implements (`PTM_FORMAT_JPEGLS_*`, `PTM_FORMAT_PTM_LUT`,
/// `PTM_FORMAT_PTM_C_LUT`), so that the user learns why instead of "unknown format".
#[derive(Clone, Copy, Debug, Default)]
pub struct RefusedPtmReader;

impl FormatReader for RefusedPtmReader {
    fn name(&self) -> &'static str {
        "PTM (formats without a reference reader)"
    }

    fn signatures(&self) -> Vec<String> {
        Vec::new()
    }

    fn probe(&self, head: &[u8]) -> bool {
        probe_format(head).is_some_and(|f| REFUSED.iter().any(|(name, _)| *name == f))
    }

    fn read(&self, input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let mut head = Vec::new();
        input.take(crate::PROBE_LEN as u64).read_to_end(&mut head).map_err(|e| ctx.error(e.into()))?;
        let format = probe_format(&head).unwrap_or_default();
        let reason = REFUSED.iter().find(|(name, _)| *name == format).map_or("not a refused format", |(_, r)| r);
        Err(ctx.error(ReadErrorKind::Unsupported { format: format.to_owned(), reason: reason.to_owned() }))
    }
}

impl FormatReader for JpegPtmReader {
    fn name(&self) -> &'static str {
        "PTM (JPEG-compressed)"
    }

    fn signatures(&self) -> Vec<String> {
        vec![format!("PTM_1.2 {JPEG_LRGB}"), format!("PTM_1.2 {JPEG_RGB}")]
    }

    fn probe(&self, head: &[u8]) -> bool {
        probe_format(head).is_some_and(|f| f == JPEG_LRGB || f == JPEG_RGB)
    }

    fn read(&self, input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let header = parse_header(input, ctx)?;
        let layout = match header.format.as_str() {
            JPEG_LRGB => Layout::Lrgb,
            JPEG_RGB => Layout::Rgb,
            other => {
                return Err(ctx.error(ReadErrorKind::Unsupported {
                    format: other.to_owned(),
                    reason: "not a JPEG-compressed PTM".into(),
                }));
            }
        };
        let compression = header.compression.as_ref().ok_or_else(|| {
            ctx.error(ReadErrorKind::Corrupt { offset: None, problem: "the compression header is missing".into() })
        })?;
        let plan = RebuildPlan::from_header(&header.format, compression).map_err(|k| ctx.error(k))?;
        let body = read_body(input, ctx, &header, &plan)?;
        ctx.report(1, 3);

        let (width, height) = (header.width, header.height);
        let streams: Vec<&[u8]> = plan.planes.iter().map(|p| &body[p.stream.clone()]).collect();
        // Each plane is flipped top-down as soon as it is decoded, on the same thread.
        let decoded = for_each_plane(&streams, |i, stream| {
            let mut plane = decode_plane(stream, width, height).map_err(|problem| ReadErrorKind::Corrupt {
                offset: Some(header.body_offset + plan.planes[i].stream.start as u64),
                problem: format!("the JPEG stream of plane {i} ({}): {problem}", plane_label(layout, i)),
            })?;
            flip_rows(&mut plane, width as usize);
            Ok(plane)
        });
        let mut planes = decoded.into_iter().collect::<Result<Vec<_>, _>>().map_err(|k| ctx.error(k))?;
        ctx.report(2, 3);

        let side: Vec<&[u8]> = plan.planes.iter().map(|p| &body[p.side_info.clone()]).collect();
        let ignored = plan.rebuild(&mut planes, &side, width as usize);
        if ignored > 0 {
            ctx.warn(format!(
                "{ignored} side-information records point past the last pixel ({} × {}) and were ignored",
                width, height
            ));
        }
        ctx.report(3, 3);

        let (coefficients, albedo) = match layout {
            Layout::Lrgb => {
                let albedo = planes.split_off(6);
                (planes, albedo)
            }
            // Plane i is colour i / 6, coefficient i % 6, which is the model's channel-major index.
            _ => (planes, Vec::new()),
        };
        let source = SourceInfo {
            format: header.format.clone(),
            version: header.version.clone(),
            details: compression_details(compression),
        };
        ReflectanceMap::new(MapParts {
            width,
            height,
            basis: Basis::Ptm,
            layout,
            quantisation: Quantisation::ptm(header.scale.to_vec(), header.bias.to_vec()),
            coefficients,
            albedo,
            source,
        })
        .map_err(|e| ctx.error(e.into()))
    }
}

/// What plane `i` holds, for messages: "a3", or "R" / "R a3".
fn plane_label(layout: Layout, i: usize) -> String {
    const COLOURS: [&str; 3] = ["R", "G", "B"];
    match layout {
        Layout::Lrgb if i >= 6 => COLOURS[i - 6].to_owned(),
        Layout::Rgb => format!("{} a{}", COLOURS[i / 6], i % 6),
        _ => format!("a{i}"),
    }
}

/// Reads exactly the body the header announces. The buffer grows only as bytes arrive, so a
/// header claiming a huge size allocates no more than the file holds.
fn read_body(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    header: &PtmHeader,
    plan: &RebuildPlan,
) -> Result<Vec<u8>, ReadError> {
    let total = plan.body_len();
    // Refused before reading when the file is known to be shorter than the header's sizes, so a
    // header claiming gigabytes reads nothing; a stream is read only as far as the sizes say.
    let present = ctx.input_len.map(|len| len.saturating_sub(header.body_offset));
    let mut body = Vec::new();
    if present.is_none_or(|p| p >= total as u64) {
        input.take(total as u64).read_to_end(&mut body).map_err(|e| ctx.error(e.into()))?;
    }
    if body.len() < total {
        let found = present.map_or(body.len(), |p| p.min(total as u64) as usize);
        let (what, range) = plan
            .planes
            .iter()
            .enumerate()
            .flat_map(|(i, p)| {
                [
                    (format!("the JPEG stream of plane {i}"), p.stream.clone()),
                    (format!("the side information of plane {i}"), p.side_info.clone()),
                ]
            })
            .find(|(_, r)| r.end > found)
            .expect("a part ends past the bytes found, since the parts add up to the total");
        return Err(ctx.error(ReadErrorKind::Truncated {
            what,
            offset: header.body_offset + range.start as u64,
            expected: range.len() as u64,
            found: found.saturating_sub(range.start) as u64,
        }));
    }
    Ok(body)
}

/// Decodes one plane: a grayscale JPEG of exactly `width` × `height`, returned in its own
/// scanline order (for a PTM, bottom row first). The error says what is wrong with the stream.
pub fn decode_plane(stream: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    // Strict mode turns truncated or corrupt entropy data into errors instead of grey fill.
    let options = DecoderOptions::default()
        .set_strict_mode(true)
        .jpeg_set_out_colorspace(ColorSpace::Luma)
        .set_max_width(usize::from(u16::MAX))
        .set_max_height(usize::from(u16::MAX));
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(stream), options);
    // A decoder bug on hostile input must become an error, not take the program down.
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<Vec<u8>, String> {
        decoder.decode_headers().map_err(|e| format!("not a valid JPEG: {e}"))?;
        let info = decoder.info().ok_or("the JPEG headers could not be read")?;
        if info.components != 1 {
            return Err(format!("it has {} colour components; a PTM plane must be grayscale (1)", info.components));
        }
        if (u32::from(info.width), u32::from(info.height)) != (width, height) {
            return Err(format!(
                "it is {} × {} pixels, but the header says {width} × {height}",
                info.width, info.height
            ));
        }
        let mut plane = vec![0u8; width as usize * height as usize];
        decoder.decode_into(&mut plane).map_err(|e| format!("corrupt JPEG data: {e}"))?;
        Ok(plane)
    }));
    decoded.unwrap_or_else(|_| Err("the JPEG decoder failed on this stream".into()))
}

/// Reverses the row order of a plane in place (bottom-up file order ↔ top-down model order).
fn flip_rows(plane: &mut [u8], width: usize) {
    let height = plane.len() / width;
    for y in 0..height / 2 {
        let (top, bottom) = plane.split_at_mut((height - 1 - y) * width);
        top[y * width..(y + 1) * width].swap_with_slice(&mut bottom[..width]);
    }
}

/// The compression fields as label/value pairs for `ptm info`.
fn compression_details(c: &CompressionHeader) -> Vec<(String, String)> {
    let list = |v: &[i64]| v.iter().map(i64::to_string).collect::<Vec<_>>().join(" ");
    vec![
        ("JPEG quality".into(), c.parameter.to_string()),
        ("transforms".into(), list(&c.transforms)),
        ("motion x".into(), list(&c.motion_x)),
        ("motion y".into(), list(&c.motion_y)),
        ("order".into(), list(&c.order)),
        ("references".into(), list(&c.reference)),
        ("JPEG sizes".into(), list(&c.compressed_size)),
        ("side info".into(), list(&c.side_info_size)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flip_rows_reverses_rows_for_odd_and_even_heights() {
        let mut p: Vec<u8> = (0..6).collect();
        flip_rows(&mut p, 2);
        assert_eq!(p, [4, 5, 2, 3, 0, 1]);
        let mut p: Vec<u8> = (0..8).collect();
        flip_rows(&mut p, 4);
        assert_eq!(p, [4, 5, 6, 7, 0, 1, 2, 3]);
    }

    #[test]
    fn plane_labels_follow_the_plane_mapping() {
        assert_eq!(plane_label(Layout::Lrgb, 3), "a3");
        assert_eq!(plane_label(Layout::Lrgb, 7), "G");
        assert_eq!(plane_label(Layout::Rgb, 13), "B a1");
    }

    #[test]
    fn decode_plane_refuses_garbage_colour_and_wrong_size() {
        assert!(decode_plane(b"not a jpeg", 8, 5).unwrap_err().contains("not a valid JPEG"));
        let rgb = super::super::write::encode_test_image(8, 5, image::ExtendedColorType::Rgb8);
        assert!(decode_plane(&rgb, 8, 5).unwrap_err().contains("3 colour components"));
        let grey = super::super::write::encode_test_image(8, 5, image::ExtendedColorType::L8);
        assert!(decode_plane(&grey, 8, 6).unwrap_err().contains("8 × 5 pixels, but the header says 8 × 6"));
        assert_eq!(decode_plane(&grey, 8, 5).unwrap().len(), 40);
    }

    #[test]
    fn refused_formats_say_why() {
        let reader = RefusedPtmReader;
        let file = b"PTM_1.2\nPTM_FORMAT_JPEGLS_LRGB\n8\n5\n";
        assert!(reader.probe(file));
        assert!(!reader.probe(b"PTM_1.2\nPTM_FORMAT_JPEG_LRGB\n"));
        let mut ctx = ReadContext::new("x.ptm", crate::Limits::default());
        let e = reader.read(&mut &file[..], &mut ctx).unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::Unsupported { .. }));
        assert!(e.to_string().contains("PTM_FORMAT_JPEGLS_LRGB is not supported: its planes are JPEG-LS"), "{e}");
    }
}
