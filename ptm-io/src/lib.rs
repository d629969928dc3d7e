//! # ptm-io: readers and writers of ptm
//!
//! A [`Registry`] holds the readers and writers. A reader is chosen by what the file's first
//! bytes say ([`FormatReader::probe`]), never by its name; [`open`] and [`read`] use the
//! built-in registry. Every failure is a [`ReadError`] or [`WriteError`] that names the file,
//! the line or byte offset, and the problem; sizes are checked against [`Limits`] before
//! anything is allocated.
//!
//! Readers take any byte stream, so the same code serves files, memory (the web viewer) and
//! tests.
//!
//! Each format lives in its own module (`ptm::raw`, `ptm::jpeg`, `rti`, `hsh`, `relight`) with
//! its reader in `read.rs` and its writer in `write.rs`; what two formats share is a module
//! named for what it is (`body`, `hsh_body`, `interleave`), and the built-in list is
//! [`Registry::with_builtins`].
//!
//! Every file ptm writes goes through [`atomic`] ([`atomic::write_atomically`],
//! [`atomic::replace_directory`]): a failed or interrupted write leaves the old file as it was.
//! [`guard::refuse_overwrite`] is the check every command makes that its output is none of its
//! inputs. docs/safety.md states these guarantees.

pub mod atomic;
mod body;
pub mod convert;
mod error;
pub mod guard;
mod header_lines;
pub mod hsh;
mod hsh_body;
mod interleave;
pub mod ptm;
mod registry;
pub mod relight;
pub mod rti;

pub use error::{ReadError, ReadErrorKind, WriteError, WriteErrorKind};
pub use registry::{
    FormatReader, FormatWriter, Limits, Loaded, PROBE_LEN, Progress, ReadContext, Registry, WriteOptions, open, read,
};
