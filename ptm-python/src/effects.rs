//! Effects seen from Python: `ptm.effects()` (every effect with its parameter descriptors),
//! `ptm.load_plugin(path)`, and keyword arguments turned into checked [`Params`].

use std::path::PathBuf;

use ptm_transforms::{EffectError, EffectInfo, Locality, ParamDesc, ParamKind, ParamValue, Params, plugin_host};
use pyo3::IntoPyObjectExt;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use crate::errors::{IntoPyErr, OrRaise};
use crate::registry;

/// A parameter value as Python sees it: float, int, bool, str, or an (r, g, b) tuple.
pub fn value_to_py<'py>(py: Python<'py>, value: &ParamValue) -> PyResult<Bound<'py, PyAny>> {
    match value {
        ParamValue::Float(v) => f64::from(*v).into_bound_py_any(py),
        ParamValue::Int(v) => v.into_bound_py_any(py),
        ParamValue::Bool(v) => v.into_bound_py_any(py),
        ParamValue::Choice(v) | ParamValue::Path(v) | ParamValue::Text(v) => v.into_bound_py_any(py),
        ParamValue::Colour([r, g, b]) => (*r, *g, *b).into_bound_py_any(py),
    }
}

/// A Python value for the parameter `desc` of `effect`, checked against its kind and range. Text
/// is parsed as on the command line (`"#ff8000"`, `"true"`), so both spellings work.
pub fn value_from_py(effect: &str, desc: &ParamDesc, value: &Bound<'_, PyAny>) -> PyResult<ParamValue> {
    if let Ok(text) = value.cast::<PyString>() {
        return desc.parse(effect, &text.to_cow()?).or_raise();
    }
    let converted = match &desc.kind {
        ParamKind::Float { .. } => value.extract::<f64>().ok().map(|v| ParamValue::Float(v as f32)),
        ParamKind::Int { .. } => value.extract::<i64>().ok().map(ParamValue::Int),
        ParamKind::Bool => value.extract::<bool>().ok().map(ParamValue::Bool),
        ParamKind::Colour => value.extract::<(u8, u8, u8)>().ok().map(|(r, g, b)| ParamValue::Colour([r, g, b])),
        ParamKind::Path => value.extract::<PathBuf>().ok().map(|p| ParamValue::Path(p.display().to_string())),
        ParamKind::Choice { .. } | ParamKind::Text => None,
    };
    let Some(value) = converted else {
        // A value of another kind: the descriptor's own check words the message.
        let other =
            if desc.kind == ParamKind::Path { ParamValue::Bool(false) } else { ParamValue::Path(String::new()) };
        return Err(desc.check(effect, &other).err().map_or_else(
            || PyTypeError::new_err(format!("parameter '{}' of effect '{effect}': wrong kind of value", desc.name)),
            IntoPyErr::into_py_err,
        ));
    };
    desc.check(effect, &value).or_raise()?;
    Ok(value)
}

/// Keyword arguments as the parameters of an effect: each name must be one of its parameters.
pub fn params_from_kwargs(info: &EffectInfo, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Params> {
    let mut params = Params::default();
    for (key, value) in kwargs.into_iter().flat_map(|d| d.iter()) {
        let key: String = key.extract()?;
        let desc = info.params.iter().find(|d| d.name == key).ok_or_else(|| EffectError::UnknownParam {
            effect: info.name.clone(),
            name: key.clone(),
            known: info.params.iter().map(|d| d.name.clone()).collect(),
        });
        let desc = desc.or_raise()?;
        params.set(key, value_from_py(&info.name, desc, &value)?);
    }
    Ok(params)
}

/// A parameter descriptor as a dict: name, label, description, kind, default, and min, max,
/// step or options where the kind has them.
pub fn param_dict<'py>(py: Python<'py>, desc: &ParamDesc) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", &desc.name)?;
    d.set_item("label", &desc.label)?;
    d.set_item("description", &desc.description)?;
    let kind = match &desc.kind {
        ParamKind::Float { min, max, step } => {
            d.set_item("min", f64::from(*min))?;
            d.set_item("max", f64::from(*max))?;
            d.set_item("step", f64::from(*step))?;
            "float"
        }
        ParamKind::Int { min, max } => {
            d.set_item("min", min)?;
            d.set_item("max", max)?;
            "int"
        }
        ParamKind::Bool => "bool",
        ParamKind::Choice { options } => {
            d.set_item("options", options)?;
            "choice"
        }
        ParamKind::Colour => "colour",
        ParamKind::Path => "path",
        ParamKind::Text => "text",
    };
    d.set_item("kind", kind)?;
    d.set_item("default", value_to_py(py, &desc.default)?)?;
    Ok(d)
}

/// An effect's description as a dict.
pub fn effect_dict<'py>(py: Python<'py>, info: &EffectInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", &info.name)?;
    d.set_item("label", &info.label)?;
    d.set_item("description", &info.description)?;
    d.set_item("follows_light", info.follows_light)?;
    d.set_item("pointwise", info.locality == Locality::Pointwise)?;
    let params = PyList::empty(py);
    for p in &info.params {
        params.append(param_dict(py, p)?)?;
    }
    d.set_item("params", params)?;
    Ok(d)
}

/// Every effect (built in, from plugins, written in Python) with its parameters.
///
/// Returns a list of dicts with the keys `name`, `label`, `description`, `follows_light`,
/// `pointwise` and `params` (a list of dicts: `name`, `label`, `description`, `kind` — one of
/// "float", "int", "bool", "choice", "colour", "path" — `default`, and `min`, `max`, `step`
/// or `options` where the kind has them). The names are what `Map.render(effect=…)` takes.
#[pyfunction]
pub fn effects(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    registry::registry().iter().map(|e| effect_dict(py, e.info())).collect()
}

/// Loads an effect plugin library (.so, .dylib, .dll built against ptm-plugin-api) and registers
/// its effects; returns their names.
///
/// A plugin is native code that runs with your rights: load only libraries you trust. The
/// library's ABI version and every descriptor are checked first; any problem raises
/// `ptm.PluginError` naming the library, and then nothing is registered.
#[pyfunction]
pub fn load_plugin(py: Python<'_>, path: PathBuf) -> PyResult<Vec<String>> {
    py.detach(|| registry::with_registry(|r| plugin_host::load_into(r, &path))).or_raise()
}
