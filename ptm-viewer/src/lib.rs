//! # ptm-viewer: the ptm viewer
//!
//! An eframe/egui application to open PTM and RTI maps, relight them with any effect of the
//! [`ptm_transforms::EffectRegistry`] (built-ins and plugins alike: the effect list and its
//! controls are generated from the effects' descriptors), explore them (zoom, pan, light
//! sphere and presets, navigator, per-pixel reflectance function, normals), and save what was
//! found (PNG snapshots at full resolution, view states and bookmarks as RON).
//!
//! The shape, as in rerun's viewer: [`ViewerState`] is what is shown, with methods that keep
//! it consistent; the interface (`ui.rs`) emits [`Command`]s and [`ViewerApp::handle`] applies
//! them; background work (reading files, generating the sample, snapshots) runs as
//! [`jobs::Job`]s with progress and cancel, and renders on a worker ([`render`]) that keeps
//! the last few prepared effects. Only the visible part of the map is rendered, at the
//! resolution it is shown ([`view::ViewTransform::visible_region`]). Everything
//! platform-specific (threads, files, dialogs, plugins, the web page) is in [`platform`].
//! Tools that draw over the image (annotations, measurement) plug in through [`overlay`].
//! `main.rs` only parses the command line into [`ViewerOptions`].

pub mod animation;
pub mod annotations;
mod app;
pub mod bench;
pub mod command;
pub mod file_browser;
pub mod help;
pub mod jobs;
pub mod overlay;
pub mod platform;
pub mod render;
pub mod sample;
pub mod state;
mod ui;
pub mod view;
pub mod viewer_state;
pub mod widgets;

pub use app::{LIGHT_NUDGE, NOTICE_SECONDS, Notice, SHOW_PROGRESS_AFTER, ViewerApp, ViewerOptions};
pub use command::Command;
pub use viewer_state::ViewerState;
