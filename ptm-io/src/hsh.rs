//! RTIViewer's `.hsh` files (docs/formats.md §3.4): `#` comment lines, then a binary header of
//! four little-endian int32 (width, height, bands, order), `order²` f32 minima and `order²` f32
//! maxima, then the same body as `.rti` (rows top-down, each pixel R[terms] G[terms] B[terms]).
//! A value is min + byte / 255 · (max − min), so scale = max − min and bias = min in
//! [`Quantisation::unit`] terms. RTIViewer ignores the band count and always reads three bands;
//! so does this reader.

use std::io::{BufRead, Read, Write};

use ptm_core::{Basis, Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};

use crate::rti::{UnitRgb, note_trailer, read_exactly, read_f32s, read_interleaved, write_interleaved};
use crate::{FormatReader, FormatWriter, ReadContext, ReadError, ReadErrorKind, WriteErrorKind, WriteOptions};

/// The longest comment line accepted.
const MAX_COMMENT: u64 = 64 * 1024;

/// The largest width or height the probe believes, to tell the binary header from other data.
const PROBE_MAX_SIDE: i32 = 1 << 20;

/// Reads `.hsh` files.
pub struct HshReader;

/// Writes HSH maps as `.hsh` files.
pub struct HshWriter;

/// Skips `#` comment lines at the start of `head`; returns the rest.
fn after_comments(mut head: &[u8]) -> Option<&[u8]> {
    while head.first() == Some(&b'#') {
        let end = head.iter().position(|&b| b == b'\n')?;
        head = &head[end + 1..];
    }
    Some(head)
}

fn le_i32s<const N: usize>(bytes: &[u8]) -> [i32; N] {
    std::array::from_fn(|i| i32::from_le_bytes([bytes[4 * i], bytes[4 * i + 1], bytes[4 * i + 2], bytes[4 * i + 3]]))
}

impl FormatReader for HshReader {
    fn name(&self) -> &'static str {
        "HSH (RTIViewer .hsh)"
    }

    fn signatures(&self) -> Vec<String> {
        vec!["RTIViewer .hsh: '#' comments, then binary int32 width, height, bands, order (1 to 4)".into()]
    }

    fn probe(&self, head: &[u8]) -> bool {
        let Some(rest) = after_comments(head) else { return false };
        if rest.len() < 16 {
            return false;
        }
        let [w, h, bands, order] = le_i32s::<4>(rest);
        (1..=PROBE_MAX_SIDE).contains(&w)
            && (1..=PROBE_MAX_SIDE).contains(&h)
            && (1..=4).contains(&bands)
            && (1..=4).contains(&order)
    }

    fn read(&self, input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let mut offset = 0u64;
        let mut comments = Vec::new();
        loop {
            let next = input.fill_buf().map_err(|e| ctx.error(e.into()))?;
            if next.first() != Some(&b'#') {
                break;
            }
            let mut line = Vec::new();
            let n =
                Read::take(&mut *input, MAX_COMMENT).read_until(b'\n', &mut line).map_err(|e| ctx.error(e.into()))?;
            if line.last() != Some(&b'\n') {
                return Err(ctx.error(ReadErrorKind::Corrupt {
                    offset: Some(offset),
                    problem: "a comment line does not end within 64 KiB (or the file ends in it)".into(),
                }));
            }
            comments.push(String::from_utf8_lossy(&line[1..]).trim().to_owned());
            offset += n as u64;
        }
        let mut fixed = [0u8; 16];
        read_exactly(input, ctx, &mut fixed, "the binary header (width, height, bands, order)", offset)?;
        let [w, h, bands, order] = le_i32s::<4>(&fixed);
        if w <= 0 || h <= 0 {
            return Err(ctx.error(ReadErrorKind::Corrupt {
                offset: Some(offset),
                problem: format!("the size must be positive, found {w} × {h}"),
            }));
        }
        ctx.check_size(w as u64, h as u64)?;
        if !(1..=4).contains(&order) {
            return Err(ctx.error(ReadErrorKind::Corrupt {
                offset: Some(offset + 12),
                problem: format!("HSH order {order} does not exist (orders are 1 to 4)"),
            }));
        }
        if bands != 3 {
            ctx.warn(format!("the header gives {bands} colour bands; three are read, as RTIViewer does"));
        }
        offset += 16;
        let terms = (order * order) as usize;
        let min = read_f32s(input, ctx, terms, "the minima", offset)?;
        offset += 4 * terms as u64;
        let max = read_f32s(input, ctx, terms, "the maxima", offset)?;
        offset += 4 * terms as u64;
        let coefficients = read_interleaved(input, ctx, (w as u32, h as u32), 3, terms, offset)?;
        let mut details = vec![
            ("order".into(), format!("{order} ({terms} terms per colour band)")),
            ("rows".into(), "top-down".into()),
        ];
        details.extend(comments.iter().map(|c| ("comment".to_owned(), c.clone())));
        note_trailer(input, ctx, &mut details)?;
        let scale = min.iter().zip(&max).map(|(lo, hi)| hi - lo).collect();
        ReflectanceMap::new(MapParts {
            width: w as u32,
            height: h as u32,
            basis: Basis::Hsh { order: order as u8 },
            layout: Layout::Rgb,
            quantisation: Quantisation::unit(scale, min),
            coefficients,
            albedo: Vec::new(),
            source: SourceInfo { format: "HSH (.hsh)".into(), version: String::new(), details },
        })
        .map_err(|e| ctx.error(e.into()))
    }
}

impl FormatWriter for HshWriter {
    fn name(&self) -> &'static str {
        "hsh"
    }

    fn description(&self) -> &'static str {
        "RTIViewer .hsh (binary header) with hemispherical harmonics (HSH maps only)"
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, _options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let hsh = UnitRgb::from_map(map, self.name())?;
        let order = (hsh.terms as f64).sqrt().round() as i32;
        out.write_all(b"#HSH written by ptm\n")?;
        for v in [map.width() as i32, map.height() as i32, 3, order] {
            out.write_all(&v.to_le_bytes())?;
        }
        let max: Vec<f32> = hsh.scale.iter().zip(&hsh.bias).map(|(s, b)| s + b).collect();
        for v in hsh.bias.iter().chain(&max) {
            out.write_all(&v.to_le_bytes())?;
        }
        write_interleaved(out, &hsh.planes, map.width(), map.height())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Limits;

    fn read(bytes: &[u8]) -> Result<ReflectanceMap, ReadError> {
        let mut ctx = ReadContext::new("test.hsh", Limits::default());
        HshReader.read(&mut &bytes[..], &mut ctx)
    }

    /// A 1 × 2 order-2 file built byte by byte from docs/formats.md §3.4.
    fn hand_made() -> Vec<u8> {
        let mut f = b"#comment one\n#two\n".to_vec();
        for v in [1i32, 2, 3, 2] {
            f.extend(v.to_le_bytes());
        }
        for v in [0.0f32, -1.0, 0.5, 0.0] {
            f.extend(v.to_le_bytes());
        }
        for v in [1.0f32, 1.0, 1.5, 2.0] {
            f.extend(v.to_le_bytes());
        }
        f.extend((0u8..24).map(|b| b * 10));
        f
    }

    #[test]
    fn hand_made_file_is_read() {
        let f = hand_made();
        assert!(HshReader.probe(&f));
        let map = read(&f).unwrap();
        assert_eq!((map.width(), map.height(), map.basis()), (1, 2, Basis::Hsh { order: 2 }));
        // Row 1, blue, term 1: byte index 12 + 8 + 1 = 21 → 210; value = −1 + 210/255 · 2.
        let mut c = [0.0; 4];
        map.coefficients_at(2, 0, 1, &mut c);
        assert!((c[1] / 255.0 - (-1.0 + 210.0 / 255.0 * 2.0)).abs() < 1e-5, "{c:?}");
        assert_eq!(map.source().details.iter().filter(|(k, _)| k == "comment").count(), 2);
    }

    #[test]
    fn writer_round_trips() {
        let map = ptm_core::synthetic::noise(3, 4, Basis::Hsh { order: 3 }, Layout::Rgb, 9).unwrap();
        let mut f = Vec::new();
        HshWriter.write(&map, &mut f, &WriteOptions::default()).unwrap();
        assert!(HshReader.probe(&f));
        let back = read(&f).unwrap();
        assert_eq!(back.planes(), map.planes());
        let l = ptm_core::Light::new(0.2, -0.6);
        for (a, b) in map.evaluate(2, 3, l).iter().zip(back.evaluate(2, 3, l)) {
            assert!((a - b).abs() < 1e-3);
        }
    }

    #[test]
    fn bad_headers_are_refused() {
        let mut f = hand_made();
        f[18 + 12] = 7;
        assert!(read(&f).unwrap_err().to_string().contains("HSH order 7"));
        let mut f = hand_made();
        f[18..22].copy_from_slice(&100_000i32.to_le_bytes());
        f[22..26].copy_from_slice(&100_000i32.to_le_bytes());
        assert!(matches!(read(&f).unwrap_err().kind, ReadErrorKind::TooLarge { .. }));
        assert!(read(b"#no end").is_err());
        assert!(!HshReader.probe(b"PTM_1.2\nPTM_FORMAT_LRGB\n8\n5\n"));
    }
}
