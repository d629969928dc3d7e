//! The `.rti` reader: the header, the scales and biases, then the shared interleaved body.

use std::io::BufRead;

use ptm_core::{Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};

use super::parse_header;
use crate::body::read_f32s;
use crate::hsh_body::{note_trailer, read_interleaved};
use crate::{FormatReader, ReadContext, ReadError};

/// Reads Universal RTI files of the HSH type.
pub struct RtiReader;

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
        let end = offset + coefficients.iter().map(|p| p.len() as u64).sum::<u64>();
        note_trailer(input, ctx, end, &mut details)?;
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
