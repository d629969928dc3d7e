//! HP Polynomial Texture Map files (`.ptm`): the header shared by every variant, and one
//! module per body encoding.

pub mod header;
pub mod jpeg;
pub mod raw;
pub mod raw_write;

pub use header::{CompressionHeader, PtmHeader, parse_header, probe_format};
