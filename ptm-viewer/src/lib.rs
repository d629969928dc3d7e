//! # ptm-viewer: the ptm viewer
//!
//! An eframe/egui application to open PTM and RTI maps, relight them with any effect of the
//! [`ptm_transforms::EffectRegistry`] (built-ins and plugins alike: the effect list and its
//! controls are generated from the effects' descriptors), explore them (zoom, pan, light
//! sphere, per-pixel reflectance function, normals), and save what was found (PNG snapshots
//! at full resolution, view states and bookmarks as RON).
//!
//! [`ViewerApp`] is the whole application state and its `ui`; `main.rs` only parses the
//! command line. Rendering never blocks the interface: only the visible part of the map is
//! rendered, at the resolution it is shown ([`view::ViewTransform::visible_region`]), on a
//! worker thread ([`render`]), and uploaded into one texture with `set_partial`. Everything
//! platform-specific (threads, files, dialogs, plugins) is in [`platform`], so the same state
//! and `ui` serve the web build.

pub mod animation;
mod app;
pub mod bench;
pub mod platform;
pub mod render;
pub mod sample;
pub mod state;
mod ui;
pub mod view;
#[cfg(target_arch = "wasm32")]
pub mod web;
pub mod widgets;

pub use app::{LIGHT_NUDGE, Notice, ViewerApp, ViewerOptions};
