//! # ptm-fit: builds reflectance maps from photographs
//!
//! A capture is a set of photographs of one scene, each taken under a known light
//! ([`LightFile`], [`Capture`]). The fitter finds, per pixel, the least-squares coefficients of a
//! basis ([`ptm_core::Basis`]: HP's PTM biquadratic or HSH) that reproduce the photographs best:
//! the pseudo-inverse of the lights' design matrix is computed once by SVD ([`Design`]), then each
//! pixel is a small matrix product ([`fit`]). Rows are fitted in parallel bands, the photographs
//! stay as decoded bytes, and the result is quantised to bytes with per-term scale and bias taken
//! from the range of all colour channels. [`assess`] reports how well the map predicts the
//! photographs, including ones left out of the fit; [`float_ceiling`] gives the best that the
//! unquantised fit can do. [`fit_pca`] fits Relight's PCA bases (`rbf`, `bilinear`,
//! [`PcaOptions`]) instead.
//!
//! Before the fit, [`lights::detect`] finds the light of each photograph from the highlight on a
//! reflective sphere ([`lights::Sphere`], [`lights::Detection`]); after it, [`surface`] turns any
//! map into normal maps, albedo and a height map ([`surface::HeightMap`]) with its mesh.
//!
//! A capture too large for memory is decoded once into a row-band store on disk and fitted band
//! by band with the same code, so the bytes are the same ([`CaptureFiles::plan`],
//! [`MemoryPlan`], [`StoredCapture`]); [`fit_and_assess`] takes the quality report's sums in the
//! fit's second pass.
//! [`synthetic::SphereScene`] generates captures of a relief and a glossy sphere with known lights.
//!
//! ```
//! use ptm_core::{Light, synthetic::SeededRng};
//! use ptm_fit::{Capture, FitOptions, Photo, assess, fit};
//!
//! // Twelve photographs of a 4 × 2 surface whose brightness is 100 + 80·lu.
//! let photos = (0..12)
//!     .map(|i| {
//!         let light = Light::from_angles(i as f32 * 0.52, 0.3 + 0.1 * (i % 4) as f32);
//!         let v = (100.0 + 80.0 * light.lu()).round() as u8;
//!         Photo { name: format!("{i}.png"), light, pixels: vec![v; 4 * 2 * 3] }
//!     })
//!     .collect();
//! let capture = Capture::new(4, 2, photos)?;
//! let fitted = fit(&capture, &FitOptions::default(), None)?;
//! let report = assess(&capture, &fitted.map, &[]);
//! assert!(report.fitted.unwrap().rmse < 1.0);
//! # Ok::<(), ptm_fit::FitError>(())
//! ```

mod capture;
mod design;
mod error;
mod fit;
mod kernel;
pub mod lights;
mod pca;
mod quality;
mod store;
pub mod surface;
pub mod synthetic;

pub use capture::{Capture, CaptureFiles, Photo};
pub use design::{Design, MAX_CONDITION, MIN_LIGHTS, WARN_CONDITION};
pub use error::FitError;
pub use fit::{FitOptions, Fitted, Rejection, Rounding, choose_quantisation, fit, fit_and_assess, fit_in_memory};
pub use kernel::LUMA;
pub use lights::{LightEntry, LightFile, UNIT_TOLERANCE};
pub use pca::{PcaKind, PcaOptions, fit_pca, octahedral_grid};
pub use quality::{ImageQuality, QualityReport, Summary, assess, float_ceiling, psnr};
pub use store::{MemoryPlan, Residence, StoredCapture};

pub use ptm_core::Progress;
