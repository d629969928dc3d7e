//! # ptm-transforms: the lighting effects of ptm
//!
//! The transform contract of the seed: an [`Effect`] declares its name, controls
//! ([`ParamDesc`]), whether it follows the light and whether it is pointwise
//! ([`EffectInfo`]); [`Effect::prepare`] does the work that depends on the parameters once,
//! and the [`Prepared`] value renders frames (a light and a [`Region`]) into RGBA8 buffers
//! the caller owns. [`Renderer`] is the host side: it checks parameters and support, and
//! splits rows across threads for pointwise effects. [`EffectRegistry`] is the only place
//! that knows which effects exist; built-ins and plugins are listed and rendered alike.
//!
//! ```
//! use std::sync::Arc;
//! use ptm_core::{Basis, Layout, Light, MapParts, Quantisation, ReflectanceMap, SourceInfo};
//! use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};
//!
//! let map = Arc::new(ReflectanceMap::new(MapParts {
//!     width: 2, height: 1, basis: Basis::Ptm, layout: Layout::Lum,
//!     quantisation: Quantisation::ptm(vec![1.0; 6], vec![0.0; 6]),
//!     coefficients: vec![vec![0, 0], vec![0, 0], vec![0, 0], vec![100, 0], vec![0, 0], vec![50, 50]],
//!     albedo: vec![], source: SourceInfo::default(),
//! })?);
//! let registry = EffectRegistry::with_builtins();
//! let renderer = Renderer::new(registry.lookup("directional")?.clone(), map.clone(), &Params::default())?;
//! let rgba = renderer.render(&Frame { light: Light::new(0.5, 0.0), region: Region::full(&map) })?;
//! assert_eq!(&rgba[..4], &[100, 100, 100, 255]);
//! assert_eq!(&rgba[4..], &[50, 50, 50, 255]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod baseline;
pub mod blur;
pub mod colour_map;
mod effect;
pub mod effects;
mod error;
mod kernels;
mod light_path;
pub mod memory;
mod params;
#[cfg(all(feature = "plugins", not(target_arch = "wasm32")))]
pub mod plugin_host;
mod registry;
mod renderer;
pub mod sphere_map;

pub use effect::{Effect, EffectInfo, Frame, Locality, Prepared, Region};
pub use error::EffectError;
pub use light_path::LightPath;
pub use params::{ParamDesc, ParamKind, ParamValue, Params};
pub use registry::EffectRegistry;
pub use renderer::Renderer;

/// The span loops, for this crate's benchmarks (`benches/plugin_overhead.rs` times a plugin
/// against the same loop shape): not part of the API, which is why the module is hidden.
#[doc(hidden)]
pub mod bench_support {
    pub use crate::kernels::{CHUNK, Scratch, Span, SpanKernel, pixels, render_spans};
}
