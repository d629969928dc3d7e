//! The desktop: threads, native dialogs, files, preferences and the plugin host.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Condvar, Mutex, mpsc};
use std::time::Duration;

use ptm_transforms::Effect;

use crate::file_browser::{DialogKind, DialogPurpose};
use crate::render::{RenderCore, RenderResult, RenderService, ViewRequest};
use crate::state::{Preferences, StateError, from_ron, to_ron};

/// Renders on one worker thread (which itself splits rows across all cores). Only the
/// newest request waits; older unstarted ones are dropped, so a fast light drag never
/// builds a queue.
pub struct ThreadedRenderer {
    shared: Arc<Shared>,
    results: mpsc::Receiver<RenderResult>,
    preparing: Arc<std::sync::atomic::AtomicBool>,
}

#[derive(Default)]
struct Shared {
    queue: Mutex<Queue>,
    changed: Condvar,
}

#[derive(Default)]
struct Queue {
    next: Option<ViewRequest>,
    running: bool,
    closed: bool,
}

impl ThreadedRenderer {
    /// Starts the worker; it asks `ctx` to repaint when a result is ready.
    pub fn new(ctx: egui::Context) -> Self {
        let shared = Arc::new(Shared::default());
        let (send, results) = mpsc::channel();
        let worker = Arc::clone(&shared);
        let preparing = Arc::<std::sync::atomic::AtomicBool>::default();
        let status = Arc::clone(&preparing);
        std::thread::Builder::new()
            .name("ptm-viewer render".into())
            .spawn(move || {
                let mut core = RenderCore::with_status(status);
                loop {
                    let request = {
                        let mut q = worker.queue.lock().unwrap_or_else(|e| e.into_inner());
                        while q.next.is_none() && !q.closed {
                            q = worker.changed.wait(q).unwrap_or_else(|e| e.into_inner());
                        }
                        if q.closed {
                            return;
                        }
                        q.running = true;
                        q.next.take()
                    };
                    let Some(request) = request else { continue };
                    let result = core.render(&request);
                    let stop = send.send(result).is_err();
                    worker.queue.lock().unwrap_or_else(|e| e.into_inner()).running = false;
                    worker.changed.notify_all();
                    ctx.request_repaint();
                    if stop {
                        return;
                    }
                }
            })
            .expect("the render thread starts");
        Self { shared, results, preparing }
    }
}

impl RenderService for ThreadedRenderer {
    fn submit(&mut self, request: ViewRequest) {
        self.shared.queue.lock().unwrap_or_else(|e| e.into_inner()).next = Some(request);
        self.shared.changed.notify_all();
    }

    fn poll(&mut self) -> Option<RenderResult> {
        self.results.try_iter().last()
    }

    fn busy(&self) -> bool {
        let q = self.shared.queue.lock().unwrap_or_else(|e| e.into_inner());
        q.running || q.next.is_some()
    }

    fn preparing(&self) -> bool {
        self.preparing.load(Ordering::Relaxed)
    }

    fn wait_idle(&mut self) {
        let mut q = self.shared.queue.lock().unwrap_or_else(|e| e.into_inner());
        while q.running || q.next.is_some() {
            q = self.shared.changed.wait(q).unwrap_or_else(|e| e.into_inner());
        }
    }
}

impl Drop for ThreadedRenderer {
    fn drop(&mut self) {
        self.shared.queue.lock().unwrap_or_else(|e| e.into_inner()).closed = true;
        self.shared.changed.notify_all();
    }
}

/// A thread that advances the animation phase sixty times a second while `running` is set,
/// as the seed's animation thread does, and asks for a repaint each tick.
pub fn start_animation(ctx: egui::Context, clock: Arc<crate::animation::AnimationClock>) {
    std::thread::Builder::new()
        .name("ptm-viewer animation".into())
        .spawn(move || {
            let tick = Duration::from_millis(16);
            while clock.running.load(Ordering::Relaxed) {
                std::thread::sleep(tick);
                clock.advance(tick.as_secs_f32());
                ctx.request_repaint();
            }
        })
        .expect("the animation thread starts");
}

/// What a native dialog did.
#[derive(Debug, PartialEq)]
pub enum NativeDialog {
    /// The user chose this path.
    Picked(PathBuf),
    /// The user closed the dialog.
    Cancelled,
    /// No dialog could be shown (no XDG desktop portal, no zenity): the caller falls back to
    /// the in-app file browser.
    Unavailable,
}

/// A native dialog that closes sooner than this without a path never appeared: rfd returns
/// `None` both for "cancelled" and for "no portal", and no person cancels this fast.
const DIALOG_FAILED_WITHIN: Duration = Duration::from_millis(300);

/// Shows the native dialog for `purpose` (blocking, as native dialogs are). Set
/// `PTM_VIEWER_DIALOG=builtin` to skip it (the in-app browser is then used).
pub fn native_dialog(purpose: &DialogPurpose) -> NativeDialog {
    if std::env::var_os("PTM_VIEWER_DIALOG").is_some_and(|v| v == "builtin") {
        return NativeDialog::Unavailable;
    }
    let started = std::time::Instant::now();
    let mut dialog = rfd::FileDialog::new().set_title(purpose.title());
    let extensions = purpose.extensions();
    if !extensions.is_empty() {
        dialog = dialog.add_filter(purpose.title(), extensions).add_filter("All files", &["*"]);
    }
    let picked = match purpose.kind() {
        DialogKind::Directory => dialog.pick_folder(),
        DialogKind::Save(name) => dialog.set_file_name(name).save_file(),
        DialogKind::Open => dialog.pick_file(),
    };
    match picked {
        Some(path) => NativeDialog::Picked(path),
        None if started.elapsed() < DIALOG_FAILED_WITHIN => NativeDialog::Unavailable,
        None => NativeDialog::Cancelled,
    }
}

/// Reads a text file.
pub fn read_text(path: &Path) -> Result<String, StateError> {
    std::fs::read_to_string(path).map_err(|source| StateError::Io { file: path.display().to_string(), source })
}

/// Writes a text file through [`ptm_io::atomic`]: a temporary file beside it, renamed into
/// place, so a crash or a full disk never leaves half a file where a good one was.
pub fn write_text(path: &Path, text: &str) -> Result<(), StateError> {
    use std::io::Write as _;
    ptm_io::atomic::write_atomically(path, |out| out.write_all(text.as_bytes()))
        .map_err(|source| StateError::Io { file: path.display().to_string(), source })
}

/// Where the preferences live: `$XDG_CONFIG_HOME/ptm-viewer/preferences.ron`, else
/// `$HOME/.config/ptm-viewer/preferences.ron`.
pub fn default_preferences_path() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("ptm-viewer").join("preferences.ron"))
}

/// Reads the preferences; a missing file means defaults.
pub fn load_preferences(path: &Path) -> Result<Preferences, StateError> {
    if !path.exists() {
        return Ok(Preferences::default());
    }
    from_ron(&read_text(path)?, &path.display().to_string())
}

/// Writes the preferences, creating their directory.
pub fn save_preferences(path: &Path, prefs: &Preferences) -> Result<(), StateError> {
    let name = path.display().to_string();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| StateError::Io { file: name.clone(), source })?;
    }
    write_text(path, &to_ron(prefs, &name)?)
}

/// The plugin libraries a path names: the path itself, or the libraries directly inside a
/// directory (`ptm_transforms::plugin_host::libraries_in`).
#[cfg(feature = "plugins")]
pub fn plugin_libraries(path: &Path) -> Result<Vec<PathBuf>, String> {
    if path.is_dir() {
        ptm_transforms::plugin_host::libraries_in(path).map_err(|e| e.to_string())
    } else {
        Ok(vec![path.to_path_buf()])
    }
}

/// Loads a plugin library and returns its effects (not registered).
#[cfg(feature = "plugins")]
pub fn load_plugin(path: &Path) -> Result<Vec<Arc<dyn Effect>>, String> {
    ptm_transforms::plugin_host::load(path).map(|p| p.effects).map_err(|e| e.to_string())
}

/// The plugin libraries loaded, their effects' names, and the watcher that loads each new
/// build (`ptm_transforms::plugin_host::PluginWatcher`).
#[derive(Default)]
pub struct PluginHost {
    libraries: Vec<(PathBuf, Vec<String>)>,
    #[cfg(feature = "plugins")]
    watcher: Option<ptm_transforms::plugin_host::PluginWatcher>,
}

/// A library's new build: its effects, or why it did not load.
pub type Rebuilt = (PathBuf, Result<Vec<Arc<dyn Effect>>, String>);

impl PluginHost {
    /// Records that `library` gave the effects `names`, and watches it for new builds. Returns
    /// why it cannot be watched, if it cannot (it stays loaded).
    pub fn loaded(&mut self, library: &Path, names: Vec<String>) -> Result<(), String> {
        match self.libraries.iter_mut().find(|(l, _)| l == library) {
            Some((_, old)) => *old = names,
            None => self.libraries.push((library.to_path_buf(), names)),
        }
        #[cfg(feature = "plugins")]
        {
            use ptm_transforms::plugin_host::PluginWatcher;
            if self.watcher.is_none() {
                self.watcher = Some(PluginWatcher::new().map_err(|e| e.to_string())?);
            }
            if let Some(w) = &mut self.watcher {
                w.watch(library).map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    }

    /// The libraries loaded.
    pub fn libraries(&self) -> impl Iterator<Item = &Path> {
        self.libraries.iter().map(|(l, _)| l.as_path())
    }

    /// The new builds seen since the last call (non-blocking).
    pub fn poll(&mut self) -> Vec<Rebuilt> {
        #[cfg(feature = "plugins")]
        if let Some(w) = &mut self.watcher {
            use ptm_transforms::plugin_host::PluginEvent;
            return w
                .poll()
                .into_iter()
                .filter_map(|event| match event {
                    PluginEvent::Reloaded { library, result } => Some((library, result.map_err(|e| e.to_string()))),
                    _ => None,
                })
                .collect();
        }
        Vec::new()
    }

    /// Whether a change is being watched for (libraries loaded) or waits to be loaded.
    pub fn watching(&self) -> bool {
        !self.libraries.is_empty()
    }

    /// `registry` with `library`'s new effects in place of its old ones
    /// (`ptm_transforms::plugin_host::swap`); records the new names.
    #[cfg(feature = "plugins")]
    pub fn swap(
        &mut self,
        registry: &ptm_transforms::EffectRegistry,
        library: &Path,
        effects: Vec<Arc<dyn Effect>>,
    ) -> Result<ptm_transforms::EffectRegistry, String> {
        let names: Vec<String> = effects.iter().map(|e| e.info().name.clone()).collect();
        let previous = self.libraries.iter().find(|(l, _)| l == library).map(|(_, n)| n.clone()).unwrap_or_default();
        let swapped =
            ptm_transforms::plugin_host::swap(registry, library, &previous, effects).map_err(|e| e.to_string())?;
        match self.libraries.iter_mut().find(|(l, _)| l == library) {
            Some((_, old)) => *old = names,
            None => self.libraries.push((library.to_path_buf(), names)),
        }
        Ok(swapped)
    }
}

#[cfg(not(feature = "plugins"))]
pub fn plugin_libraries(path: &Path) -> Result<Vec<PathBuf>, String> {
    Err(format!("{}: this build of the viewer has no plugin host (feature `plugins`)", path.display()))
}

#[cfg(not(feature = "plugins"))]
pub fn load_plugin(path: &Path) -> Result<Vec<Arc<dyn Effect>>, String> {
    plugin_libraries(path).map(|_| Vec::new())
}
