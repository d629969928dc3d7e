//! The `.hsh` reader: comment lines, the binary header, minima and maxima, then the body
//! shared with `.rti`.

use std::io::{BufRead, Read};

use ptm_core::{Basis, Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};

use super::{MAX_COMMENT, PROBE_MAX_SIDE, after_comments, le_i32s};
use crate::body::{read_exactly, read_f32s};
use crate::hsh_body::{note_trailer, read_interleaved};
use crate::{FormatReader, ReadContext, ReadError, ReadErrorKind};

/// Reads `.hsh` files.
pub struct HshReader;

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
        let end = offset + coefficients.iter().map(|p| p.len() as u64).sum::<u64>();
        note_trailer(input, ctx, end, &mut details)?;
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
