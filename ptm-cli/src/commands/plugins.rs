//! The plugin options shared by every command that lists or runs effects (`ptm effects`,
//! `ptm render`, `ptm bench`), and the effect registry they build: the built-ins, then the
//! plugins of `PTM_PLUGIN_PATH`, `--plugin-dir` and `--plugin`.

use std::path::PathBuf;

use anyhow::Result;
use ptm_transforms::EffectRegistry;
use ptm_transforms::plugin_host;

/// Where to load effect plugins from. A plugin is native code that runs with your rights:
/// only name libraries you trust.
#[derive(clap::Args, Debug, Default, Clone)]
pub struct PluginArgs {
    /// An effect plugin library (.so, .dylib, .dll) to load; repeat for several.
    #[arg(long = "plugin", value_name = "PATH")]
    pub plugins: Vec<PathBuf>,
    /// A directory whose every library is loaded as an effect plugin; repeat for several.
    #[arg(long = "plugin-dir", value_name = "DIR")]
    pub plugin_dirs: Vec<PathBuf>,
}

impl PluginArgs {
    /// The built-in effects plus every plugin named; a library that cannot be loaded is an
    /// error naming it (the command then exits with a failure).
    pub fn registry(&self) -> Result<EffectRegistry> {
        let mut registry = EffectRegistry::with_builtins();
        for path in plugin_host::paths_from_env() {
            plugin_host::load_path(&mut registry, &path)?;
        }
        for dir in &self.plugin_dirs {
            for (_, loaded) in plugin_host::load_dir(&mut registry, dir)? {
                loaded?;
            }
        }
        for path in &self.plugins {
            plugin_host::load_into(&mut registry, path)?;
        }
        Ok(registry)
    }
}
