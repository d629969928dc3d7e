//! The plugin host: loads effect plugins (dynamic libraries built against `ptm-plugin-api`),
//! checks them, and registers each of their effects as an ordinary [`Effect`].
//!
//! Loading follows the ABI rules of `ptm_plugin_api::abi` (docs/plugins.md): the version
//! function is called first and a library of another major version, or a newer minor, is
//! refused before any structure is read; every descriptor is validated (sizes, bounded counts,
//! UTF-8, names unique also against the effects already registered, sane ranges); a library is
//! never unloaded, because its code may be called for as long as the process lives.
//!
//! A plugin is native code running with the user's rights: the checks catch mistakes, not
//! malice. The host loads only the paths the user names (`--plugin`, `--plugin-dir`,
//! `PTM_PLUGIN_PATH`, the viewer's menu).
//!
//! This module is the only place of the host with `unsafe` code; each block says why it is
//! sound.
#![allow(unsafe_code)]

mod adapter;
mod validate;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ptm_plugin_api::abi;
use thiserror::Error;

use crate::{Effect, EffectRegistry};

/// The environment variable listing plugin libraries and directories, separated like `PATH`.
pub const PLUGIN_PATH_VARIABLE: &str = "PTM_PLUGIN_PATH";

/// Why a plugin library could not be loaded. Every variant names the library.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PluginError {
    /// The dynamic loader refused the file (missing, not a library, wrong architecture…).
    #[error("{}: cannot load the library: {message}", path.display())]
    Open {
        /// The library.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// The library exports no plugin entry points.
    #[error("{}: not a ptm effect plugin: it exports no `{symbol}`", path.display())]
    NotAPlugin {
        /// The library.
        path: PathBuf,
        /// The symbol that is missing.
        symbol: &'static str,
    },
    /// The library was built against an ABI version this host does not speak.
    #[error(
        "{}: built for plugin ABI {}.{}, but this ptm speaks ABI {}.0 to {}.{}; rebuild the plugin against ptm-plugin-api {}.x",
        path.display(), found.0, found.1, host.0, host.0, host.1, host.0
    )]
    AbiMismatch {
        /// The library.
        path: PathBuf,
        /// (major, minor) of the library.
        found: (u16, u16),
        /// (major, minor) of this host.
        host: (u16, u16),
    },
    /// The entry point returned no descriptor.
    #[error("{}: the plugin declined to load (its entry point returned no descriptor; it may have said why on stderr)", path.display())]
    Refused {
        /// The library.
        path: PathBuf,
    },
    /// A descriptor breaks the ABI's rules.
    #[error("{}: bad descriptor: {place}: {problem}", path.display())]
    BadDescriptor {
        /// The library.
        path: PathBuf,
        /// Where in the descriptors, e.g. "effect 2 ('cavity'), parameter 'radius'".
        place: String,
        /// What is wrong.
        problem: String,
    },
    /// An effect's name is taken by a built-in or an effect loaded before.
    #[error("{}: effect '{name}' has the name of an effect that is registered already (built in or from another plugin)", path.display())]
    NameTaken {
        /// The library.
        path: PathBuf,
        /// The name.
        name: String,
    },
    /// A plugin directory could not be listed.
    #[error("{}: cannot read the plugin directory: {source}", dir.display())]
    Directory {
        /// The directory.
        dir: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
}

/// What loading one library gave: its effects, adapted, not yet registered.
pub struct LoadedPlugin {
    /// The library's path.
    pub path: PathBuf,
    /// The name the plugin gives itself.
    pub name: String,
    /// Its version string.
    pub version: String,
    /// Its effects, ready to register.
    pub effects: Vec<Arc<dyn Effect>>,
}

impl std::fmt::Debug for LoadedPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPlugin")
            .field("path", &self.path)
            .field("name", &self.name)
            .field("version", &self.version)
            .field("effects", &self.effects.iter().map(|e| &e.info().name).collect::<Vec<_>>())
            .finish()
    }
}

/// Loads the library at `path`, checks it, and returns its effects (not registered).
pub fn load(path: &Path) -> Result<LoadedPlugin, PluginError> {
    let path = path.to_path_buf();
    // SAFETY: loading a library runs its initialisers: arbitrary native code. That is the
    // documented trust model: the host loads only paths the user named, and a plugin runs with
    // the user's rights. The library is leaked below and never unloaded, so no function or
    // data pointer taken from it can dangle.
    let library = unsafe { libloading::Library::new(&path) }
        .map_err(|e| PluginError::Open { path: path.clone(), message: e.to_string() })?;
    let library: &'static libloading::Library = Box::leak(Box::new(library));

    // SAFETY: if the symbol exists, the ABI defines its type as `AbiVersionFn`; a library that
    // exports this name with another type is not a ptm plugin, which the ABI cannot detect.
    let version_fn = unsafe { library.get::<abi::AbiVersionFn>(abi::ABI_VERSION_SYMBOL.to_bytes_with_nul()) }
        .map_err(|_| PluginError::NotAPlugin { path: path.clone(), symbol: "ptm_plugin_abi_version" })?;
    let found = abi::unpack_version(version_fn());
    let host = (abi::ABI_MAJOR, abi::ABI_MINOR);
    if found.0 != host.0 || found.1 > host.1 {
        return Err(PluginError::AbiMismatch { path, found, host });
    }
    // SAFETY: as above, the ABI defines the entry's type as `EntryFn`, and the version check
    // says the library follows this ABI.
    let entry = unsafe { library.get::<abi::EntryFn>(abi::ENTRY_SYMBOL.to_bytes_with_nul()) }
        .map_err(|_| PluginError::NotAPlugin { path: path.clone(), symbol: "ptm_plugin_entry" })?;
    let descriptor = entry(abi::ABI_VERSION);
    if descriptor.is_null() {
        return Err(PluginError::Refused { path });
    }
    // SAFETY: a non-null descriptor from a library of this ABI points at static data that lives
    // as long as the library, which is never unloaded.
    let plugin = unsafe { validate::read_plugin(descriptor) }.map_err(|p| PluginError::BadDescriptor {
        path: path.clone(),
        place: p.place,
        problem: p.problem,
    })?;
    let origin = Arc::new(adapter::Origin { path: path.clone(), plugin: plugin.name.clone() });
    let effects = plugin.effects.into_iter().map(|e| adapter::adapt(e, Arc::clone(&origin))).collect();
    Ok(LoadedPlugin { path, name: plugin.name, version: plugin.version, effects })
}

/// Loads the library at `path` and registers its effects; returns their names. Nothing is
/// registered if any name is taken.
pub fn load_into(registry: &mut EffectRegistry, path: &Path) -> Result<Vec<String>, PluginError> {
    let plugin = load(path)?;
    register(registry, plugin)
}

/// Registers the effects of a loaded plugin, all or none; returns their names.
pub fn register(registry: &mut EffectRegistry, plugin: LoadedPlugin) -> Result<Vec<String>, PluginError> {
    let names: Vec<String> = plugin.effects.iter().map(|e| e.info().name.clone()).collect();
    if let Some(taken) = names.iter().find(|n| registry.get(n).is_some()) {
        return Err(PluginError::NameTaken { path: plugin.path, name: taken.clone() });
    }
    for effect in plugin.effects {
        let name = effect.info().name.clone();
        // Names are unique within a plugin (validated) and not in the registry (checked above).
        registry.register(effect).map_err(|_| PluginError::NameTaken { path: plugin.path.clone(), name })?;
    }
    Ok(names)
}

/// The dynamic libraries directly inside `dir` (by the platform's extension: .so, .dylib,
/// .dll), sorted by name.
pub fn libraries_in(dir: &Path) -> Result<Vec<PathBuf>, PluginError> {
    let directory_error = |source| PluginError::Directory { dir: dir.to_path_buf(), source };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(directory_error)? {
        let path = entry.map_err(directory_error)?.path();
        if path.is_file() && path.extension().is_some_and(|e| e == std::env::consts::DLL_EXTENSION) {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

/// Per library of a directory: its path, and the names of its effects or why it failed.
pub type DirectoryLoad = Vec<(PathBuf, Result<Vec<String>, PluginError>)>;

/// Loads every library in `dir` into the registry. Returns, per library, the effect names or
/// the error; only an unreadable directory is an error of the whole call.
pub fn load_dir(registry: &mut EffectRegistry, dir: &Path) -> Result<DirectoryLoad, PluginError> {
    Ok(libraries_in(dir)?
        .into_iter()
        .map(|path| {
            let result = load_into(registry, &path);
            (path, result)
        })
        .collect())
}

/// The entries of `PTM_PLUGIN_PATH` (libraries or directories), in order; empty if unset.
pub fn paths_from_env() -> Vec<PathBuf> {
    std::env::var_os(PLUGIN_PATH_VARIABLE)
        .map(|v| std::env::split_paths(&v).filter(|p| !p.as_os_str().is_empty()).collect())
        .unwrap_or_default()
}

/// Loads a library, or every library of a directory, into the registry; returns the effect
/// names or the first error.
pub fn load_path(registry: &mut EffectRegistry, path: &Path) -> Result<Vec<String>, PluginError> {
    if path.is_dir() {
        let mut names = Vec::new();
        for (_, result) in load_dir(registry, path)? {
            names.extend(result?);
        }
        Ok(names)
    } else {
        load_into(registry, path)
    }
}
