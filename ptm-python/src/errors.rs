//! The exceptions of the `ptm` module: one per error type of the Rust crates, all subclasses of
//! `ptm.PtmError`, each carrying the Rust message (file, line or byte offset, problem).

use pyo3::PyErr;
use pyo3::create_exception;
use pyo3::exceptions::PyException;

create_exception!(ptm, PtmError, PyException, "The base of every error raised by ptm.");
create_exception!(
    ptm,
    ReadError,
    PtmError,
    "A file could not be read: the message names the file, the line or byte offset and the problem."
);
create_exception!(ptm, WriteError, PtmError, "A map could not be written: the message names the file and why.");
create_exception!(
    ptm,
    EffectError,
    PtmError,
    "An effect could not be chosen, configured or rendered (unknown name, parameter out of range, …)."
);
create_exception!(ptm, PluginError, PtmError, "An effect plugin library could not be loaded or registered.");
create_exception!(ptm, FitError, PtmError, "Photographs and lights could not be fitted (light file line, image, …).");
create_exception!(ptm, ModelError, PtmError, "Arrays that do not make a valid map (sizes, basis, layout).");

/// Turns each Rust error into its Python exception with the same message.
pub trait IntoPyErr {
    /// The exception.
    fn into_py_err(self) -> PyErr;
}

macro_rules! into_py_err {
    ($($rust:ty => $python:ty),* $(,)?) => {$(
        impl IntoPyErr for $rust {
            fn into_py_err(self) -> PyErr {
                <$python>::new_err(self.to_string())
            }
        }
    )*};
}

into_py_err! {
    ptm_io::ReadError => ReadError,
    ptm_io::WriteError => WriteError,
    ptm_transforms::EffectError => EffectError,
    ptm_transforms::plugin_host::PluginError => PluginError,
    ptm_fit::FitError => FitError,
    ptm_core::ModelError => ModelError,
}

/// `result.map_err(IntoPyErr::into_py_err)` for short.
pub trait OrRaise<T> {
    /// The value, or the Python exception of the error.
    fn or_raise(self) -> Result<T, PyErr>;
}

impl<T, E: IntoPyErr> OrRaise<T> for Result<T, E> {
    fn or_raise(self) -> Result<T, PyErr> {
        self.map_err(IntoPyErr::into_py_err)
    }
}
