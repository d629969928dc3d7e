//! RTIViewer's `.hsh` files (docs/formats.md §3.4): `#` comment lines, then a binary header of
//! four little-endian int32 (width, height, bands, order), `order²` f32 minima and `order²` f32
//! maxima, then the same body as `.rti` (rows top-down, each pixel `R[terms] G[terms] B[terms]`).
//! A value is min + byte / 255 · (max − min), so scale = max − min and bias = min in
//! [`Quantisation::unit`](ptm_core::Quantisation::unit) terms. RTIViewer ignores the band count and always reads three bands;
//! so does this reader.
//!
//! `read.rs` holds the reader and `write.rs` the writer; the body they share with `.rti` is in
//! [`crate::hsh_body`].

mod read;
mod write;

pub use read::HshReader;
pub use write::HshWriter;

/// The longest comment line accepted.
const MAX_COMMENT: u64 = 64 * 1024;

/// The largest width or height the probe believes, to tell the binary header from other data.
const PROBE_MAX_SIDE: i32 = 1 << 20;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FormatReader, FormatWriter, Limits, ReadContext, ReadError, ReadErrorKind, WriteOptions};
    use ptm_core::{Basis, Layout, ReflectanceMap};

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
