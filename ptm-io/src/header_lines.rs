//! Line-by-line reading of text headers (PTM and Universal RTI), keeping the line number and
//! byte offset for messages and for where the body starts.

use std::io::{BufRead, Read};

use crate::{ReadContext, ReadError, ReadErrorKind};

/// The longest header line accepted, so that a binary file is not read as one huge line.
pub(crate) const MAX_LINE: u64 = 64 * 1024;

/// Lines of a text header.
pub(crate) struct HeaderLines<'r, 'c, 'a> {
    input: &'r mut dyn BufRead,
    /// The file's context (name for messages, limits).
    pub ctx: &'c ReadContext<'a>,
    /// Lines read so far (1-based number of the last one).
    pub line: usize,
    /// Bytes read so far: after the last line, where the body would start.
    pub offset: u64,
    /// The format's name for messages ("PTM", "RTI").
    format: &'static str,
    buf: Vec<u8>,
}

impl<'r, 'c, 'a> HeaderLines<'r, 'c, 'a> {
    /// Reads the header of a `format` file from `input`'s first byte.
    pub fn new(input: &'r mut dyn BufRead, ctx: &'c ReadContext<'a>, format: &'static str) -> Self {
        Self { input, ctx, line: 0, offset: 0, format, buf: Vec::new() }
    }

    /// The next line without its ending (CR/LF, trailing spaces and tabs), or an error naming
    /// `wanted` when the file ends or the line is not text.
    pub fn next_line(&mut self, wanted: &str) -> Result<String, ReadError> {
        self.buf.clear();
        let n = Read::take(&mut *self.input, MAX_LINE)
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| self.ctx.error(e.into()))?;
        self.line += 1;
        if n == 0 {
            return Err(self.error(format!("the file ends where {wanted} should be")));
        }
        if self.buf.last() != Some(&b'\n') {
            let problem = if n as u64 >= MAX_LINE {
                format!("line is longer than {MAX_LINE} bytes: not a {} header", self.format)
            } else {
                format!("the file ends inside the header, where {wanted} should be")
            };
            return Err(self.error(problem));
        }
        self.offset += n as u64;
        let text = std::str::from_utf8(&self.buf).map_err(|_| self.error(format!("{wanted}: not text")))?;
        Ok(text.trim_end_matches(['\n', '\r', ' ', '\t']).to_owned())
    }

    /// A header error at the current line.
    pub fn error(&self, problem: String) -> ReadError {
        self.ctx.error(ReadErrorKind::Header { line: self.line, problem })
    }
}
