//! What the user can do, as values: the interface (menus, controls, mouse, keys) emits
//! [`Command`]s and [`crate::ViewerApp::handle`] applies them, one place that changes the
//! state. Tests, the web entry point and the command line use the same commands.

use std::path::PathBuf;

use egui::Vec2;
use ptm_core::Light;
use ptm_transforms::ParamValue;

use crate::file_browser::DialogPurpose;
use crate::render::DisplayMode;
use crate::state::ViewState;

/// One thing the user asked for.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Open a map file or a Relight directory (in the background; the current map stays
    /// until the new one is read, and stays if it cannot be).
    Open(PathBuf),
    /// Show the built-in sample.
    OpenSample,
    /// Ask for a path (native dialog, else the in-app file browser), then do what it is for.
    Choose(DialogPurpose),
    /// Save a PNG snapshot of the whole map at full resolution.
    SaveSnapshot(PathBuf),
    /// Save the view state as RON.
    SaveView(PathBuf),
    /// Load a view state (opening its file if needed).
    LoadView(PathBuf),
    /// Apply a view state to the map on show.
    ApplyView(ViewState),
    /// Load a plugin library, or every library in a directory.
    LoadPlugin(PathBuf),
    /// Set (or clear) the plugin directory of the preferences; its plugins are loaded.
    SetPluginDir(Option<PathBuf>),
    /// Choose an effect by name.
    SetEffect(String),
    /// Set a parameter of the current effect.
    SetParam(String, ParamValue),
    /// The current effect's parameters back to its own defaults.
    ResetParams,
    /// Set the light (stops the animation).
    SetLight(Light),
    /// Move the light by (du, dv) (stops the animation).
    NudgeLight(f32, f32),
    /// Start or stop the light's animation.
    SetAnimating(bool),
    /// Relit or normals.
    SetMode(DisplayMode),
    /// Fit the map to the window.
    Fit,
    /// One map pixel per physical screen pixel.
    ActualSize,
    /// Zoom by this factor about the image area's centre.
    Zoom(f32),
    /// Pan by a screen-space drag.
    Pan(Vec2),
    /// Put this map point at the centre of the image area.
    CentreOn([f32; 2]),
    /// Add (or replace) a bookmark of the current view.
    AddBookmark(String),
    /// Remove a bookmark.
    RemoveBookmark(String),
    /// Show a bookmark.
    GoToBookmark(String),
    /// Dismiss the message at this index.
    Dismiss(usize),
    /// Give up waiting: drop a file being read, or go back from an effect still preparing.
    CancelWait,
    /// Show or hide the help overlay.
    ToggleHelp,
    /// Show the About window.
    ShowAbout,
    /// Show or hide the preferences.
    ShowPreferences(bool),
    /// Turn session restore on or off.
    SetRestoreSession(bool),
    /// Close the viewer (saving the session first).
    Quit,
}

/// A light from the low side at `azimuth_deg` (counter-clockwise from the right) and
/// `elevation_deg` above the surface: the raking light presets.
pub fn raking(azimuth_deg: f32, elevation_deg: f32) -> Light {
    Light::from_angles(azimuth_deg.to_radians(), elevation_deg.to_radians())
}

/// The light's azimuth (0–360°, counter-clockwise from the right) and elevation (0–90°).
pub fn angles(light: Light) -> (f32, f32) {
    let azimuth = light.lv().atan2(light.lu()).to_degrees().rem_euclid(360.0);
    let elevation = light.lw().clamp(-1.0, 1.0).asin().to_degrees();
    (azimuth, elevation)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raking_light_and_its_angles_agree() {
        for az in [0.0f32, 45.0, 135.0, 270.0] {
            let (a, e) = angles(raking(az, 15.0));
            assert!((a - az).abs() < 0.01 && (e - 15.0).abs() < 0.01, "{az}: {a} {e}");
        }
        assert!((angles(Light::OVERHEAD).1 - 90.0).abs() < 1e-3);
    }
}
