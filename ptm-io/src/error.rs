//! Errors of reading and writing, grouped by concern. Every error names the file.

use thiserror::Error;

/// A failure to read a file: which file, and what went wrong where.
#[derive(Debug, Error)]
#[error("{file}: {kind}")]
pub struct ReadError {
    /// The file (path or name as given).
    pub file: String,
    /// What went wrong.
    pub kind: ReadErrorKind,
}

impl ReadError {
    /// An error about `file`.
    pub fn new(file: impl Into<String>, kind: ReadErrorKind) -> Self {
        Self { file: file.into(), kind }
    }
}

/// What went wrong while reading.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ReadErrorKind {
    /// The operating system could not read it.
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    /// The path is a FIFO, socket or device, refused before opening it: it could block or
    /// never end.
    #[error("is {what}, not a regular file: ptm reads files (or a Relight directory) only")]
    NotAFile {
        /// What it is, e.g. "a FIFO (named pipe)".
        what: String,
    },
    /// No reader takes this header.
    #[error("not a supported format (it starts with {found}); supported: {}", supported.join("; "))]
    UnknownFormat {
        /// The first line or bytes, quoted.
        found: String,
        /// What the registered readers take.
        supported: Vec<String>,
    },
    /// A known format that this project does not read, and why.
    #[error("{format} is not supported: {reason}")]
    Unsupported {
        /// The format string.
        format: String,
        /// Why.
        reason: String,
    },
    /// The header is malformed.
    #[error("header line {line}: {problem}")]
    Header {
        /// 1-based line number.
        line: usize,
        /// What is wrong there.
        problem: String,
    },
    /// The file ends before the data does.
    #[error("truncated: {what} needs {expected} bytes from byte offset {offset}, but only {found} are there")]
    Truncated {
        /// What was being read.
        what: String,
        /// Byte offset where it starts.
        offset: u64,
        /// Bytes needed.
        expected: u64,
        /// Bytes present.
        found: u64,
    },
    /// The dimensions exceed the configured limit (checked before allocating).
    #[error("{width} × {height} pixels exceed the limit of {limit} pixels (see Limits::max_pixels)")]
    TooLarge {
        /// Claimed width.
        width: u64,
        /// Claimed height.
        height: u64,
        /// The limit in force.
        limit: u64,
    },
    /// The data is inconsistent.
    #[error("{}{problem}", offset.map(|o| format!("at byte offset {o}: ")).unwrap_or_default())]
    Corrupt {
        /// Where, if known.
        offset: Option<u64>,
        /// What.
        problem: String,
    },
    /// The parts read do not make a valid map.
    #[error("invalid map: {0}")]
    Model(#[from] ptm_core::ModelError),
}

/// A failure to write a file.
#[derive(Debug, Error)]
#[error("{file}: {kind}")]
pub struct WriteError {
    /// The file being written.
    pub file: String,
    /// What went wrong.
    pub kind: WriteErrorKind,
}

impl WriteError {
    /// An error about `file`.
    pub fn new(file: impl Into<String>, kind: WriteErrorKind) -> Self {
        Self { file: file.into(), kind }
    }
}

/// What went wrong while writing.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum WriteErrorKind {
    /// The operating system could not write it.
    #[error("cannot write: {0}")]
    Io(#[from] std::io::Error),
    /// No writer of that name.
    #[error("no writer for format '{format}'; the writers are: {}", known.join(", "))]
    UnknownFormat {
        /// The name asked for.
        format: String,
        /// The names that exist.
        known: Vec<String>,
    },
    /// The writer cannot store this map (and no conversion applies).
    #[error("cannot write a {what} map as {format}: {reason}")]
    Incompatible {
        /// The map's kind.
        what: String,
        /// The target format.
        format: String,
        /// Why.
        reason: String,
    },
    /// An encoder failed.
    #[error("encoding failed: {0}")]
    Encode(String),
}
