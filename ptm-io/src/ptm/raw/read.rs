//! The reader of uncompressed PTMs (the layouts are in the [module doc](super)).
//!
//! Rows are stored bottom-up and the model is top-down, so file row r lands in model row
//! h − 1 − r. The body is streamed straight from the reader's buffer into the planes, a run of
//! whole rows at a time, de-interleaving each pixel: the file is never held in memory next to
//! the planes. Trailing bytes after the body are ignored, as every other reader does.

use std::io::BufRead;

use ptm_core::{Basis, Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};

use super::{LRGB, LUM, RGB, VERSION_INTERLEAVED, VERSION_PLANAR};
use crate::interleave::deinterleave;
use crate::ptm::header::{PtmHeader, parse_header, probe_format};
use crate::{FormatReader, ReadContext, ReadError, ReadErrorKind};

/// Coefficient bytes per pixel and colour channel.
const TERMS: usize = 6;

/// Reads `PTM_FORMAT_LRGB`, `PTM_FORMAT_RGB` and `PTM_FORMAT_LUM`, versions 1.1 and 1.2.
#[derive(Clone, Copy, Debug, Default)]
pub struct RawPtmReader;

/// How the body of one file is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Body {
    LrgbPlanar,
    LrgbInterleaved,
    Rgb,
    Lum,
}

impl Body {
    fn layout(self) -> Layout {
        match self {
            Body::LrgbPlanar | Body::LrgbInterleaved => Layout::Lrgb,
            Body::Rgb => Layout::Rgb,
            Body::Lum => Layout::Lum,
        }
    }

    fn bytes_per_pixel(self) -> u64 {
        match self {
            Body::LrgbPlanar | Body::LrgbInterleaved => 9,
            Body::Rgb => 18,
            Body::Lum => 6,
        }
    }

    fn description(self) -> &'static str {
        match self {
            Body::LrgbPlanar => "planar: w·h × 6 coefficient bytes, then w·h × 3 RGB bytes",
            Body::LrgbInterleaved => "interleaved: w·h × 9 bytes (a0..a5, R, G, B)",
            Body::Rgb => "three blocks R, G, B of w·h × 6 coefficient bytes",
            Body::Lum => "w·h × 6 coefficient bytes (experimental layout)",
        }
    }
}

impl FormatReader for RawPtmReader {
    fn name(&self) -> &'static str {
        "PTM (uncompressed)"
    }

    fn signatures(&self) -> Vec<String> {
        vec![
            format!("{VERSION_PLANAR} or {VERSION_INTERLEAVED} {LRGB}"),
            format!("{VERSION_PLANAR} or {VERSION_INTERLEAVED} {RGB}"),
            format!("{VERSION_PLANAR} or {VERSION_INTERLEAVED} {LUM} (experimental)"),
        ]
    }

    fn probe(&self, head: &[u8]) -> bool {
        matches!(probe_format(head), Some(LRGB | RGB | LUM))
    }

    fn read(&self, input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let header = parse_header(input, ctx)?;
        let body = body_of(&header, ctx)?;
        let pixels = ctx.check_size(u64::from(header.width), u64::from(header.height))?;
        let body_len = pixels as u64 * body.bytes_per_pixel();
        // A body that cannot be there is refused before the planes are allocated, so a short
        // file claiming a large size costs nothing.
        let what = format!("the {} body ({}×{}, {})", header.format, header.width, header.height, body.description());
        ctx.check_body(&what, header.body_offset, body_len)?;

        let mut body_reader = BodyReader::new(input, ctx, &header, body_len);
        let (coefficients, albedo) = match body {
            Body::LrgbPlanar => {
                let mut coefficients = new_planes::<TERMS>(pixels);
                let mut albedo = new_planes::<3>(pixels);
                body_reader.block("the coefficient block", slices(&mut coefficients))?;
                body_reader.block("the RGB block", slices(&mut albedo))?;
                (coefficients.into(), albedo.into())
            }
            Body::LrgbInterleaved => {
                let mut coefficients = new_planes::<TERMS>(pixels);
                let mut albedo = new_planes::<3>(pixels);
                let [a0, a1, a2, a3, a4, a5] = slices(&mut coefficients);
                let [r, g, b] = slices(&mut albedo);
                body_reader.block("the interleaved pixel block", [a0, a1, a2, a3, a4, a5, r, g, b])?;
                (coefficients.into(), albedo.into())
            }
            Body::Rgb => {
                let mut channels =
                    [new_planes::<TERMS>(pixels), new_planes::<TERMS>(pixels), new_planes::<TERMS>(pixels)];
                for (channel, what) in channels.iter_mut().zip(["the red block", "the green block", "the blue block"]) {
                    body_reader.block(what, slices(channel))?;
                }
                (channels.into_iter().flatten().collect(), Vec::new())
            }
            Body::Lum => {
                let mut coefficients = new_planes::<TERMS>(pixels);
                body_reader.block("the luminance block", slices(&mut coefficients))?;
                (coefficients.into(), Vec::new())
            }
        };

        let source = SourceInfo {
            format: header.format.clone(),
            version: header.version.clone(),
            details: vec![
                ("body".into(), body.description().into()),
                ("rows".into(), "stored bottom-up".into()),
                ("offset".into(), format!("body at byte {}, {body_len} bytes", header.body_offset)),
            ],
        };
        let parts = MapParts {
            width: header.width,
            height: header.height,
            basis: Basis::Ptm,
            layout: body.layout(),
            quantisation: Quantisation::ptm(header.scale.to_vec(), header.bias.to_vec()),
            coefficients,
            albedo,
            source,
        };
        ReflectanceMap::new(parts).map_err(|e| ctx.error(e.into()))
    }
}

/// Which body the header announces; unknown versions read as 1.1, with a warning.
fn body_of(header: &PtmHeader, ctx: &mut ReadContext<'_>) -> Result<Body, ReadError> {
    let planar = match header.version.as_str() {
        VERSION_PLANAR => true,
        VERSION_INTERLEAVED => false,
        other => {
            ctx.warn(format!(
                "unknown version \"{other}\": read as {VERSION_INTERLEAVED} (an LRGB body is then interleaved), \
                 as relight and webGLRtiMaker do"
            ));
            false
        }
    };
    match header.format.as_str() {
        LRGB if planar => Ok(Body::LrgbPlanar),
        LRGB => Ok(Body::LrgbInterleaved),
        RGB => Ok(Body::Rgb),
        LUM => {
            ctx.warn(format!("{LUM} is read with an experimental layout (6 bytes a pixel); no real file is known"));
            Ok(Body::Lum)
        }
        other => Err(ctx.error(ReadErrorKind::Unsupported {
            format: other.to_owned(),
            reason: "it is not an uncompressed PTM format".into(),
        })),
    }
}

/// `N` zeroed planes of `pixels` bytes. Zeroed allocations come from the OS untouched, so the
/// planes cost no extra pass over memory before the body is written into them.
fn new_planes<const N: usize>(pixels: usize) -> [Vec<u8>; N] {
    std::array::from_fn(|_| vec![0u8; pixels])
}

fn slices<const N: usize>(planes: &mut [Vec<u8>; N]) -> [&mut [u8]; N] {
    planes.each_mut().map(Vec::as_mut_slice)
}

/// Streams the blocks of one body into planes, keeping count of the byte offset for errors and
/// progress.
struct BodyReader<'i, 'c, 'a> {
    input: &'i mut dyn BufRead,
    ctx: &'c mut ReadContext<'a>,
    width: usize,
    height: usize,
    /// Byte offset of the next unread body byte, from the start of the file.
    offset: u64,
    body_start: u64,
    body_len: u64,
    /// A row that straddles the end of the input buffer is gathered here.
    straddling_row: Vec<u8>,
}

impl<'i, 'c, 'a> BodyReader<'i, 'c, 'a> {
    fn new(input: &'i mut dyn BufRead, ctx: &'c mut ReadContext<'a>, header: &PtmHeader, body_len: u64) -> Self {
        Self {
            input,
            ctx,
            width: header.width as usize,
            height: header.height as usize,
            offset: header.body_offset,
            body_start: header.body_offset,
            body_len,
            straddling_row: Vec::new(),
        }
    }

    /// Reads one block of w·h pixels of `S` bytes each, byte k of a pixel going to plane k.
    fn block<const S: usize>(&mut self, what: &str, mut planes: [&mut [u8]; S]) -> Result<(), ReadError> {
        let (width, height) = (self.width, self.height);
        let row_len = width * S;
        let block_start = self.offset;
        let mut file_row = 0;
        while file_row < height {
            let buffered = self.input.fill_buf().map_err(|e| self.ctx.error(e.into()))?;
            let whole_rows = (buffered.len() / row_len).min(height - file_row);
            if whole_rows > 0 {
                let run_len = whole_rows * row_len;
                scatter_rows(&buffered[..run_len], file_row, width, height, &mut planes);
                self.input.consume(run_len);
                file_row += whole_rows;
            } else {
                self.gather_straddling_row(what, block_start, (file_row * row_len) as u64, row_len)?;
                scatter_rows(&self.straddling_row, file_row, width, height, &mut planes);
                file_row += 1;
            }
            self.offset = block_start + (file_row * row_len) as u64;
            self.ctx.report(self.offset - self.body_start, self.body_len);
        }
        Ok(())
    }

    /// Collects one row from as many buffer refills as it takes.
    fn gather_straddling_row(
        &mut self,
        what: &str,
        block_start: u64,
        done_in_block: u64,
        row_len: usize,
    ) -> Result<(), ReadError> {
        self.straddling_row.clear();
        while self.straddling_row.len() < row_len {
            let buffered = self.input.fill_buf().map_err(|e| self.ctx.error(e.into()))?;
            if buffered.is_empty() {
                let found = done_in_block + self.straddling_row.len() as u64;
                return Err(self.truncated(what, block_start, found, row_len));
            }
            let take = buffered.len().min(row_len - self.straddling_row.len());
            self.straddling_row.extend_from_slice(&buffered[..take]);
            self.input.consume(take);
        }
        Ok(())
    }

    fn truncated(&self, what: &str, block_start: u64, found: u64, row_len: usize) -> ReadError {
        let pixel_len = row_len / self.width;
        self.ctx.error(ReadErrorKind::Truncated {
            what: format!("{what} ({}×{} pixels of {pixel_len} bytes)", self.width, self.height),
            offset: block_start,
            expected: (row_len * self.height) as u64,
            found,
        })
    }
}

/// De-interleaves whole file rows (`S` bytes a pixel) into the planes, flipping them top-down:
/// file row `first_file_row + i` becomes model row `height − 1 − first_file_row − i`.
fn scatter_rows<const S: usize>(
    rows: &[u8],
    first_file_row: usize,
    width: usize,
    height: usize,
    planes: &mut [&mut [u8]; S],
) {
    for (i, row) in rows.chunks_exact(width * S).enumerate() {
        let start = (height - 1 - first_file_row - i) * width;
        let mut outs = planes.each_mut().map(|p| &mut p[start..start + width]);
        deinterleave(row, &mut outs);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Limits, Registry};

    fn header(version: &str, format: &str, w: u32, h: u32) -> Vec<u8> {
        format!("{version}\n{format}\n{w}\n{h}\n1 1 1 1 1 1\n0 0 0 0 0 0\n").into_bytes()
    }

    fn read(bytes: &[u8]) -> Result<crate::Loaded, ReadError> {
        Registry::with_builtins().read_bytes(bytes, "test.ptm")
    }

    /// A reader that hands out at most `chunk` bytes per refill, to exercise rows that
    /// straddle buffer boundaries.
    struct Trickle<'b> {
        bytes: &'b [u8],
        chunk: usize,
    }

    impl std::io::Read for Trickle<'_> {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            let n = out.len().min(self.chunk).min(self.bytes.len());
            out[..n].copy_from_slice(&self.bytes[..n]);
            self.bytes = &self.bytes[n..];
            Ok(n)
        }
    }

    impl BufRead for Trickle<'_> {
        fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
            Ok(&self.bytes[..self.chunk.min(self.bytes.len())])
        }
        fn consume(&mut self, n: usize) {
            self.bytes = &self.bytes[n..];
        }
    }

    #[test]
    fn lrgb_1_2_is_planar_and_bottom_up() {
        // 2 × 2: pixel p of the file has coefficient bytes 10p..10p+5 and RGB 100+p, 110+p, 120+p.
        let mut file = header("PTM_1.2", LRGB, 2, 2);
        for p in 0..4u8 {
            file.extend((0..6).map(|k| 10 * p + k));
        }
        for p in 0..4u8 {
            file.extend([100 + p, 110 + p, 120 + p]);
        }
        let map = read(&file).unwrap().map;
        // File pixels 0, 1 are the bottom row (model row 1).
        assert_eq!(map.plane(0, 0), &[20, 30, 0, 10]);
        assert_eq!(map.plane(0, 5), &[25, 35, 5, 15]);
        assert_eq!(map.albedo()[0], [102, 103, 100, 101]);
        assert_eq!(map.albedo()[2], [122, 123, 120, 121]);
        assert_eq!(map.source().version, "PTM_1.2");
        assert_eq!(map.source().format, LRGB);
    }

    #[test]
    fn lrgb_1_1_and_unknown_versions_are_interleaved() {
        for version in ["PTM_1.1", "PTM_1.0"] {
            let mut file = header(version, LRGB, 1, 2);
            file.extend([1, 2, 3, 4, 5, 6, 7, 8, 9]);
            file.extend([11, 12, 13, 14, 15, 16, 17, 18, 19]);
            let loaded = read(&file).unwrap();
            assert_eq!(loaded.map.plane(0, 0), &[11, 1]);
            assert_eq!(loaded.map.plane(0, 5), &[16, 6]);
            assert_eq!(loaded.map.albedo()[2], [19, 9]);
            assert_eq!(loaded.warnings.is_empty(), version == "PTM_1.1", "{:?}", loaded.warnings);
        }
    }

    #[test]
    fn rgb_blocks_are_red_green_blue() {
        let mut file = header("PTM_1.2", RGB, 1, 1);
        file.extend(0..18u8);
        let map = read(&file).unwrap().map;
        assert_eq!(map.layout(), Layout::Rgb);
        for channel in 0..3 {
            for k in 0..6 {
                assert_eq!(map.plane(channel, k), &[(channel * 6 + k) as u8]);
            }
        }
    }

    #[test]
    fn lum_reads_six_bytes_a_pixel_with_a_warning() {
        let mut file = header("PTM_1.2", LUM, 2, 1);
        file.extend(0..12u8);
        let loaded = read(&file).unwrap();
        assert_eq!(loaded.map.layout(), Layout::Lum);
        assert_eq!(loaded.map.plane(0, 3), &[3, 9]);
        assert!(loaded.warnings.iter().any(|w| w.contains("experimental")));
    }

    #[test]
    fn rows_straddling_buffer_ends_read_the_same() {
        let (w, h) = (7u32, 5u32);
        let mut file = header("PTM_1.2", RGB, w, h);
        file.extend((0..18 * w * h).map(|i| (i * 31 % 251) as u8));
        let whole = read(&file).unwrap().map;
        for chunk in [1, 5, 17, 100] {
            let mut ctx = ReadContext::new("trickle.ptm", Limits::default());
            let map = RawPtmReader.read(&mut Trickle { bytes: &file, chunk }, &mut ctx).unwrap();
            assert_eq!(map.planes(), whole.planes(), "chunk {chunk}");
        }
    }

    #[test]
    fn short_body_names_the_block_and_offset() {
        let mut file = header("PTM_1.2", LRGB, 2, 2);
        let body_offset = file.len() as u64;
        file.extend([0u8; 24 + 5]);
        // Known length: refused before allocating, for the whole body.
        let e = read(&file).unwrap_err();
        match &e.kind {
            ReadErrorKind::Truncated { offset, expected, found, .. } => {
                assert_eq!((*offset, *expected, *found), (body_offset, 36, 29));
            }
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().starts_with("test.ptm: truncated: the PTM_FORMAT_LRGB body"), "{e}");
        // Unknown length: found while streaming, in the RGB block.
        let mut ctx = ReadContext::new("stream.ptm", Limits::default());
        let e = RawPtmReader.read(&mut Trickle { bytes: &file, chunk: 4 }, &mut ctx).unwrap_err();
        match &e.kind {
            ReadErrorKind::Truncated { what, offset, expected, found } => {
                assert!(what.starts_with("the RGB block"), "{what}");
                assert_eq!((*offset, *expected, *found), (body_offset + 24, 12, 5));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn trailing_bytes_are_ignored_and_body_starts_exactly_after_the_header() {
        // The body begins with bytes that look like white space; they are data.
        let mut file = header("PTM_1.2", LUM, 1, 1);
        file.extend([b'\n', b' ', b'\t', b'\r', 0x0b, 0x0c, 0xAA, 0xBB]);
        let map = read(&file).unwrap().map;
        let firsts: Vec<u8> = (0..6).map(|k| map.plane(0, k)[0]).collect();
        assert_eq!(firsts, [b'\n', b' ', b'\t', b'\r', 0x0b, 0x0c]);
    }

    #[test]
    fn progress_reaches_the_body_length() {
        let mut file = header("PTM_1.2", LRGB, 3, 2);
        file.extend([7u8; 54]);
        let last = std::sync::Mutex::new((0, 0));
        let progress = |done, total| *last.lock().unwrap() = (done, total);
        let ctx = ReadContext::new("p.ptm", Limits::default()).with_progress(&progress);
        Registry::with_builtins().read_from(&file[..], ctx).unwrap();
        assert_eq!(*last.lock().unwrap(), (54, 54));
    }
}
