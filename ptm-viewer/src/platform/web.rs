//! The web entry point: the same [`ViewerApp`] in a browser page's canvas (`web/index.html`,
//! built by `scripts/web-build.sh`). Compiled only for `wasm32`.
//!
//! What differs from the desktop lives here: files come as bytes from the browser's file
//! picker or from a drop (read asynchronously, then handed to [`ViewerApp::open_bytes`]),
//! snapshots are offered as PNG downloads, the view state is kept in the browser's local
//! storage (eframe persistence), and there are no plugins (a browser cannot load native
//! libraries). Everything else — effects and their controls, light dragging, animation, zoom
//! and pan — is the shared viewer.
//!
//! The page's query string can ask for a larger map, to measure single-threaded relighting:
//! `?lrgb=2048` shows a generated 2048 × 2048 LRGB PTM instead of the sample, and `&bench=N`
//! then relights the whole map N times at full resolution and logs the times. Progress is
//! reported to the page for tests in `document.body.dataset`: `ptmState` becomes `running`
//! once the first view is on screen (`failed` if the viewer cannot start), `ptmFrameMs` holds
//! the latest render time and `ptmBench` the benchmark's summary.

use std::cell::RefCell;

use egui::Ui;
use ptm_core::{Light, ReflectanceMap};
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use web_time::Instant;

use crate::render::RenderCore;
use crate::state::{ViewState, from_ron, to_ron};
use crate::{Command, ViewerApp, ViewerOptions};

/// The canvas the viewer runs in (`web/index.html`).
const CANVAS_ID: &str = "ptm_canvas";
/// Where the view state is kept in local storage.
const VIEW_STATE_KEY: &str = "ptm-viewer.view-state";
/// Files the picker accepts. Relight directories need a file system, so they are not offered.
const ACCEPTED_FILES: &str = ".ptm,.rti,.hsh";
/// The largest generated map the query string may ask for (16 bytes per pixel).
const MAX_GENERATED_SIDE: u32 = 4096;
/// How often the latest render time is written to the console while the view changes.
const FRAME_LOG_INTERVAL_MS: f64 = 1000.0;

/// A file the browser has read, or why it could not.
type Incoming = Result<(String, Vec<u8>), String>;

thread_local! {
    /// Files read by the browser's asynchronous callbacks, waiting for the next frame. The web
    /// build has one thread, so a thread-local queue is shared by the callbacks and the app.
    static INCOMING: RefCell<Vec<Incoming>> = const { RefCell::new(Vec::new()) };
}

/// Starts the viewer when the module loads (`init()` in `web/index.html`).
#[wasm_bindgen(start)]
pub fn start() {
    // A second logger is refused when the module is started twice; the first one stays.
    let _ = eframe::WebLogger::init(log::LevelFilter::Info);
    let request = PageRequest::from_location();
    wasm_bindgen_futures::spawn_local(async move {
        if let Err(message) = run(request).await {
            log::error!("ptm-viewer: {message}");
            set_page_state("ptmState", "failed");
            if let Some(status) = document().and_then(|d| d.get_element_by_id("ptm_status")) {
                status.set_class_name("error");
                status.set_text_content(Some(&format!("The viewer could not start: {message}")));
            }
        }
    });
}

async fn run(request: PageRequest) -> Result<(), String> {
    let canvas = document()
        .and_then(|d| d.get_element_by_id(CANVAS_ID))
        .ok_or_else(|| format!("the page has no element #{CANVAS_ID}"))?
        .dyn_into::<web_sys::HtmlCanvasElement>()
        .map_err(|_| format!("#{CANVAS_ID} is not a canvas"))?;
    eframe::WebRunner::new()
        .start(canvas, eframe::WebOptions::default(), Box::new(move |cc| Ok(Box::new(WebViewer::new(cc, request)))))
        .await
        .map_err(|e| format!("{e:?}"))
}

/// What the page's query string asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct PageRequest {
    /// Show a generated LRGB map of this side instead of the sample.
    lrgb_side: Option<u32>,
    /// Relight the whole map this many times at full resolution and log the times.
    bench_frames: u32,
}

impl PageRequest {
    fn from_location() -> Self {
        let search = web_sys::window().and_then(|w| w.location().search().ok()).unwrap_or_default();
        Self::parse(&search)
    }

    /// Reads `?lrgb=SIDE&bench=N`; anything else is ignored, so a bad link still opens.
    fn parse(search: &str) -> Self {
        let mut request = Self::default();
        for pair in search.trim_start_matches('?').split('&') {
            let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
            match (key, value.parse::<u32>()) {
                ("lrgb", Ok(side)) if (16..=MAX_GENERATED_SIDE).contains(&side) => request.lrgb_side = Some(side),
                ("bench", Ok(frames)) => request.bench_frames = frames.min(100),
                _ => {}
            }
        }
        request
    }
}

/// The viewer plus what only the web needs: files from the browser, local storage, and the
/// page-visible progress that tests and measurements read.
struct WebViewer {
    app: ViewerApp,
    request: PageRequest,
    shown_once: bool,
    benchmarked: bool,
    last_frame_ms: Option<f64>,
    last_frame_log: Option<Instant>,
}

impl WebViewer {
    fn new(cc: &eframe::CreationContext<'_>, request: PageRequest) -> Self {
        // One thread: a smaller sample than the desktop's, generated at start.
        let options = ViewerOptions { inline_rendering: true, sample_size: Some(256), ..ViewerOptions::default() };
        let mut app = ViewerApp::new(&cc.egui_ctx, options);
        if let Some(side) = request.lrgb_side {
            match generated_lrgb(side) {
                Ok(map) => app.show_generated(map, "generated LRGB"),
                Err(e) => app.error(format!("generated map: {e}")),
            }
        }
        if let Some(text) = cc.storage.and_then(|s| s.get_string(VIEW_STATE_KEY)) {
            match from_ron::<ViewState>(&text, "local storage") {
                Ok(state) => app.handle(Command::ApplyView(state)),
                Err(e) => app.error(format!("saved view ignored: {e}")),
            }
        }
        Self { app, request, shown_once: false, benchmarked: false, last_frame_ms: None, last_frame_log: None }
    }

    fn take_incoming(&mut self) {
        for file in INCOMING.with(|queue| std::mem::take(&mut *queue.borrow_mut())) {
            match file {
                Ok((name, bytes)) => self.app.open_bytes(&name, &bytes),
                Err(message) => self.app.error(message),
            }
        }
    }

    /// Tells the page what is on screen, and logs render times at a readable rate.
    fn report(&mut self) {
        let Some((image, region)) = self.app.shown_image() else { return };
        let [width, height] = image.size;
        if !self.shown_once {
            self.shown_once = true;
            let map = self.app.map();
            log::info!("ptm-viewer: showing a {}×{} {} map", map.width(), map.height(), map.layout().name());
            set_page_state("ptmState", "running");
        }
        let Some(ms) = self.app.frame_ms else { return };
        if self.last_frame_ms == Some(ms) {
            return;
        }
        self.last_frame_ms = Some(ms);
        set_page_state("ptmFrameMs", &format!("{ms:.2}"));
        let due = self.last_frame_log.is_none_or(|t| t.elapsed().as_secs_f64() * 1000.0 >= FRAME_LOG_INTERVAL_MS);
        if due {
            self.last_frame_log = Some(Instant::now());
            log::info!(
                "ptm-viewer: rendered {width}×{height} px (map region {}×{} at step {}) in {ms:.1} ms",
                region.width,
                region.height,
                region.step
            );
        }
    }

    /// Relights the whole map at full resolution `bench_frames` times, each under a new light,
    /// and logs the times: the single-threaded cost of one frame with nothing skipped.
    fn benchmark(&mut self) {
        if self.benchmarked || !self.shown_once || self.request.bench_frames == 0 {
            return;
        }
        self.benchmarked = true;
        let map = self.app.map().clone();
        let mut request = self.app.full_view_request();
        let mut core = RenderCore::default();
        let mut times = Vec::new();
        for i in 0..self.request.bench_frames {
            let azimuth = i as f32 * 0.7;
            request.frame.light = Light::from_angles(azimuth, 0.6);
            match core.render(&request) {
                Ok(out) => times.push(out.millis),
                Err(e) => return self.app.error(format!("benchmark: {}", e.message)),
            }
        }
        // The first frame includes the effect's preparation.
        let first = times[0];
        let mut rest = times[1..].to_vec();
        rest.sort_by(f64::total_cmp);
        let (min, median, max) = match rest.as_slice() {
            [] => (first, first, first),
            r => (r[0], r[r.len() / 2], r[r.len() - 1]),
        };
        let summary = format!(
            "{}×{} {} {} full-resolution relights: first {first:.1} ms (with preparation), then min {min:.1} / median {median:.1} / max {max:.1} ms",
            map.width(),
            map.height(),
            map.layout().name(),
            times.len()
        );
        log::info!("ptm-viewer bench: {summary}");
        set_page_state("ptmBench", &summary);
    }
}

impl eframe::App for WebViewer {
    fn logic(&mut self, ctx: &egui::Context, frame: &mut eframe::Frame) {
        eframe::App::logic(&mut self.app, ctx, frame);
    }

    fn ui(&mut self, ui: &mut Ui, frame: &mut eframe::Frame) {
        self.take_incoming();
        eframe::App::ui(&mut self.app, ui, frame);
        self.report();
        self.benchmark();
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        // A file opened from bytes cannot be reopened on the next visit; the view (effect,
        // parameters, light, zoom) is still worth keeping.
        let state = ViewState { file: None, ..self.app.view_state() };
        match to_ron(&state, "local storage") {
            Ok(text) => storage.set_string(VIEW_STATE_KEY, text),
            Err(e) => log::warn!("ptm-viewer: view state not saved: {e}"),
        }
    }

    fn auto_save_interval(&self) -> std::time::Duration {
        // Cheap (a few hundred bytes) and a closed tab gives no reliable last chance.
        std::time::Duration::from_secs(5)
    }
}

impl ViewerApp {
    /// The web build's part of the File menu: the browser's file picker, snapshot download,
    /// and a plain word about plugins.
    pub(crate) fn file_menu_web(&mut self, ui: &mut Ui) {
        if ui.button("Open…").on_hover_text("A .ptm, .rti or .hsh file; or drop one on the page").clicked() {
            pick_file(ui.ctx());
        }
        if ui.button("Download snapshot (PNG, full resolution)").clicked() {
            self.download_snapshot();
        }
        ui.separator();
        ui.label(PLUGINS_UNAVAILABLE);
        ui.separator();
    }

    /// Renders the whole map at full resolution and offers it as a PNG download.
    pub(crate) fn download_snapshot(&mut self) {
        let request = self.full_view_request();
        let name = snapshot_name(self.file());
        let result = RenderCore::default()
            .render(&request)
            .map_err(|f| f.message)
            .and_then(|out| encode_png(&out.image))
            .and_then(|png| download(&name, "image/png", &png));
        match result {
            Ok(()) => self.notice(format!("downloaded {name}"), false),
            Err(e) => self.error(format!("snapshot: {e}")),
        }
    }
}

/// Why the web build has no plugin menu.
pub(crate) const PLUGINS_UNAVAILABLE: &str =
    "Plugins cannot load in a browser: effect plugins are native libraries. Use the desktop viewer for them.";

/// Reads a dropped file's bytes (the browser gives them asynchronously) into the queue.
pub(crate) fn read_dropped(file: egui::DroppedFileHandle, ctx: &egui::Context) {
    let ctx = ctx.clone();
    wasm_bindgen_futures::spawn_local(async move {
        let name = file.path().display().to_string();
        let result = file.bytes_async().await.map(|bytes| (name.clone(), bytes)).map_err(|e| format!("{name}: {e}"));
        INCOMING.with(|queue| queue.borrow_mut().push(result));
        ctx.request_repaint();
    });
}

/// Opens the browser's file picker; the chosen file arrives in the queue. Browsers allow this
/// only shortly after a click, which the menu button provides.
fn pick_file(ctx: &egui::Context) {
    let Some(input) = document()
        .and_then(|d| d.create_element("input").ok())
        .and_then(|e| e.dyn_into::<web_sys::HtmlInputElement>().ok())
    else {
        return log::error!("ptm-viewer: cannot create a file input");
    };
    input.set_type("file");
    input.set_accept(ACCEPTED_FILES);
    let ctx = ctx.clone();
    let chosen = input.clone();
    // Called once when a file is chosen; a cancelled picker leaves one small closure behind.
    let on_change = Closure::once_into_js(move || {
        let Some(file) = chosen.files().and_then(|files| files.get(0)) else { return };
        wasm_bindgen_futures::spawn_local(async move {
            let name = file.name();
            let result = wasm_bindgen_futures::JsFuture::from(file.array_buffer())
                .await
                .map(|buffer| (name.clone(), js_sys::Uint8Array::new(&buffer).to_vec()))
                .map_err(|e| format!("{name}: the browser could not read the file: {e:?}"));
            INCOMING.with(|queue| queue.borrow_mut().push(result));
            ctx.request_repaint();
        });
    });
    input.set_onchange(Some(on_change.unchecked_ref()));
    input.click();
}

/// Offers bytes as a file download.
fn download(name: &str, mime: &str, bytes: &[u8]) -> Result<(), String> {
    let js_error = |e: JsValue| format!("the browser refused the download: {e:?}");
    let parts = js_sys::Array::of1(&js_sys::Uint8Array::from(bytes));
    let options = web_sys::BlobPropertyBag::new();
    options.set_type(mime);
    let blob = web_sys::Blob::new_with_u8_array_sequence_and_options(&parts, &options).map_err(js_error)?;
    let url = web_sys::Url::create_object_url_with_blob(&blob).map_err(js_error)?;
    let link = document()
        .and_then(|d| d.create_element("a").ok())
        .and_then(|e| e.dyn_into::<web_sys::HtmlAnchorElement>().ok())
        .ok_or("cannot create a link")?;
    link.set_href(&url);
    link.set_download(name);
    link.click();
    // The download has started reading the blob; give it time before the URL goes.
    let revoke = Closure::once_into_js(move || {
        let _ = web_sys::Url::revoke_object_url(&url);
    });
    if let Some(window) = web_sys::window() {
        let _ = window.set_timeout_with_callback_and_timeout_and_arguments_0(revoke.unchecked_ref(), 60_000);
    }
    Ok(())
}

fn encode_png(image: &egui::ColorImage) -> Result<Vec<u8>, String> {
    let [w, h] = image.size;
    let bytes: &[u8] = bytemuck::cast_slice(&image.pixels);
    let mut png = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut png),
        bytes,
        w as u32,
        h as u32,
        image::ExtendedColorType::Rgba8,
        image::ImageFormat::Png,
    )
    .map_err(|e| format!("PNG encoding: {e}"))?;
    Ok(png)
}

/// `<file stem>-snapshot.png`, or `sample-snapshot.png`.
fn snapshot_name(file: Option<&str>) -> String {
    let stem = file
        .and_then(|f| f.rsplit(['/', '\\']).next())
        .map(|f| f.rsplit_once('.').map_or(f, |(stem, _)| stem))
        .filter(|s| !s.is_empty())
        .unwrap_or("sample");
    format!("{stem}-snapshot.png")
}

/// A smooth LRGB test surface: a field of domes, coloured by position.
fn generated_lrgb(side: u32) -> Result<ReflectanceMap, ptm_core::ModelError> {
    let cells = 8.0;
    ptm_core::synthetic::from_normals(
        side,
        side,
        |x, y| {
            let u = (x as f32 / side as f32 * cells).fract() * 2.0 - 1.0;
            let v = (y as f32 / side as f32 * cells).fract() * 2.0 - 1.0;
            let (nx, ny) = (u * 0.6, -v * 0.6);
            let nz = (1.0 - nx * nx - ny * ny).max(0.0).sqrt();
            [nx, ny, nz]
        },
        |x, y| [(64 + x * 160 / side) as u8, 150, (64 + y * 160 / side) as u8],
    )
}

fn document() -> Option<web_sys::Document> {
    web_sys::window()?.document()
}

/// Writes `document.body.dataset[key] = value` for tests and measurements to read.
fn set_page_state(key: &str, value: &str) {
    if let Some(body) = document().and_then(|d| d.body()) {
        let _ = body.dataset().set(key, value);
    }
}
