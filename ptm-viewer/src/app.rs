//! The viewer's state and what the user can do with it. Drawing is in `ui.rs`; platform
//! services (threads, files, dialogs, plugins) are in `platform.rs`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, mpsc};

use egui::{ColorImage, Rect, TextureHandle, TextureOptions};
use ptm_core::{Light, ReflectanceMap};
use ptm_transforms::{Effect, EffectRegistry, Frame, ParamValue, Params, Region};

use crate::animation::AnimationClock;
use crate::platform::{self, PluginLoader};
use crate::render::{DisplayMode, InlineRenderer, RenderCore, RenderRequest, RenderService};
use crate::state::{Bookmark, Bookmarks, Preferences, ViewState, bookmarks_path, from_ron, to_ron};
use crate::view::ViewTransform;

/// How far one arrow-key press moves the light (Shift: five times as far).
pub const LIGHT_NUDGE: f32 = 0.02;

/// How the viewer starts.
#[derive(Clone, Default)]
pub struct ViewerOptions {
    /// A file to open at start; without one the built-in sample is shown.
    pub file: Option<PathBuf>,
    /// The side of the built-in sample (default [`crate::sample::DEFAULT_SAMPLE_SIZE`]).
    pub sample_size: Option<u32>,
    /// Render on the UI thread at once instead of on the worker (tests that need
    /// deterministic frames; the web build always does).
    pub inline_rendering: bool,
    /// Where preferences are kept; `None` keeps them in memory only.
    pub preferences_path: Option<PathBuf>,
    /// Loads plugin libraries into the registry; `None` when the build has no plugin host.
    pub plugin_loader: Option<PluginLoader>,
    /// Plugins to load at start.
    pub plugins: Vec<PathBuf>,
    /// A plugin directory to load at start (besides the one in the preferences).
    pub plugin_dir: Option<PathBuf>,
    /// Whether the status bar shows the measured render time (snapshot tests turn it off, as
    /// a time is never the same twice).
    pub hide_frame_time: bool,
    /// Save a screenshot of the window here once the first view is rendered, then close.
    pub screenshot: Option<PathBuf>,
}

/// The map on show.
pub(crate) struct Document {
    pub map: Arc<ReflectanceMap>,
    /// The file it came from; `None` for the sample.
    pub path: Option<String>,
    /// The reader that read it, or "sample".
    pub reader: String,
}

/// A message in the window.
#[derive(Clone, Debug, PartialEq)]
pub struct Notice {
    /// The text.
    pub text: String,
    /// Whether it is an error (shown in red).
    pub error: bool,
}

/// A file being read on a background thread.
pub(crate) struct PendingLoad {
    pub name: String,
    pub done: Arc<AtomicU64>,
    pub total: Arc<AtomicU64>,
    pub result: mpsc::Receiver<Result<(ptm_io::Loaded, Option<String>), String>>,
    /// A view to apply once the map is there (loading a saved view state).
    pub then_apply: Option<ViewState>,
}

/// What the texture on screen shows.
pub(crate) struct Shown {
    pub region: Region,
    pub image: Arc<ColorImage>,
    pub generation: u64,
}

/// The key that decides whether the view needs a new render.
#[derive(Clone, PartialEq)]
struct RequestKey {
    map: usize,
    effect: String,
    params: Params,
    mode: DisplayMode,
    light: Light,
    region: Region,
}

/// The `--screenshot` run: wait for the first rendered view, grab the window, close.
pub(crate) struct ScreenshotPlan {
    pub path: PathBuf,
    pub frames_after_ready: u32,
    pub requested: bool,
    pub finished: Arc<std::sync::atomic::AtomicBool>,
}

/// The viewer: the map, the effect and its parameters, the light, the view, and the
/// services that render and load without blocking the interface.
pub struct ViewerApp {
    pub(crate) options: ViewerOptions,
    pub(crate) ctx: egui::Context,
    pub(crate) registry: EffectRegistry,
    pub(crate) doc: Document,
    pub(crate) effect: Arc<dyn Effect>,
    pub(crate) params: Params,
    pub(crate) light: Light,
    pub(crate) mode: DisplayMode,
    pub(crate) view: ViewTransform,
    pub(crate) viewport: Option<Rect>,
    pub(crate) renderer: Box<dyn RenderService>,
    generation: u64,
    last_request: Option<RequestKey>,
    pub(crate) texture: Option<TextureHandle>,
    pub(crate) shown: Option<Shown>,
    pub(crate) frame_ms: Option<f64>,
    pub(crate) render_error: Option<String>,
    pub(crate) notices: Vec<Notice>,
    pub(crate) loading: Option<PendingLoad>,
    pub(crate) jobs: Vec<mpsc::Receiver<Notice>>,
    pub(crate) animation: Arc<AnimationClock>,
    pub(crate) cursor_pixel: Option<[u32; 2]>,
    pub(crate) hemisphere: Option<([u32; 2], TextureHandle)>,
    pub(crate) bookmarks: Bookmarks,
    pub(crate) new_bookmark: String,
    pub(crate) prefs: Preferences,
    pub(crate) show_preferences: bool,
    pub(crate) screenshot: Option<ScreenshotPlan>,
}

impl ViewerApp {
    /// Starts the viewer in `ctx` (eframe's creation context gives it).
    pub fn new(ctx: &egui::Context, options: ViewerOptions) -> Self {
        let renderer: Box<dyn RenderService> =
            if options.inline_rendering { Box::new(InlineRenderer::default()) } else { platform::render_service(ctx) };
        let registry = EffectRegistry::with_builtins();
        let effect = registry.default_effect().expect("there is at least one built-in effect").clone();
        let params = Params::defaults(&effect.info().params);
        let size = options.sample_size.unwrap_or(crate::sample::DEFAULT_SAMPLE_SIZE);
        let map = crate::sample::generate(size).expect("the sample's sizes are consistent");
        let screenshot = options.screenshot.clone().map(|path| ScreenshotPlan {
            path,
            frames_after_ready: 0,
            requested: false,
            finished: Arc::default(),
        });
        let mut app = Self {
            ctx: ctx.clone(),
            registry,
            doc: Document { map: Arc::new(map), path: None, reader: "sample".into() },
            effect,
            params,
            light: Light::from_angles(2.4, 0.6),
            mode: DisplayMode::Relit,
            view: ViewTransform::default(),
            viewport: None,
            renderer,
            generation: 0,
            last_request: None,
            texture: None,
            shown: None,
            frame_ms: None,
            render_error: None,
            notices: Vec::new(),
            loading: None,
            jobs: Vec::new(),
            animation: Arc::default(),
            cursor_pixel: None,
            hemisphere: None,
            bookmarks: Bookmarks::default(),
            new_bookmark: String::new(),
            prefs: Preferences::default(),
            show_preferences: false,
            screenshot,
            options,
        };
        app.start_native();
        app
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn start_native(&mut self) {
        if let Some(path) = &self.options.preferences_path {
            match platform::load_preferences(path) {
                Ok(prefs) => self.prefs = prefs,
                Err(e) => self.error(e.to_string()),
            }
        }
        let mut dirs: Vec<PathBuf> = self.options.plugin_dir.iter().cloned().collect();
        dirs.extend(self.prefs.plugin_dir.as_ref().map(PathBuf::from));
        for dir in dirs {
            self.load_plugin_dir(&dir);
        }
        for plugin in self.options.plugins.clone() {
            self.load_plugin(&plugin);
        }
        if let Some(file) = self.options.file.clone() {
            self.open_path(&file);
        }
    }

    #[cfg(target_arch = "wasm32")]
    fn start_native(&mut self) {}

    // ----- What tests and the web entry point use -----

    /// The map on show.
    pub fn map(&self) -> &Arc<ReflectanceMap> {
        &self.doc.map
    }

    /// The file on show; `None` for the sample.
    pub fn file(&self) -> Option<&str> {
        self.doc.path.as_deref()
    }

    /// The effects the selector offers.
    pub fn registry(&self) -> &EffectRegistry {
        &self.registry
    }

    /// Adds effects (the web build's own, or plugins loaded by the caller).
    pub fn registry_mut(&mut self) -> &mut EffectRegistry {
        &mut self.registry
    }

    /// The current effect's name.
    pub fn effect_name(&self) -> &str {
        &self.effect.info().name
    }

    /// The current parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The light.
    pub fn light(&self) -> Light {
        self.light
    }

    /// Sets the light.
    pub fn set_light(&mut self, light: Light) {
        self.light = light;
    }

    /// The view transform.
    pub fn view(&self) -> ViewTransform {
        self.view
    }

    /// Where the image area was last drawn, in points.
    pub fn image_rect(&self) -> Option<Rect> {
        self.viewport
    }

    /// The image on screen now, and the map region it shows.
    pub fn shown_image(&self) -> Option<(&ColorImage, Region)> {
        self.shown.as_ref().map(|s| (&*s.image, s.region))
    }

    /// Messages shown in the window, oldest first.
    pub fn notices(&self) -> &[Notice] {
        &self.notices
    }

    /// Whether a file is being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// Whether background work (load, render, saves) is still going.
    pub fn is_busy(&self) -> bool {
        self.loading.is_some() || self.renderer.busy() || !self.jobs.is_empty()
    }

    /// Blocks until the render worker is idle (tests; the interface never waits).
    pub fn wait_for_render(&mut self) {
        self.renderer.wait_idle();
    }

    /// The named bookmarks of the image on show.
    pub fn bookmarks(&self) -> &Bookmarks {
        &self.bookmarks
    }

    /// The preferences.
    pub fn preferences(&self) -> &Preferences {
        &self.prefs
    }

    /// Chooses the effect named `name`, keeping the values of parameters it shares with the
    /// old one (ambient light, typically).
    pub fn set_effect(&mut self, name: &str) -> Result<(), String> {
        let effect = self.registry.lookup(name).map_err(|e| e.to_string())?.clone();
        let info = effect.info();
        effect
            .supports(self.doc.map.basis(), self.doc.map.layout())
            .map_err(|reason| format!("{} cannot show this map: {reason}", info.label))?;
        let mut params = Params::defaults(&info.params);
        for desc in &info.params {
            if let Some(old) = self.params.get(&desc.name)
                && desc.check(&info.name, old).is_ok()
            {
                params.set(desc.name.clone(), old.clone());
            }
        }
        self.params = params;
        self.effect = effect;
        Ok(())
    }

    /// Sets one parameter of the current effect (checked when rendered).
    pub fn set_param(&mut self, name: &str, value: ParamValue) {
        self.params.set(name, value);
    }

    /// Every parameter back to its default.
    pub fn reset_params(&mut self) {
        self.params = Params::defaults(&self.effect.info().params);
    }

    /// Relit view or normals.
    pub fn set_mode(&mut self, mode: DisplayMode) {
        self.mode = mode;
    }

    /// What would be saved as the view state.
    pub fn view_state(&self) -> ViewState {
        ViewState {
            file: self.doc.path.clone(),
            effect: self.effect.info().name.clone(),
            params: self.params.clone(),
            light: self.light,
            view: self.view,
            mode: self.mode,
        }
    }

    /// Shows a saved view of the map on show (the file is not reopened; see
    /// [`ViewerApp::load_view_state`]).
    pub fn apply_view(&mut self, state: &ViewState) {
        match self.set_effect(&state.effect) {
            Ok(()) => {
                let info = self.effect.info();
                match Params::resolve(&info.name, &info.params, &state.params) {
                    Ok(p) => self.params = p,
                    Err(e) => self.error(format!("saved parameters ignored: {e}")),
                }
            }
            Err(e) => self.error(e),
        }
        self.light = state.light;
        self.view = state.view;
        self.mode = state.mode;
    }

    /// Adds (or replaces) a bookmark of the current view and writes the bookmarks file.
    pub fn add_bookmark(&mut self, name: &str) {
        let name = name.trim();
        if name.is_empty() {
            return;
        }
        let state = ViewState { file: None, ..self.view_state() };
        self.bookmarks.put(Bookmark { name: name.to_owned(), state });
        self.save_bookmarks();
    }

    /// Removes a bookmark and writes the bookmarks file.
    pub fn remove_bookmark(&mut self, name: &str) {
        self.bookmarks.remove(name);
        self.save_bookmarks();
    }

    /// Shows a bookmark.
    pub fn go_to_bookmark(&mut self, name: &str) {
        if let Some(b) = self.bookmarks.bookmarks.iter().find(|b| b.name == name).cloned() {
            self.apply_view(&b.state);
        }
    }

    /// Shows the built-in sample.
    pub fn open_sample(&mut self) {
        let size = self.options.sample_size.unwrap_or(crate::sample::DEFAULT_SAMPLE_SIZE);
        match crate::sample::generate(size) {
            Ok(map) => self.show_map(map, None, "sample".into(), Bookmarks::default()),
            Err(e) => self.error(e.to_string()),
        }
    }

    /// Reads a file held in memory (the web build's drop and file picker), on this thread.
    pub fn open_bytes(&mut self, name: &str, bytes: &[u8]) {
        match ptm_io::Registry::with_builtins().read_bytes(bytes, name) {
            Ok(loaded) => {
                self.warn_all(&loaded.warnings);
                self.show_map(loaded.map, None, loaded.reader.into(), Bookmarks::default());
            }
            Err(e) => self.error(e.to_string()),
        }
    }

    pub(crate) fn show_map(&mut self, map: ReflectanceMap, path: Option<String>, reader: String, marks: Bookmarks) {
        self.doc = Document { map: Arc::new(map), path, reader };
        self.bookmarks = marks;
        self.view = ViewTransform::default();
        self.hemisphere = None;
        self.cursor_pixel = None;
        if let Err(e) = self.effect.supports(self.doc.map.basis(), self.doc.map.layout()) {
            let fallback = self.registry.default_effect().map(|e| e.info().name.clone()).unwrap_or_default();
            self.notice(format!("{}: {e}; showing {fallback} instead", self.effect.info().label), true);
            let _ = self.set_effect(&fallback);
        }
    }

    pub(crate) fn notice(&mut self, text: String, error: bool) {
        self.notices.push(Notice { text, error });
        // Keep the window readable when something fails repeatedly.
        if self.notices.len() > 6 {
            self.notices.remove(0);
        }
    }

    pub(crate) fn error(&mut self, text: impl Into<String>) {
        self.notice(text.into(), true);
    }

    fn warn_all(&mut self, warnings: &[String]) {
        for w in warnings {
            self.notice(format!("warning: {w}"), false);
        }
    }

    // ----- Per frame -----

    /// Takes in finished background work: loads, renders, saves.
    pub(crate) fn poll_background(&mut self) {
        if let Some(load) = &self.loading
            && let Ok(result) = load.result.try_recv()
        {
            let load = self.loading.take().expect("checked above");
            match result {
                Ok((loaded, marks)) => self.finish_load(load, loaded, marks),
                Err(e) => self.error(e),
            }
        }
        let mut finished = Vec::new();
        self.jobs.retain(|job| match job.try_recv() {
            Ok(n) => {
                finished.push(n);
                false
            }
            Err(mpsc::TryRecvError::Empty) => true,
            Err(mpsc::TryRecvError::Disconnected) => false,
        });
        for n in finished {
            self.notice(n.text, n.error);
        }
        if let Some(result) = self.renderer.poll() {
            match result {
                Ok(out) if self.shown.as_ref().is_none_or(|s| out.generation > s.generation) => {
                    self.frame_ms = Some(out.millis);
                    self.render_error = None;
                    self.upload(out.image, out.region, out.generation);
                }
                Ok(_) => {}
                // Shown over the image rather than as a notice: a failing effect fails on
                // every light move.
                Err(f) => self.render_error = Some(f.message),
            }
        }
    }

    fn finish_load(&mut self, load: PendingLoad, loaded: ptm_io::Loaded, marks: Option<String>) {
        self.warn_all(&loaded.warnings);
        let bookmarks = match marks.map(|text| from_ron::<Bookmarks>(&text, &bookmarks_path(&load.name))) {
            Some(Ok(b)) => b,
            Some(Err(e)) => {
                self.error(format!("bookmarks not read: {e}"));
                Bookmarks::default()
            }
            None => Bookmarks::default(),
        };
        self.prefs.remember(&load.name);
        self.save_preferences();
        self.show_map(loaded.map, Some(load.name), loaded.reader.into(), bookmarks);
        if let Some(state) = load.then_apply {
            self.apply_view(&state);
        }
    }

    fn upload(&mut self, image: ColorImage, region: Region, generation: u64) {
        let image = Arc::new(image);
        let options = self.texture_options();
        match &mut self.texture {
            Some(tex) if tex.size() == image.size => tex.set_partial([0, 0], image.clone(), options),
            Some(tex) => tex.set(image.clone(), options),
            None => self.texture = Some(self.ctx.load_texture("ptm-view", image.clone(), options)),
        }
        self.shown = Some(Shown { region, image, generation });
    }

    /// Nearest-neighbour when map pixels are larger than screen pixels, so that a close look
    /// shows the data, not interpolation.
    pub(crate) fn texture_options(&self) -> TextureOptions {
        if self.view.zoom * self.ctx.pixels_per_point() > 1.5 {
            TextureOptions::NEAREST
        } else {
            TextureOptions::LINEAR
        }
    }

    /// Asks for a render of what the view shows, unless exactly that was asked for last.
    pub(crate) fn request_render(&mut self, viewport: Rect) {
        let map = &self.doc.map;
        let size = [map.width(), map.height()];
        if self.view.fit {
            self.view = ViewTransform::fitted(size, viewport);
        }
        let max_side = self.ctx.input(|i| i.max_texture_side) as u32;
        let Some(region) = self.view.visible_region(viewport, size, self.ctx.pixels_per_point(), max_side) else {
            return;
        };
        let key = RequestKey {
            map: Arc::as_ptr(map) as usize,
            effect: self.effect.info().name.clone(),
            params: self.params.clone(),
            mode: self.mode,
            light: self.light,
            region,
        };
        if self.last_request.as_ref() == Some(&key) {
            return;
        }
        self.last_request = Some(key);
        self.generation += 1;
        self.renderer.submit(RenderRequest {
            map: map.clone(),
            effect: self.effect.clone(),
            params: self.params.clone(),
            mode: self.mode,
            frame: Frame { light: self.light, region },
            generation: self.generation,
        });
    }

    /// Whether the view on screen is the one last asked for.
    pub(crate) fn view_is_current(&self) -> bool {
        self.shown.as_ref().is_some_and(|s| s.generation == self.generation) && !self.renderer.busy()
    }

    /// Starts or stops the light's animation.
    pub fn set_animating(&mut self, on: bool) {
        let was = self.animation.running.swap(on, Ordering::Relaxed);
        if on && !was {
            self.animation.start_from(self.light);
            #[cfg(not(target_arch = "wasm32"))]
            platform::start_animation(self.ctx.clone(), self.animation.clone());
        }
    }

    /// Whether the light is animated.
    pub fn is_animating(&self) -> bool {
        self.animation.running.load(Ordering::Relaxed)
    }

    /// Follows the animation: on the web the frame time drives it.
    pub(crate) fn follow_animation(&mut self) {
        if !self.is_animating() {
            return;
        }
        #[cfg(target_arch = "wasm32")]
        {
            self.animation.advance(self.ctx.input(|i| i.stable_dt));
            self.ctx.request_repaint();
        }
        self.light = self.animation.light();
    }

    /// The reflectance-function image of the pixel under the cursor.
    pub(crate) fn update_hemisphere(&mut self) {
        let Some(pixel) = self.cursor_pixel else { return };
        if self.hemisphere.as_ref().is_some_and(|(p, _)| *p == pixel) {
            return;
        }
        let image = crate::widgets::reflectance_image(&self.doc.map, pixel[0], pixel[1], 96);
        match &mut self.hemisphere {
            Some((p, tex)) => {
                tex.set_partial([0, 0], image, TextureOptions::LINEAR);
                *p = pixel;
            }
            None => {
                let tex = self.ctx.load_texture("ptm-reflectance", image, TextureOptions::LINEAR);
                self.hemisphere = Some((pixel, tex));
            }
        }
    }

    // ----- Saving -----

    /// The current view (effect, parameters, mode, light) of the whole map at full resolution:
    /// what snapshots save (and the web build's download and benchmark render).
    pub(crate) fn full_view_request(&self) -> RenderRequest {
        RenderRequest {
            map: self.doc.map.clone(),
            effect: self.effect.clone(),
            params: self.params.clone(),
            mode: self.mode,
            frame: Frame { light: self.light, region: Region::full(&self.doc.map) },
            generation: 0,
        }
    }

    /// Renders the current view of the whole map at full resolution and saves it as PNG, on
    /// a background thread where there is one.
    pub fn save_snapshot(&mut self, path: &Path) {
        let request = self.full_view_request();
        let path = path.to_path_buf();
        let (send, receive) = mpsc::channel();
        let ctx = self.ctx.clone();
        platform::run_in_background(move || {
            let notice = match write_snapshot(&request, &path) {
                Ok(()) => Notice { text: format!("saved {}", path.display()), error: false },
                Err(e) => Notice { text: e, error: true },
            };
            let _ = send.send(notice);
            ctx.request_repaint();
        });
        self.jobs.push(receive);
    }

    /// Saves the view state as RON.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn save_view_state(&mut self, path: &Path) {
        let name = path.display().to_string();
        let result = to_ron(&self.view_state(), &name).and_then(|text| platform::write_text(path, &text));
        match result {
            Ok(()) => self.notice(format!("saved {name}"), false),
            Err(e) => self.error(e.to_string()),
        }
    }

    /// Loads a view state saved as RON: opens its file (or the sample) and shows the view.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load_view_state(&mut self, path: &Path) {
        let name = path.display().to_string();
        let state = match platform::read_text(path).and_then(|t| from_ron::<ViewState>(&t, &name)) {
            Ok(s) => s,
            Err(e) => return self.error(e.to_string()),
        };
        match &state.file {
            Some(file) if self.doc.path.as_deref() != Some(file) => {
                self.start_load(Path::new(file), Some(state.clone()));
            }
            Some(_) => self.apply_view(&state),
            None => {
                if self.doc.path.is_some() {
                    self.open_sample();
                }
                self.apply_view(&state);
            }
        }
    }

    fn save_bookmarks(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        if let Some(image) = self.doc.path.clone() {
            let file = bookmarks_path(&image);
            let result = to_ron(&self.bookmarks, &file).and_then(|t| platform::write_text(Path::new(&file), &t));
            if let Err(e) = result {
                self.error(format!("bookmarks not saved: {e}"));
            }
        }
    }

    pub(crate) fn save_preferences(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        if let Some(path) = self.options.preferences_path.clone()
            && let Err(e) = platform::save_preferences(&path, &self.prefs)
        {
            self.error(format!("preferences not saved: {e}"));
        }
    }

    // ----- Native: files and plugins -----

    /// Opens a file (or a Relight directory) on a background thread; the current map stays
    /// until the new one is read, and stays if it cannot be.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open_path(&mut self, path: &Path) {
        self.start_load(path, None);
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn start_load(&mut self, path: &Path, then_apply: Option<ViewState>) {
        let name = path.display().to_string();
        let done = Arc::new(AtomicU64::new(0));
        let total = Arc::new(AtomicU64::new(0));
        let (send, result) = mpsc::channel();
        let (d, t, ctx, path) = (done.clone(), total.clone(), self.ctx.clone(), path.to_path_buf());
        platform::run_in_background(move || {
            let progress = |now: u64, all: u64| {
                d.store(now, Ordering::Relaxed);
                t.store(all, Ordering::Relaxed);
                ctx.request_repaint();
            };
            let outcome = ptm_io::Registry::with_builtins()
                .open_with_progress(&path, Some(&progress))
                .map(|loaded| {
                    let marks = bookmarks_path(&path.display().to_string());
                    (loaded, std::fs::read_to_string(marks).ok())
                })
                .map_err(|e| e.to_string());
            let _ = send.send(outcome);
            ctx.request_repaint();
        });
        self.loading = Some(PendingLoad { name, done, total, result, then_apply });
    }

    /// Loads a plugin library; its effects join the selector.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load_plugin(&mut self, path: &Path) {
        let Some(loader) = self.options.plugin_loader.clone() else {
            return self.error(format!("{}: this build of the viewer has no plugin host", path.display()));
        };
        match loader(&mut self.registry, path) {
            Ok(names) => self.notice(format!("{}: added {}", path.display(), names.join(", ")), false),
            Err(e) => self.error(format!("{}: {e}", path.display())),
        }
    }

    /// Loads every plugin library in a directory.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load_plugin_dir(&mut self, dir: &Path) {
        match platform::plugin_files(dir) {
            Ok(files) => {
                for f in files {
                    self.load_plugin(&f);
                }
            }
            Err(e) => self.error(e.to_string()),
        }
    }

    /// Sets the plugin directory in the preferences and loads its plugins.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn set_plugin_dir(&mut self, dir: &Path) {
        self.prefs.plugin_dir = Some(dir.display().to_string());
        self.save_preferences();
        self.load_plugin_dir(dir);
    }
}

/// Renders a request at full resolution and writes it as PNG.
fn write_snapshot(request: &RenderRequest, path: &Path) -> Result<(), String> {
    let out = RenderCore::default().render(request).map_err(|f| f.message)?;
    let [w, h] = out.image.size;
    let bytes: &[u8] = bytemuck::cast_slice(&out.image.pixels);
    image::save_buffer_with_format(
        path,
        bytes,
        w as u32,
        h as u32,
        image::ExtendedColorType::Rgba8,
        image::ImageFormat::Png,
    )
    .map_err(|e| format!("{}: {e}", path.display()))
}
