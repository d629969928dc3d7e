//! HP Polynomial Texture Map files (`.ptm`): the header shared by every variant, and one
//! module per body encoding (`raw`, `jpeg`), each with its `read.rs` and `write.rs`.

pub mod header;
pub mod jpeg;
pub mod raw;

pub use header::{CompressionHeader, PtmHeader, parse_header, probe_format};
