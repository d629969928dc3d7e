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

pub mod convert;
mod error;
mod header_lines;
pub mod hsh;
pub mod ptm;
mod registry;
pub mod relight;
pub mod rti;

pub use error::{ReadError, ReadErrorKind, WriteError, WriteErrorKind};
pub use registry::{
    FormatReader, FormatWriter, Limits, Loaded, PROBE_LEN, Progress, ReadContext, Registry, WriteOptions, open, read,
};

/// Adds every built-in reader and writer, in the order they are asked.
fn register_builtins(registry: &mut Registry) {
    registry.add_reader(Box::new(ptm::raw::RawPtmReader));
    registry.add_writer(Box::new(ptm::raw_write::RawPtmWriter::LRGB));
    registry.add_writer(Box::new(ptm::raw_write::RawPtmWriter::RGB));
    registry.add_reader(Box::new(ptm::jpeg::JpegPtmReader));
    registry.add_reader(Box::new(ptm::jpeg::RefusedPtmReader));
    registry.add_writer(Box::new(ptm::jpeg::JpegPtmWriter::LRGB));
    registry.add_writer(Box::new(ptm::jpeg::JpegPtmWriter::RGB));
    registry.add_reader(Box::new(rti::RtiReader));
    registry.add_reader(Box::new(hsh::HshReader));
    registry.add_reader(Box::new(relight::RelightReader));
    registry.add_writer(Box::new(rti::RtiWriter));
    registry.add_writer(Box::new(hsh::HshWriter));
    registry.add_writer(Box::new(relight::RelightWriter));
    let _ = registry;
}
