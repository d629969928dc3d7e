//! # ptm-plugin-api: write ptm lighting effects as dynamic libraries, in safe Rust
//!
//! A plugin is a `cdylib` crate that depends on this crate only. It implements
//! [`PluginEffect`] for each effect and lists them in [`export_plugin!`], which generates the
//! two C symbols the host looks for ([`abi::ABI_VERSION_SYMBOL`], [`abi::ENTRY_SYMBOL`]),
//! builds the `#[repr(C)]` descriptors once, and wraps every call in `catch_unwind`, so a panic
//! in an effect becomes an error message in the host, never a crash. The author writes no
//! `unsafe`.
//!
//! A render call sees a [`RenderInput`] (the map, the light as [`FoldedWeights`], the region,
//! the parameter values); ABI 1.1 adds [`PluginEffect::prepare`] (work per parameter change,
//! read back as [`RenderInput::state`] through a [`PrepareInput`]), scalar output
//! ([`EffectSpec::scalar`], [`PluginEffect::render_scalar`], coloured by the host through a
//! [`ColourMap`]), path and text parameters, several lights per span
//! ([`RenderInput::fill_relit_lights`]), the host's ambient term and point light
//! ([`EffectSpec::with_ambient`], [`EffectSpec::with_point_light`]) and float colours whose
//! non-finite values are counted ([`Pixel`]). [`testing::TestModel`] runs an effect without the host.
//!
//! The ABI itself is in [`abi`]: plain C types, a version function the host calls first, and
//! `struct_size` fields so that structures can grow in later minor versions. Nothing of the
//! Rust ABI crosses the boundary, so a plugin need not be built with the host's compiler
//! version (the crate itself needs Rust 1.95). See docs/plugins.md for the author's guide; a
//! new plugin starts with `ptm plugin new NAME`.
//!
//! ```
//! use ptm_plugin_api::{EffectSpec, ParamSpec, PluginEffect, RenderInput, to_byte};
//!
//! /// The relit image, brighter or darker by a number of photographic stops.
//! struct Exposure;
//!
//! impl PluginEffect for Exposure {
//!     fn spec(&self) -> EffectSpec {
//!         EffectSpec::new("exposure", "Exposure", "The relit image times 2^stops.")
//!             .param(ParamSpec::float("stops", "Stops", "Brightness change in stops.", -4.0, 4.0, 0.1, 0.0))
//!     }
//!
//!     fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
//!         let gain = input.float("stops").exp2();
//!         input.fill_pointwise(out, |i| {
//!             let [r, g, b] = input.relit_rgb(i, input.weights()).map(|c| to_byte(c * gain));
//!             [r, g, b, 255]
//!         });
//!         Ok(())
//!     }
//! }
//!
//! ptm_plugin_api::export_plugin!(name: "exposure-doc", version: "0.1.0", effects: [Exposure]);
//! # fn main() {}
//! ```

pub mod abi;
mod author;
mod export;
mod simd;
pub mod testing;

#[allow(deprecated)]
pub use author::Weights;
pub use author::{
    Basis, Coefficients, ColourMap, EffectSpec, FoldedWeights, Layout, Locality, Output, ParamSpec, ParamSpecKind,
    Pixel, PluginEffect, PrepareInput, Quantisation, Region, RenderInput, State, to_byte,
};
pub use export::{ExportCell, Plugin};

/// Exports a library's effects: `export_plugin!(name: "...", version: "...", effects: [A, B::new()])`.
///
/// Generates `ptm_plugin_abi_version` and `ptm_plugin_entry`. Use it once per library, at the
/// crate root. The effects are constructed once, on the host's first call.
#[macro_export]
macro_rules! export_plugin {
    (name: $name:expr, version: $version:expr, effects: [$($effect:expr),+ $(,)?] $(,)?) => {
        /// The ABI version this library was built against (called by the host first).
        #[allow(unsafe_code)]
        // SAFETY: the symbol name is unique to ptm plugins and the signature is the ABI's
        // `AbiVersionFn`.
        #[unsafe(no_mangle)]
        pub extern "C" fn ptm_plugin_abi_version() -> u32 {
            $crate::abi::ABI_VERSION
        }

        /// The library's descriptor (called by the host after the version check).
        #[allow(unsafe_code)]
        // SAFETY: the symbol name is unique to ptm plugins and the signature is the ABI's
        // `EntryFn`; the body cannot unwind (the export catches panics).
        #[unsafe(no_mangle)]
        pub extern "C" fn ptm_plugin_entry(host_abi: u32) -> *const $crate::abi::PluginDescriptor {
            static EXPORTED: $crate::ExportCell = $crate::ExportCell::new();
            EXPORTED.descriptor(host_abi, || $crate::Plugin::new($name, $version)$(.effect($effect))+)
        }
    };
}
