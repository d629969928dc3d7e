//! Python effects inside a Rust program (feature `embed`): `ptm render --python-effect FILE.py`
//! and `ptm-viewer --python-effect FILE.py` run the file in an interpreter started in the
//! process, where `import ptm` is this crate's own module (not an installed wheel, whose
//! registry would be another one), and take the effects it registered with `@ptm.effect`.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use ptm_transforms::{Effect, EffectRegistry};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use thiserror::Error;

/// Why a file of Python effects could not be used.
#[derive(Debug, Error)]
pub enum EmbedError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Running it raised an exception (the traceback names the line).
    #[error("{}: {message}", path.display())]
    Python {
        /// The file.
        path: PathBuf,
        /// The exception with its traceback.
        message: String,
    },
    /// An effect's name is taken in the host's registry.
    #[error("{}: {source}", path.display())]
    Register {
        /// The file.
        path: PathBuf,
        /// The registry's reason.
        source: ptm_transforms::EffectError,
    },
}

/// Adds the site-packages of `$VIRTUAL_ENV`, if set, to the module search path.
const ADD_VIRTUAL_ENV: &std::ffi::CStr = c"
import glob, os, site
venv = os.environ.get('VIRTUAL_ENV')
if venv:
    for d in glob.glob(os.path.join(venv, 'lib', 'python3*', 'site-packages')):
        site.addsitedir(d)
";

/// Runs the Python file at `path` and returns the effects it registered (every effect
/// registered through `@ptm.effect` so far in this process).
pub fn run_file(path: &Path) -> Result<Vec<Arc<dyn Effect>>, EmbedError> {
    let io = |source| EmbedError::Io { path: path.to_path_buf(), source };
    let code = std::fs::read_to_string(path).map_err(io)?;
    Python::attach(|py| {
        let run = || -> PyResult<()> {
            // `import ptm` finds sys.modules first, so the file gets this module and an installed
            // wheel cannot shadow it. A PyO3 module is made once per process.
            static MODULE: OnceLock<Py<PyModule>> = OnceLock::new();
            let module = match MODULE.get() {
                Some(m) => m.clone_ref(py),
                None => MODULE.get_or_init(|| pyo3::wrap_pymodule!(crate::ptm_module)(py)).clone_ref(py),
            };
            py.import("sys")?.getattr("modules")?.set_item("ptm", module)?;
            // An embedded interpreter does not see an activated venv by itself; its packages
            // (numpy) are what the file imports.
            py.run(ADD_VIRTUAL_ENV, None, None)?;
            let globals = PyDict::new(py);
            globals.set_item("__name__", "__main__")?;
            globals.set_item("__file__", path)?;
            let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
            py.import("sys")?.getattr("path")?.call_method1("insert", (0, dir))?;
            // Compiled under the file's name, so that tracebacks name its lines.
            let builtins = py.import("builtins")?;
            let compiled = builtins.call_method1("compile", (code.as_str(), path.display().to_string(), "exec"))?;
            builtins.call_method1("exec", (compiled, &globals))?;
            Ok(())
        };
        run().map_err(|e| {
            use pyo3::types::PyTracebackMethods;
            let traceback = e.traceback(py).and_then(|t| t.format().ok()).unwrap_or_default();
            EmbedError::Python { path: path.to_path_buf(), message: format!("{traceback}{e}").trim_end().to_owned() }
        })
    })?;
    Ok(crate::registry::python_effects())
}

/// Runs each file in order and returns the effects they registered with `@ptm.effect`, each
/// with the file that defined it (a name defined again by a later file is that file's), in
/// registration order. No file: the interpreter is not started.
pub fn load_files(files: &[PathBuf]) -> Result<Vec<(PathBuf, Arc<dyn Effect>)>, EmbedError> {
    let mut loaded: Vec<(PathBuf, Arc<dyn Effect>)> = Vec::new();
    for path in files {
        for effect in run_file(path)? {
            // run_file returns every Python effect so far: the ones this file defined (or
            // defined again) are those not already held.
            match loaded.iter_mut().find(|(_, e)| e.info().name == effect.info().name) {
                Some(held) if Arc::ptr_eq(&held.1, &effect) => {}
                Some(held) => *held = (path.clone(), effect),
                None => loaded.push((path.clone(), effect)),
            }
        }
    }
    Ok(loaded)
}

/// Runs each file and registers its effects in `registry` (after the built-ins and plugins);
/// returns their names. The viewer takes [`load_files`]'s effects into its own registry.
pub fn register_files(registry: &mut EffectRegistry, files: &[PathBuf]) -> Result<Vec<String>, EmbedError> {
    let mut names = Vec::new();
    for (path, effect) in load_files(files)? {
        let name = effect.info().name.clone();
        registry.register(effect).map_err(|source| EmbedError::Register { path, source })?;
        names.push(name);
    }
    Ok(names)
}
