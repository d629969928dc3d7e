//! Reading a format's binary body, shared by every reader: the refusal of a body the input
//! cannot hold ([`ReadContext::check_body`]), exact reads that name what was cut short, and
//! little-endian float arrays.
//!
//! The check is made before anything is allocated for the body, so a short file claiming a
//! large size costs nothing. For an input whose length is unknown (a stream), it passes, and
//! the readers grow their buffers only as bytes arrive.

use std::io::BufRead;

use crate::{ReadContext, ReadError, ReadErrorKind};

impl ReadContext<'_> {
    /// Refuses `what`, `expected` bytes from byte `offset`, when the input is known to be
    /// shorter; the error says how many bytes are there.
    pub fn check_body(&self, what: &str, offset: u64, expected: u64) -> Result<(), ReadError> {
        match self.input_len {
            Some(len) if len.saturating_sub(offset) < expected => Err(self.error(ReadErrorKind::Truncated {
                what: what.to_owned(),
                offset,
                expected,
                found: len.saturating_sub(offset),
            })),
            _ => Ok(()),
        }
    }
}

/// Fills `buf` from `input`, or says how much of `what` (at byte `offset`) was there.
pub(crate) fn read_exactly(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    buf: &mut [u8],
    what: &str,
    offset: u64,
) -> Result<(), ReadError> {
    let mut filled = 0;
    while filled < buf.len() {
        match input.read(&mut buf[filled..]) {
            Ok(0) => {
                return Err(ctx.error(ReadErrorKind::Truncated {
                    what: what.to_owned(),
                    offset,
                    expected: buf.len() as u64,
                    found: filled as u64,
                }));
            }
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(ctx.error(e.into())),
        }
    }
    Ok(())
}

/// Reads `n` little-endian f32 values, refusing any that is not finite.
pub(crate) fn read_f32s(
    input: &mut dyn BufRead,
    ctx: &ReadContext<'_>,
    n: usize,
    what: &str,
    offset: u64,
) -> Result<Vec<f32>, ReadError> {
    let mut bytes = vec![0u8; n * 4];
    read_exactly(input, ctx, &mut bytes, what, offset)?;
    let values: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(ctx.error(ReadErrorKind::Corrupt {
            offset: Some(offset + 4 * k as u64),
            problem: format!("{what}: value {k} is not a finite number"),
        }));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Limits;

    #[test]
    fn a_body_longer_than_the_input_is_refused_with_the_figures() {
        let ctx = ReadContext::new("f.ptm", Limits::default()).with_input_len(100);
        ctx.check_body("the body", 40, 60).unwrap();
        let err = ctx.check_body("the body", 40, 61).unwrap_err();
        match err.kind {
            ReadErrorKind::Truncated { offset: 40, expected: 61, found: 60, .. } => {}
            other => panic!("{other:?}"),
        }
        assert!(ReadContext::new("stream", Limits::default()).check_body("the body", 0, u64::MAX).is_ok());
    }

    #[test]
    fn short_reads_and_non_finite_floats_are_named() {
        let ctx = ReadContext::new("f.rti", Limits::default());
        let mut short: &[u8] = &[0, 0, 128, 63, 0, 0];
        match read_f32s(&mut short, &ctx, 2, "the scales", 10).unwrap_err().kind {
            ReadErrorKind::Truncated { expected: 8, found: 6, offset: 10, .. } => {}
            other => panic!("{other:?}"),
        }
        let nan = f32::NAN.to_le_bytes();
        let mut bytes: &[u8] = &[0, 0, 128, 63, nan[0], nan[1], nan[2], nan[3]];
        let err = read_f32s(&mut bytes, &ctx, 2, "the scales", 10).unwrap_err().to_string();
        assert!(err.contains("at byte offset 14: the scales: value 1 is not a finite number"), "{err}");
    }
}
