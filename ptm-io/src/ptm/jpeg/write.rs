//! Writers of `PTM_FORMAT_JPEG_LRGB` and `PTM_FORMAT_JPEG_RGB`: plain planes (no prediction,
//! no side information), each a baseline grayscale JPEG, bottom row first, in the header layout
//! every reader accepts (Pera's and relight's, docs/formats.md §1.5 "Writer output examples").

use std::fmt::Write as _;
use std::io::Write;

use image::ExtendedColorType;
use image::codecs::jpeg::JpegEncoder;
use ptm_core::{Layout, ReflectanceMap};

use super::{JPEG_LRGB, JPEG_RGB, for_each_plane};
use crate::{FormatWriter, WriteErrorKind, WriteOptions};

/// Writes a PTM map as `PTM_FORMAT_JPEG_LRGB` ([`JpegPtmWriter::LRGB`]) or
/// `PTM_FORMAT_JPEG_RGB` ([`JpegPtmWriter::RGB`]).
#[derive(Clone, Copy, Debug)]
pub struct JpegPtmWriter {
    layout: Layout,
}

impl JpegPtmWriter {
    /// The `JPEG_LRGB` writer: 9 planes (a0..a5, R, G, B).
    pub const LRGB: Self = Self { layout: Layout::Lrgb };
    /// The `JPEG_RGB` writer: 18 planes (colour i / 6, coefficient i % 6).
    pub const RGB: Self = Self { layout: Layout::Rgb };

    fn format(&self) -> &'static str {
        if self.layout == Layout::Lrgb { JPEG_LRGB } else { JPEG_RGB }
    }

    fn incompatible(&self, map: &ReflectanceMap, reason: impl Into<String>) -> WriteErrorKind {
        WriteErrorKind::Incompatible {
            what: format!("{} {}", map.basis().label(), map.layout().name()),
            format: self.format().to_owned(),
            reason: reason.into(),
        }
    }
}

impl FormatWriter for JpegPtmWriter {
    fn name(&self) -> &'static str {
        if self.layout == Layout::Lrgb { "JPEG_LRGB" } else { "JPEG_RGB" }
    }

    fn description(&self) -> &'static str {
        if self.layout == Layout::Lrgb {
            "HP PTM, LRGB, each of the 9 planes a grayscale JPEG (PTM_FORMAT_JPEG_LRGB)"
        } else {
            "HP PTM, RGB, each of the 18 planes a grayscale JPEG (PTM_FORMAT_JPEG_RGB)"
        }
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, options: &WriteOptions) -> Result<(), WriteErrorKind> {
        // Another layout (or HSH-style scale and bias) goes through the shared conversion, as
        // for the raw writers; HSH maps are refused there.
        let converted =
            crate::convert::to_ptm_layout(map, self.layout).map_err(|e| self.incompatible(map, e.to_string()))?;
        let map: &ReflectanceMap = &converted;
        let q = map.quantisation();
        let quality = options.jpeg_quality;
        if !(1..=100).contains(&quality) {
            return Err(self.incompatible(map, format!("JPEG quality must be 1 to 100, not {quality}")));
        }
        let (width, height) = (map.width() as usize, map.height() as usize);
        let out_width = if options.crop_width_to_multiple_of_8 { width - width % 8 } else { width };
        if out_width == 0 {
            return Err(self.incompatible(map, format!("cropping {width} columns to a multiple of 8 leaves none")));
        }
        let limit = usize::from(u16::MAX);
        if out_width > limit || height > limit {
            return Err(self.incompatible(map, format!("JPEG planes are at most {limit} pixels on a side")));
        }

        let planes: Vec<&[u8]> = map.planes().iter().chain(map.albedo()).map(Vec::as_slice).collect();
        let streams = for_each_plane(&planes, |_, plane| {
            let file_order = crop_and_flip(plane, width, out_width);
            let mut jpeg = Vec::new();
            JpegEncoder::new_with_quality(&mut jpeg, quality)
                .encode(&file_order, out_width as u32, height as u32, ExtendedColorType::L8)
                .map(|()| jpeg)
                .map_err(|e| WriteErrorKind::Encode(e.to_string()))
        })
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;

        let n = planes.len();
        let repeat = |v: &str| vec![v; n].join(" ");
        let join = |values: &mut dyn Iterator<Item = String>| values.collect::<Vec<_>>().join(" ");
        let mut header = String::new();
        // Width and height on lines of their own, single spaces and no trailing space: RTIViewer
        // needs exactly that (docs/formats.md §1.2).
        let _ = writeln!(header, "PTM_1.2\n{}\n{out_width}\n{height}", self.format());
        let _ = writeln!(header, "{}", join(&mut q.scale(0).iter().map(f32::to_string)));
        let _ = writeln!(header, "{}", join(&mut q.bias(0).iter().map(f32::to_string)));
        let _ = writeln!(header, "{quality}");
        for _ in 0..3 {
            let _ = writeln!(header, "{}", repeat("0")); // transforms, motion x, motion y
        }
        let _ = writeln!(header, "{}", join(&mut (0..n).map(|i| i.to_string())));
        let _ = writeln!(header, "{}", repeat("-1"));
        let _ = writeln!(header, "{}", join(&mut streams.iter().map(|s| s.len().to_string())));
        let _ = writeln!(header, "{}", repeat("0"));
        out.write_all(header.as_bytes())?;
        for stream in &streams {
            out.write_all(stream)?;
        }
        Ok(())
    }
}

/// The leftmost `out_width` columns of a top-down plane, rows reversed into file order.
fn crop_and_flip(plane: &[u8], width: usize, out_width: usize) -> Vec<u8> {
    plane.chunks_exact(width).rev().flat_map(|row| &row[..out_width]).copied().collect()
}

/// A small JPEG of any colour type, for the decoder's tests.
#[cfg(test)]
pub(super) fn encode_test_image(width: u32, height: u32, colour: ExtendedColorType) -> Vec<u8> {
    let samples = width as usize * height as usize * usize::from(colour.channel_count());
    let pixels: Vec<u8> = (0..samples).map(|i| (i * 7 % 256) as u8).collect();
    let mut jpeg = Vec::new();
    JpegEncoder::new_with_quality(&mut jpeg, 90).encode(&pixels, width, height, colour).unwrap();
    jpeg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_and_flip_keeps_left_columns_bottom_row_first() {
        let plane: Vec<u8> = (0..12).collect(); // 4 × 3, top-down
        assert_eq!(crop_and_flip(&plane, 4, 4), [8, 9, 10, 11, 4, 5, 6, 7, 0, 1, 2, 3]);
        assert_eq!(crop_and_flip(&plane, 4, 2), [8, 9, 4, 5, 0, 1]);
    }
}
