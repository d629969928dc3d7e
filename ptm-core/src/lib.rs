//! # ptm-core: the data model of ptm
//!
//! A [`ReflectanceMap`] holds W × H per-pixel reflectance functions: coefficients of a
//! [`Basis`] (HP's PTM biquadratic, hemispherical or spherical harmonics, or a basis sampled at
//! light directions — Relight's RBF and bilinear PCA maps, whose weights live with the map as a
//! [`SampledBasis`]), in a [`Layout`] (LRGB, RGB or LUM). Coefficients stay quantised, as the
//! bytes and the scale and bias that the file holds, per term or per plane ([`Quantisation`]),
//! one plane per coefficient with rows top-down, so that a 4096² LRGB map takes 150 MB as on
//! disk and per-pixel loops read contiguous bytes.
//!
//! A [`Light`] is a direction (lu, lv) with lw derived. Evaluating a map under a light is a dot
//! product with its weights per colour channel ([`ReflectanceMap::weights`]);
//! [`Quantisation::fold`] folds each channel's scale and bias into those weights once per frame. [`ReflectanceMap::normals`] recovers surface normals once and caches
//! them.
//!
//! This crate does no I/O, draws nothing and knows no effects: readers live in `ptm-io`,
//! effects in `ptm-transforms`.
//!
//! ```
//! use ptm_core::{Basis, Layout, Light, MapParts, Quantisation, ReflectanceMap, SourceInfo};
//!
//! // A 1 × 1 LRGB map whose luminance is 200 · lu + 40 (scale 1, bias 0 on each term).
//! let mut coefficients = vec![vec![0u8]; 6];
//! coefficients[3] = vec![200];
//! coefficients[5] = vec![40];
//! let map = ReflectanceMap::new(MapParts {
//!     width: 1,
//!     height: 1,
//!     basis: Basis::Ptm,
//!     layout: Layout::Lrgb,
//!     quantisation: Quantisation::ptm(vec![1.0; 6], vec![0.0; 6]),
//!     coefficients,
//!     albedo: vec![vec![255], vec![128], vec![0]],
//!     source: SourceInfo::default(),
//! })?;
//! let [r, g, b] = map.evaluate(0, 0, Light::new(0.5, 0.0));
//! assert_eq!((r, b), (140.0, 0.0));
//! assert!((g - 140.0 * 128.0 / 255.0).abs() < 1e-3);
//! # Ok::<(), ptm_core::ModelError>(())
//! ```

mod basis;
mod error;
mod lanes;
mod light;
mod map;
mod normals;
mod sampled;
pub mod simd;
pub mod synthetic;
mod vector_math;

pub use basis::{Basis, HSH_GRAZING_MARGIN, MAX_TERMS, Weights};
pub use error::ModelError;
pub use light::Light;
pub use map::{
    Affine, FoldedWeights, Layout, MapParts, QuantConvention, Quantisation, ReflectanceMap, SourceInfo, zeroed_planes,
};
/// A progress callback shared by every long task of the crates (reading, normals, fitting):
/// (steps or bytes done, total). It may be called from worker threads.
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);

pub use normals::{NORMAL_ONE, NormalMap, ptm_normal, synthetic_lights};
pub use sampled::{Interpolation, SampledBasis};
pub use vector_math::{round_to_i32, whole_byte};
