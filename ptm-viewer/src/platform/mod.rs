//! Everything that differs between the desktop and the web: threads, the file system, file
//! dialogs, the preferences file and plugins. The rest of the viewer is target-independent and
//! reaches these only through this module.
//!
//! On native targets (`platform/native.rs`) background work runs on threads; on `wasm32` the same calls
//! run inline (the web build has no threads), and file access is left to the web entry point
//! (`platform/web.rs`: bytes handed to [`crate::ViewerApp::open_bytes`]).

use crate::render::RenderService;

#[cfg(not(target_arch = "wasm32"))]
mod native;
#[cfg(not(target_arch = "wasm32"))]
pub use native::*;

#[cfg(target_arch = "wasm32")]
pub mod web;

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
