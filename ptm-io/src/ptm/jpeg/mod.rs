//! JPEG-compressed PTMs: `PTM_FORMAT_JPEG_LRGB` (9 planes) and `PTM_FORMAT_JPEG_RGB` (18
//! planes), read and written (docs/formats.md §1.2, §1.5 and §6).
//!
//! The body holds, for each plane in index order, its baseline grayscale JPEG stream and then
//! its side information. Planes are rebuilt in the order the header's `order` line gives: a
//! plane may be predicted from an already rebuilt reference plane (optionally inverted,
//! 255 − R), its decoded residual added modulo 256, and side information then overwrites single
//! samples. Decoded scanline 0 is the bottom image row; the model is top-down.
//!
//! The formats that no reader anywhere implements (JPEG-LS, the LUT formats, motion
//! compensation) are refused with [`ReadErrorKind::Unsupported`](crate::ReadErrorKind::Unsupported) naming the reason.
//!
//! `read.rs` holds the reader (and the refusal of the formats nobody implements), `write.rs`
//! the writer, `rebuild.rs` the prediction and side information that rebuild the planes.

mod read;
mod rebuild;
mod write;

pub use read::{JpegPtmReader, RefusedPtmReader, decode_plane};
pub use write::JpegPtmWriter;

/// The format line of JPEG-compressed LRGB PTMs.
pub const JPEG_LRGB: &str = "PTM_FORMAT_JPEG_LRGB";
/// The format line of JPEG-compressed RGB PTMs.
pub const JPEG_RGB: &str = "PTM_FORMAT_JPEG_RGB";

/// Runs `f` on every plane, on all cores when the `parallel` feature is on.
fn for_each_plane<I, T, F>(items: &[I], f: F) -> Vec<T>
where
    I: Sync,
    T: Send,
    F: Fn(usize, &I) -> T + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter().enumerate().map(|(i, item)| f(i, item)).collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        items.iter().enumerate().map(|(i, item)| f(i, item)).collect()
    }
}
