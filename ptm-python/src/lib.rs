//! # ptm-python: the `ptm` Python package
//!
//! PyO3 bindings over the ptm crates, built by maturin into one abi3 wheel for CPython ≥ 3.9
//! (`pip install ./ptm-python`, docs/python.md). The module exposes:
//!
//! - [`map::Map`] (`ptm.Map`): a reflectance map read by [`map::open`] (`ptm.open`, every
//!   format of the ptm-io registry, chosen by header) or built by [`map::from_coefficients`];
//!   its data as numpy arrays, `save`, and `render` / `render_many` with the GIL released.
//! - [`effects::effects`] and [`effects::load_plugin`]: the effect registry ([`registry`]) shared
//!   by built-ins, plugins and effects written in Python.
//! - [`python_effect::effect`] (`@ptm.effect`): a Python function registered as an
//!   [`ptm_transforms::Effect`] of the same contract as the built-ins; [`python_effect::Param`]
//!   declares its controls and [`python_effect::EffectFrame`] (`ptm.Frame`) is what it gets.
//! - [`fit::fit`] and [`fit::read_lights`]: the fitter of ptm-fit.
//! - [`errors`]: `ptm.ReadError`, `ptm.WriteError`, … carrying the Rust messages.
//!
//! The array conversions are plain Rust in [`arrays`], tested without an interpreter. With the
//! `embed` feature, the `embed` module lets a Rust program (`ptm render`, `ptm-viewer`) run a
//! Python file of effects and register them in its own registry.

pub mod arrays;
pub mod effects;
#[cfg(feature = "embed")]
pub mod embed;
pub mod errors;
pub mod fit;
pub mod map;
pub mod names;
pub mod python_effect;
pub mod registry;

use pyo3::prelude::*;

/// The `ptm` module.
#[pymodule]
#[pyo3(name = "ptm")]
pub fn ptm_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<map::Map>()?;
    m.add_class::<python_effect::Param>()?;
    m.add_class::<python_effect::EffectFrame>()?;
    m.add_function(wrap_pyfunction!(map::open, m)?)?;
    m.add_function(wrap_pyfunction!(map::from_coefficients, m)?)?;
    m.add_function(wrap_pyfunction!(map::light, m)?)?;
    m.add_function(wrap_pyfunction!(effects::effects, m)?)?;
    m.add_function(wrap_pyfunction!(effects::load_plugin, m)?)?;
    m.add_function(wrap_pyfunction!(python_effect::effect, m)?)?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(fit::read_lights, m)?)?;
    m.add("PtmError", py.get_type::<errors::PtmError>())?;
    m.add("ReadError", py.get_type::<errors::ReadError>())?;
    m.add("WriteError", py.get_type::<errors::WriteError>())?;
    m.add("EffectError", py.get_type::<errors::EffectError>())?;
    m.add("PluginError", py.get_type::<errors::PluginError>())?;
    m.add("FitError", py.get_type::<errors::FitError>())?;
    m.add("ModelError", py.get_type::<errors::ModelError>())?;
    Ok(())
}
