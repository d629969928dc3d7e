//! Errors of the data model.

use thiserror::Error;

use crate::Basis;

/// Why a set of parts does not make a valid [`crate::ReflectanceMap`].
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ModelError {
    /// Width or height is zero.
    #[error("the map is empty ({width} × {height})")]
    EmptySize {
        /// Pixels per row.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// The pixel count does not fit in memory addresses.
    #[error("{width} × {height} pixels do not fit in memory")]
    TooLarge {
        /// Pixels per row.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// A basis that does not exist (HSH order outside 1..=4).
    #[error("unsupported basis {0:?}")]
    InvalidBasis(Basis),
    /// Scale or bias do not have one entry per term.
    #[error("expected {expected} scale and bias values, found {scale} scales and {bias} biases")]
    QuantisationLength {
        /// Terms of the basis.
        expected: usize,
        /// Scales given.
        scale: usize,
        /// Biases given.
        bias: usize,
    },
    /// A scale or bias is infinite or NaN.
    #[error("scale or bias of term {term} is not a finite number")]
    NonFiniteQuantisation {
        /// The term.
        term: usize,
    },
    /// The wrong number of planes.
    #[error("expected {expected} {what} planes, found {found}")]
    PlaneCount {
        /// "coefficient" or "colour".
        what: &'static str,
        /// Planes the layout needs.
        expected: usize,
        /// Planes given.
        found: usize,
    },
    /// The light weights of a sampled basis do not fit the map or are not numbers.
    #[error("sampled basis: {0}")]
    Sampled(String),
    /// A plane of the wrong length.
    #[error("plane {index} holds {found} bytes, expected {expected} (one per pixel)")]
    PlaneSize {
        /// Index among coefficient planes then colour planes.
        index: usize,
        /// width · height.
        expected: usize,
        /// Its length.
        found: usize,
    },
}
