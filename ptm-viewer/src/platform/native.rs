//! The desktop: threads, native dialogs, files, preferences and the plugin host.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Condvar, Mutex, mpsc};
use std::time::Duration;

use ptm_transforms::Effect;

use crate::file_browser::{DialogKind, DialogPurpose};
use crate::render::{RenderCore, RenderRequest, RenderResult, RenderService};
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
    next: Option<RenderRequest>,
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
    fn submit(&mut self, request: RenderRequest) {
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

/// Writes a text file atomically: a temporary file beside it, renamed into place, so a crash
/// or a full disk never leaves half a file where a good one was.
pub fn write_text(path: &Path, text: &str) -> Result<(), StateError> {
    let io = |source| StateError::Io { file: path.display().to_string(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let temp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    std::fs::write(&temp, text).map_err(io)?;
    std::fs::rename(&temp, path).map_err(|e| {
        let _ = std::fs::remove_file(&temp);
        io(e)
    })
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

/// The entries of `PTM_PLUGIN_PATH`, as the plugin host reads them.
#[cfg(feature = "plugins")]
pub fn plugin_path_from_env() -> Vec<PathBuf> {
    ptm_transforms::plugin_host::paths_from_env()
}

/// Loads a plugin library and returns its effects (not registered).
#[cfg(feature = "plugins")]
pub fn load_plugin(path: &Path) -> Result<Vec<Arc<dyn Effect>>, String> {
    ptm_transforms::plugin_host::load(path).map(|p| p.effects).map_err(|e| e.to_string())
}

/// Loads a fresh build of a plugin library: libraries are never unloaded and the system
/// loader hands back the old one for a path it has seen, so the new file is copied to a
/// path of its own first.
#[cfg(feature = "plugins")]
pub fn reload_plugin(path: &Path) -> Result<Vec<Arc<dyn Effect>>, String> {
    static RELOADS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = RELOADS.fetch_add(1, Ordering::Relaxed);
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = std::env::temp_dir().join(format!("ptm-viewer-reload-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let copy = dir.join(format!("{stem}-{n}.{}", std::env::consts::DLL_EXTENSION));
    std::fs::copy(path, &copy).map_err(|e| format!("{}: {e}", path.display()))?;
    ptm_transforms::plugin_host::load(&copy).map(|p| p.effects).map_err(|e| e.to_string().replace(&copy.display().to_string(), &path.display().to_string()))
}

#[cfg(not(feature = "plugins"))]
pub fn plugin_libraries(path: &Path) -> Result<Vec<PathBuf>, String> {
    Err(format!("{}: this build of the viewer has no plugin host (feature `plugins`)", path.display()))
}

#[cfg(not(feature = "plugins"))]
pub fn plugin_path_from_env() -> Vec<PathBuf> {
    Vec::new()
}

#[cfg(not(feature = "plugins"))]
pub fn load_plugin(path: &Path) -> Result<Vec<Arc<dyn Effect>>, String> {
    plugin_libraries(path).map(|_| Vec::new())
}

#[cfg(not(feature = "plugins"))]
pub fn reload_plugin(path: &Path) -> Result<Vec<Arc<dyn Effect>>, String> {
    load_plugin(path)
}
