//! Writers of uncompressed PTMs: `PTM_1.2` `PTM_FORMAT_LRGB` (planar) and `PTM_FORMAT_RGB`.
//!
//! The header is written the way HP's PTMfitter writes it (fixtures/ptmfitter-8x5): every item
//! on its own line (version, format, width, height, the six scales, the six biases), scale and
//! bias lines ending in a space, biases that are whole numbers written as integers. Strict
//! line-based readers (RTIViewer, relight, jpview: docs/formats.md §1.2) accept exactly that.
//! Numbers are written so that they read back to the same `f32`, so a read → write → read round
//! trip keeps every header value and every body byte.

use std::io::Write;

use ptm_core::{Layout, ReflectanceMap};

use super::{LRGB, RGB, VERSION_PLANAR};
use crate::convert::to_ptm_layout;
use crate::interleave::interleave;
use crate::{FormatWriter, WriteErrorKind, WriteOptions};

/// Writes a map as an uncompressed PTM, converting other layouts where that is meaningful
/// (see [`crate::convert`]).
#[derive(Clone, Copy, Debug)]
pub struct RawPtmWriter {
    layout: Layout,
}

impl RawPtmWriter {
    /// `PTM_1.2` `PTM_FORMAT_LRGB`: w·h × 6 coefficient bytes, then w·h × 3 RGB bytes.
    pub const LRGB: Self = Self { layout: Layout::Lrgb };
    /// `PTM_1.2` `PTM_FORMAT_RGB`: three blocks R, G, B of w·h × 6 coefficient bytes.
    pub const RGB: Self = Self { layout: Layout::Rgb };

    fn format(&self) -> &'static str {
        if self.layout == Layout::Lrgb { LRGB } else { RGB }
    }
}

impl FormatWriter for RawPtmWriter {
    fn name(&self) -> &'static str {
        self.layout.name()
    }

    fn description(&self) -> &'static str {
        if self.layout == Layout::Lrgb {
            "HP PTM 1.2, LRGB, uncompressed (9 bytes a pixel; RGB and LUM maps are converted)"
        } else {
            "HP PTM 1.2, RGB, uncompressed (18 bytes a pixel; LRGB and LUM maps are converted)"
        }
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, _options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let map = to_ptm_layout(map, self.layout).map_err(|e| WriteErrorKind::Incompatible {
            what: format!("{} {}", map.basis().label(), map.layout().name()),
            format: self.format().to_owned(),
            reason: e.to_string(),
        })?;
        write_header(out, self.format(), &map)?;
        let (width, height) = (map.width() as usize, map.height() as usize);
        let mut row = Vec::new();
        let planes = map.planes();
        match self.layout {
            Layout::Lrgb => {
                write_block(out, &slices::<6>(&planes[..6]), width, height, &mut row)?;
                write_block(out, &slices::<3>(map.albedo()), width, height, &mut row)?;
            }
            _ => {
                for channel in planes.chunks_exact(6) {
                    write_block(out, &slices::<6>(channel), width, height, &mut row)?;
                }
            }
        }
        Ok(())
    }
}

fn slices<const N: usize>(planes: &[Vec<u8>]) -> [&[u8]; N] {
    std::array::from_fn(|k| planes[k].as_slice())
}

/// The header, one item a line as HP's fitter writes it: version, format, width, height,
/// scales, biases.
fn write_header(out: &mut dyn Write, format: &str, map: &ReflectanceMap) -> std::io::Result<()> {
    let q = map.quantisation();
    let mut text = format!("{VERSION_PLANAR}\n{format}\n{}\n{}\n", map.width(), map.height());
    for &s in q.scale(0) {
        text.push_str(&scale_text(s));
        text.push(' ');
    }
    text.push('\n');
    for &b in q.bias(0) {
        text.push_str(&bias_text(b));
        text.push(' ');
    }
    text.push('\n');
    out.write_all(text.as_bytes())
}

/// HP's six decimals when they read back to the same number, else the shortest text that does.
fn scale_text(s: f32) -> String {
    let hp = format!("{s:.6}");
    if hp.parse::<f32>() == Ok(s) { hp } else { s.to_string() }
}

/// Whole numbers as integers (the spec's form, and what RTIViewer's `toInt` needs); anything
/// else as the shortest text that reads back to the same number.
fn bias_text(b: f32) -> String {
    if b.fract() == 0.0 && b.abs() < 16_777_216.0 { format!("{}", b as i64) } else { b.to_string() }
}

/// Writes w·h pixels of `S` bytes (byte k from plane k), bottom row first.
fn write_block<const S: usize>(
    out: &mut dyn Write,
    planes: &[&[u8]; S],
    width: usize,
    height: usize,
    row: &mut Vec<u8>,
) -> std::io::Result<()> {
    row.resize(width * S, 0);
    for y in (0..height).rev() {
        let start = y * width;
        let rows = planes.map(|p| &p[start..start + width]);
        interleave(&rows, row);
        out.write_all(row)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_core::{Basis, synthetic};

    fn written(map: &ReflectanceMap, writer: RawPtmWriter) -> Vec<u8> {
        let mut out = Vec::new();
        writer.write(map, &mut out, &WriteOptions::default()).unwrap();
        out
    }

    #[test]
    fn header_is_hp_style() {
        let map = synthetic::noise(3, 2, Basis::Ptm, Layout::Lrgb, 1).unwrap();
        let out = written(&map, RawPtmWriter::LRGB);
        let expected = "PTM_1.2\nPTM_FORMAT_LRGB\n3\n2\n0.500000 0.500000 0.500000 0.750000 0.750000 1.000000 \n\
                        128 128 128 128 128 0 \n";
        assert_eq!(&out[..expected.len()], expected.as_bytes());
        assert_eq!(out.len(), expected.len() + 9 * 6);
    }

    #[test]
    fn numbers_read_back_exactly() {
        for s in [0.563815f32, 1.0, 1e-7, 12345.679, 0.1, 3.0e9] {
            assert_eq!(scale_text(s).parse::<f32>(), Ok(s), "{s}");
        }
        assert_eq!(bias_text(-3044.0), "-3044");
        assert_eq!(bias_text(2.5), "2.5");
        assert_eq!(bias_text(0.0), "0");
    }

    #[test]
    fn rows_are_written_bottom_up() {
        let map = synthetic::noise(2, 3, Basis::Ptm, Layout::Rgb, 9).unwrap();
        let out = written(&map, RawPtmWriter::RGB);
        let body = &out[out.len() - 18 * 6..];
        // First stored pixel: bottom-left of the red block.
        let first: Vec<u8> = (0..6).map(|k| map.plane(0, k)[4]).collect();
        assert_eq!(&body[..6], &first[..]);
        // First pixel of the blue block.
        let blue: Vec<u8> = (0..6).map(|k| map.plane(2, k)[4]).collect();
        assert_eq!(&body[12 * 6..13 * 6], &blue[..]);
    }
}
