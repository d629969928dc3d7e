//! Everything that differs between the desktop and the web: threads, the file system, file
//! dialogs, the preferences file and plugins. The rest of the viewer is target-independent and
//! reaches these only through this module.
//!
//! On native targets background work runs on threads; on `wasm32` the same calls run inline
//! (the web build has no threads), and file access is left to the web entry point (bytes
//! handed to [`crate::ViewerApp::open_bytes`]).

use std::sync::Arc;

use ptm_transforms::EffectRegistry;

use crate::render::RenderService;

/// Runs `job` off the UI thread where there are threads, else now.
pub fn run_in_background(job: impl FnOnce() + Send + 'static) {
    #[cfg(not(target_arch = "wasm32"))]
    std::thread::spawn(job);
    #[cfg(target_arch = "wasm32")]
    job();
}

/// The render service of this target: a worker thread on native, inline on the web.
pub fn render_service(ctx: &egui::Context) -> Box<dyn RenderService> {
    #[cfg(not(target_arch = "wasm32"))]
    {
        Box::new(native::ThreadedRenderer::new(ctx.clone()))
    }
    #[cfg(target_arch = "wasm32")]
    {
        let _ = ctx;
        Box::new(crate::render::InlineRenderer::default())
    }
}

/// Loads plugin effects from a dynamic library into a registry and returns the new effects'
/// names. The plugin host lives in `ptm-transforms` (feature `plugins`); `main.rs` supplies it.
pub type PluginLoader = Arc<dyn Fn(&mut EffectRegistry, &std::path::Path) -> Result<Vec<String>, String> + Send + Sync>;

#[cfg(not(target_arch = "wasm32"))]
pub use native::*;

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::path::{Path, PathBuf};
    use std::sync::atomic::Ordering;
    use std::sync::{Arc, Condvar, Mutex, mpsc};
    use std::time::Duration;

    use crate::render::{RenderCore, RenderRequest, RenderResult, RenderService};
    use crate::state::{Preferences, StateError, from_ron, to_ron};

    /// Renders on one worker thread (which itself splits rows across all cores). Only the
    /// newest request waits; older unstarted ones are dropped, so a fast light drag never
    /// builds a queue.
    pub struct ThreadedRenderer {
        shared: Arc<Shared>,
        results: mpsc::Receiver<RenderResult>,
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
            std::thread::Builder::new()
                .name("ptm-viewer render".into())
                .spawn(move || {
                    let mut core = RenderCore::default();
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
            Self { shared, results }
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

    /// Asks for a file to open (blocking, as native dialogs are).
    pub fn pick_open_file() -> Option<PathBuf> {
        rfd::FileDialog::new()
            .set_title("Open a reflectance map")
            .add_filter("PTM, RTI, HSH, Relight", &["ptm", "rti", "hsh", "json"])
            .add_filter("All files", &["*"])
            .pick_file()
    }

    /// Asks for a directory (a Relight directory, or the plugin directory).
    pub fn pick_directory(title: &str) -> Option<PathBuf> {
        rfd::FileDialog::new().set_title(title).pick_folder()
    }

    /// Asks for any file to read (environment maps, plugins, view states).
    pub fn pick_any_file(title: &str, extensions: &[&str]) -> Option<PathBuf> {
        let mut dialog = rfd::FileDialog::new().set_title(title);
        if !extensions.is_empty() {
            dialog = dialog.add_filter(title, extensions);
        }
        dialog.pick_file()
    }

    /// Asks where to save a file.
    pub fn pick_save_file(title: &str, default_name: &str, extension: &str) -> Option<PathBuf> {
        rfd::FileDialog::new()
            .set_title(title)
            .set_file_name(default_name)
            .add_filter(extension, &[extension])
            .save_file()
    }

    /// Reads a text file.
    pub fn read_text(path: &Path) -> Result<String, StateError> {
        std::fs::read_to_string(path).map_err(|source| StateError::Io { file: path.display().to_string(), source })
    }

    /// Writes a text file.
    pub fn write_text(path: &Path, text: &str) -> Result<(), StateError> {
        std::fs::write(path, text).map_err(|source| StateError::Io { file: path.display().to_string(), source })
    }

    /// Whether a file exists.
    pub fn exists(path: &Path) -> bool {
        path.exists()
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

    /// The dynamic libraries in a plugin directory, sorted by name.
    pub fn plugin_files(dir: &Path) -> Result<Vec<PathBuf>, StateError> {
        let entries =
            std::fs::read_dir(dir).map_err(|source| StateError::Io { file: dir.display().to_string(), source })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == std::env::consts::DLL_EXTENSION))
            .collect();
        files.sort();
        Ok(files)
    }
}
