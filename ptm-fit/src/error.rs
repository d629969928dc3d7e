//! Errors of the fitter. Each names the file and the line, or the light and image, at fault.

use thiserror::Error;

/// Why a capture cannot be fitted.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FitError {
    /// The operating system could not read a file.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The light file is malformed.
    #[error("{file} line {line}: {problem}")]
    LightFile {
        /// The light file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong there.
        problem: String,
    },
    /// A photograph is missing or cannot be decoded.
    #[error("{file} (light file line {line}): {problem}")]
    Image {
        /// The image file.
        file: String,
        /// The light file line that names it (0 when it did not come from a light file).
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// The photographs do not all have the same size.
    #[error(
        "{file}: the image is {width} × {height}, but {first} is {first_width} × {first_height}; all photographs of a capture must have the same size"
    )]
    SizeMismatch {
        /// The image that differs.
        file: String,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// The first image.
        first: String,
        /// The first image's width.
        first_width: u32,
        /// The first image's height.
        first_height: u32,
    },
    /// Pixel data of the wrong length was handed to [`crate::Capture::new`].
    #[error("photograph {name}: {found} bytes of RGB pixels, but {width} × {height} needs {expected}")]
    PixelCount {
        /// The photograph.
        name: String,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// Bytes needed (3 per pixel).
        expected: usize,
        /// Bytes given.
        found: usize,
    },
    /// Too few lights are left for the fit.
    #[error("{count} lights are used for the fit, but the {basis} basis needs at least {needed}")]
    TooFewLights {
        /// Lights in the fit (after leaving images out).
        count: usize,
        /// The least number accepted.
        needed: usize,
        /// The basis' name.
        basis: String,
    },
    /// The lights do not determine every coefficient of the basis.
    #[error(
        "the {count} lights do not span the {basis} basis: the design matrix has condition number {condition:.3e} (the limit is {limit:.0e}); {hint}"
    )]
    Degenerate {
        /// The basis' name.
        basis: String,
        /// Lights in the fit.
        count: usize,
        /// σ_max / σ_min of the design matrix (infinite when rank deficient).
        condition: f64,
        /// The largest condition accepted.
        limit: f64,
        /// What usually causes it.
        hint: String,
    },
    /// A `--leave-out` entry names no image of the capture.
    #[error("leave-out '{0}' is neither an image name of the light file nor a position 1..={1}")]
    UnknownLeaveOut(String, usize),
    /// The colour layout cannot be fitted.
    #[error("cannot fit the {0} layout (LRGB and RGB can be fitted)")]
    UnsupportedLayout(&'static str),
    /// The basis is not one that exists.
    #[error("unsupported basis {0}")]
    UnsupportedBasis(String),
    /// The decoded photographs would not fit in the memory allowed.
    #[error(
        "the {photos} photographs of {width} × {height} need {} to decode and fit in memory{}, but {} may be used; free memory, fit fewer or smaller photographs, or set the budget with --memory BYTES",
        gigabytes(*needed),
        banded.map(|b| format!(" and at least {} band by band from a store on disk", gigabytes(b))).unwrap_or_default(),
        gigabytes(*budget)
    )]
    Memory {
        /// Photographs in the light file.
        photos: usize,
        /// Their width.
        width: u32,
        /// Their height.
        height: u32,
        /// Bytes needed in memory.
        needed: u64,
        /// Bytes the banded fit from a store on disk needs at least, when it was considered.
        banded: Option<u64>,
        /// Bytes allowed.
        budget: u64,
    },
    /// The row-band store of the decoded photographs (for captures larger than memory) could not
    /// be made, written or read.
    #[error(
        "{dir}: cannot {action} the temporary row-band store of the decoded photographs: {source}; free space there or choose another directory (ptm fit --store-dir DIR)"
    )]
    Store {
        /// The directory of the store.
        dir: String,
        /// "create", "write" or "read".
        action: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The lights could not be detected from the photographs.
    #[error("{file}: {problem}")]
    Detection {
        /// The photograph (or "the photographs").
        file: String,
        /// What went wrong.
        problem: String,
    },
    /// Photographs without a usable highlight, one message each.
    #[error("{} photograph(s) have no usable highlight:\n  {}", .0.len(), .0.join("\n  "))]
    Highlights(Vec<String>),
    /// The model refused the fitted parts (a bug if it happens).
    #[error("internal error building the map: {0}")]
    Model(#[from] ptm_core::ModelError),
}

/// Bytes as "1.23 GB" (10⁹), "123.4 MB" or "5400 bytes".
pub(crate) fn gigabytes(bytes: u64) -> String {
    match bytes {
        1_000_000_000.. => format!("{:.2} GB", bytes as f64 / 1e9),
        1_000_000.. => format!("{:.1} MB", bytes as f64 / 1e6),
        _ => format!("{bytes} bytes"),
    }
}
