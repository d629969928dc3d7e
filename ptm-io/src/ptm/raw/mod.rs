//! Uncompressed PTM bodies: `PTM_FORMAT_LRGB`, `PTM_FORMAT_RGB` and (experimental)
//! `PTM_FORMAT_LUM` (docs/formats.md §1.1 and §1.4).
//!
//! | format | version | body |
//! |---|---|---|
//! | LRGB | `PTM_1.2` | planar: w·h × 6 coefficient bytes (a0..a5), then w·h × 3 RGB bytes |
//! | LRGB | `PTM_1.1`, any other | interleaved: w·h × 9 bytes (a0..a5, R, G, B) |
//! | RGB | any | three blocks R, G, B, each w·h × 6 coefficient bytes |
//! | LUM | any | w·h × 6 coefficient bytes (a layout chosen here; no real file is known) |
//!
//! `read.rs` holds the reader and `write.rs` the writer.

mod read;
mod write;

pub use read::RawPtmReader;
pub use write::RawPtmWriter;

/// The format line of uncompressed LRGB PTMs.
pub const LRGB: &str = "PTM_FORMAT_LRGB";
/// The format line of uncompressed RGB PTMs.
pub const RGB: &str = "PTM_FORMAT_RGB";
/// The format line of uncompressed luminance-only PTMs.
pub const LUM: &str = "PTM_FORMAT_LUM";

/// The version whose LRGB body is planar; every other version reads as interleaved.
pub const VERSION_PLANAR: &str = "PTM_1.2";
/// The older version whose LRGB body is interleaved.
pub const VERSION_INTERLEAVED: &str = "PTM_1.1";
