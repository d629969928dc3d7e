//! Hot reload: [`PluginWatcher`] watches plugin library files and, when one changes, loads the
//! new build and reports its effects from a non-blocking [`PluginWatcher::poll`].
//!
//! A library is never unloaded (its code may still run), and the loader returns the library
//! already loaded for a path it has seen, so each new build is copied to a fresh path in a
//! private temporary directory and loaded from there. Errors and effect descriptions name the
//! library the user named, not the copy.
//!
//! A build writes its output in several steps (the linker writes, cargo then links or copies
//! the file into `target/<profile>/`). The watcher waits until the file has stopped changing for
//! a short settle time; a file that then fails the header check of [`super::load`] (truncated,
//! not yet an ELF library, briefly missing) is "not ready yet" and tried again until
//! [`PluginWatcher::with_timing`]'s patience runs out, then reported as the error.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant, SystemTime};

use notify::event::{AccessKind, AccessMode, EventKind};
use notify::{RecommendedWatcher, RecursiveMode, Watcher};

use super::{PluginError, check_file, load_file, resolve};
use crate::Effect;

/// What the watcher saw.
#[non_exhaustive]
pub enum PluginEvent {
    /// A watched library changed and its new build was loaded, or failed to load (the old
    /// effects are then still the ones to use).
    Reloaded {
        /// The library as it was given to [`PluginWatcher::watch`].
        library: PathBuf,
        /// The new build's effects (not registered; see [`super::swap`]), or why it failed.
        result: Result<Vec<Arc<dyn Effect>>, PluginError>,
    },
}

impl std::fmt::Debug for PluginEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PluginEvent::Reloaded { library, result } => {
                let result = result.as_ref().map(|effects| effects.iter().map(|e| &e.info().name).collect::<Vec<_>>());
                f.debug_struct("Reloaded").field("library", library).field("result", &result).finish()
            }
        }
    }
}

/// Size and modification time: a file whose stamp stays the same has stopped being written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Stamp {
    len: u64,
    modified: Option<SystemTime>,
}

fn stamp(path: &Path) -> Option<Stamp> {
    let metadata = std::fs::metadata(path).ok()?;
    Some(Stamp { len: metadata.len(), modified: metadata.modified().ok() })
}

/// A change seen and not yet reported.
#[derive(Debug)]
struct Pending {
    /// The file's stamp at the last look.
    seen: Option<Stamp>,
    /// When the file last changed (an event or a new stamp).
    changed: Instant,
}

#[derive(Debug)]
struct Watched {
    /// As given to `watch`.
    library: PathBuf,
    /// The path events arrive with: the watched directory joined with the file name.
    event_path: PathBuf,
    pending: Option<Pending>,
}

/// Watches plugin libraries and loads each new build; see the module documentation.
///
/// ```no_run
/// # use std::path::Path;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// use ptm_transforms::plugin_host::{PluginEvent, PluginWatcher};
/// let mut watcher = PluginWatcher::new()?;
/// watcher.watch(Path::new("target/release/libmy_effect.so"))?;
/// // Once per frame of the application:
/// for event in watcher.poll() {
///     if let PluginEvent::Reloaded { library, result } = event {
///         match result {
///             Ok(effects) => println!("{}: {} effects reloaded", library.display(), effects.len()),
///             Err(e) => eprintln!("{e}"),
///         }
///     }
/// }
/// # Ok(()) }
/// ```
pub struct PluginWatcher {
    watcher: RecommendedWatcher,
    changes: Receiver<PathBuf>,
    libraries: Vec<Watched>,
    watched_dirs: Vec<PathBuf>,
    copies: PathBuf,
    copied: u64,
    settle: Duration,
    patience: Duration,
}

impl std::fmt::Debug for PluginWatcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PluginWatcher").field("libraries", &self.libraries).field("copies", &self.copies).finish()
    }
}

/// How long a file must stay unchanged before it is loaded. Short, because the edit → see time
/// is the point; the header check catches a file still being written.
pub const DEFAULT_SETTLE: Duration = Duration::from_millis(60);
/// How long a stable file that fails the header check is retried before the error is reported.
pub const DEFAULT_PATIENCE: Duration = Duration::from_secs(2);

impl PluginWatcher {
    /// A watcher with the default timing ([`DEFAULT_SETTLE`], [`DEFAULT_PATIENCE`]).
    pub fn new() -> Result<Self, PluginError> {
        Self::with_timing(DEFAULT_SETTLE, DEFAULT_PATIENCE)
    }

    /// A watcher that loads a file once it has been unchanged for `settle`, and reports a file
    /// that stays unloadable for `patience` after its last change.
    pub fn with_timing(settle: Duration, patience: Duration) -> Result<Self, PluginError> {
        let (sender, changes) = channel();
        let watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
            let Ok(event) = event else { return };
            // Reads (ours included: the header check and the copy open the file) are no change;
            // a writer closing the file is.
            let is_read = matches!(event.kind, EventKind::Access(kind) if kind != AccessKind::Close(AccessMode::Write));
            if !is_read {
                for path in event.paths {
                    // The receiver is gone only when the watcher is dropped.
                    let _ = sender.send(path);
                }
            }
        })
        .map_err(|e| watch_error(Path::new("."), &e))?;
        let copies = std::env::temp_dir().join(format!(
            "ptm-plugin-reloads-{}-{}",
            std::process::id(),
            SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos())
        ));
        std::fs::create_dir_all(&copies).map_err(|e| PluginError::Watch {
            path: copies.clone(),
            message: format!("cannot create the directory for reloaded builds: {e}"),
        })?;
        Ok(Self {
            watcher,
            changes,
            libraries: Vec::new(),
            watched_dirs: Vec::new(),
            copies,
            copied: 0,
            settle,
            patience,
        })
    }

    /// Watches `library` (a file; it need not exist yet). Its directory is watched, because a
    /// build replaces the file rather than writing into it.
    pub fn watch(&mut self, library: &Path) -> Result<(), PluginError> {
        let library = resolve(library);
        let (Some(dir), Some(name)) = (library.parent(), library.file_name()) else {
            return Err(PluginError::Watch { path: library.clone(), message: "not the path of a file".into() });
        };
        let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        let dir = dir.canonicalize().map_err(|_| PluginError::NoSuchDirectory { dir: dir.to_path_buf() })?;
        if !self.watched_dirs.contains(&dir) {
            self.watcher.watch(&dir, RecursiveMode::NonRecursive).map_err(|e| watch_error(&dir, &e))?;
            self.watched_dirs.push(dir.clone());
        }
        let event_path = dir.join(name);
        if !self.libraries.iter().any(|w| w.event_path == event_path) {
            self.libraries.push(Watched { library, event_path, pending: None });
        }
        Ok(())
    }

    /// The libraries watched, as given to [`watch`](Self::watch).
    pub fn libraries(&self) -> impl Iterator<Item = &Path> {
        self.libraries.iter().map(|w| w.library.as_path())
    }

    /// Whether a change has been seen that is not reported yet (the caller may poll sooner).
    pub fn is_pending(&self) -> bool {
        self.libraries.iter().any(|w| w.pending.is_some())
    }

    /// Takes the changes seen since the last call and loads every library that has settled.
    /// Never blocks on the file system watch; the loading itself takes the time of a `dlopen`.
    pub fn poll(&mut self) -> Vec<PluginEvent> {
        let now = Instant::now();
        while let Ok(path) = self.changes.try_recv() {
            for watched in self.libraries.iter_mut().filter(|w| w.event_path == path) {
                let pending = watched.pending.get_or_insert(Pending { seen: None, changed: now });
                pending.changed = now;
            }
        }
        let mut events = Vec::new();
        for index in 0..self.libraries.len() {
            let watched = &mut self.libraries[index];
            let Some(pending) = &mut watched.pending else { continue };
            let current = stamp(&watched.library);
            if current != pending.seen {
                pending.seen = current;
                pending.changed = now;
                continue;
            }
            let quiet = now.duration_since(pending.changed);
            if quiet < self.settle {
                continue;
            }
            let library = watched.library.clone();
            if let Err(not_ready) = check_file(&library, &library) {
                if quiet >= self.patience {
                    self.libraries[index].pending = None;
                    events.push(PluginEvent::Reloaded { library, result: Err(not_ready) });
                }
                continue;
            }
            watched.pending = None;
            let result = self.load_copy(&library);
            events.push(PluginEvent::Reloaded { library, result });
        }
        events
    }

    /// Copies `library` to a fresh path and loads the copy.
    fn load_copy(&mut self, library: &Path) -> Result<Vec<Arc<dyn Effect>>, PluginError> {
        self.copied += 1;
        let name = library.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let copy = self.copies.join(format!("{}-{name}", self.copied));
        std::fs::copy(library, &copy).map_err(|e| PluginError::NotLoadable {
            path: library.to_path_buf(),
            reason: format!("cannot copy the new build to {}: {e}", copy.display()),
        })?;
        load_file(&copy, library.to_path_buf()).map(|plugin| plugin.effects)
    }
}

impl Drop for PluginWatcher {
    fn drop(&mut self) {
        // On Unix a loaded library stays mapped after its file is removed, so the copies can go
        // with the watcher; elsewhere a loaded file cannot be removed and stays in the
        // temporary directory.
        if cfg!(unix) {
            let _ = std::fs::remove_dir_all(&self.copies);
        }
    }
}

fn watch_error(path: &Path, error: &notify::Error) -> PluginError {
    PluginError::Watch { path: path.to_path_buf(), message: error.to_string() }
}
