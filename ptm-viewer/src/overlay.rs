//! The overlay hook: the one place where tools draw over the image and take pointer input
//! (annotations, measurements), without the viewer knowing what they are.
//!
//! An [`ImageOverlay`] is added with [`crate::ViewerApp::add_overlay`]. Every frame, after
//! the image is drawn, each overlay's [`ImageOverlay::paint`] gets the painter clipped to the
//! image area and the [`MapScreen`] transform of this frame. When an overlay
//! [claims the pointer](ImageOverlay::claims_pointer), clicks and drags on the image go to its
//! [`ImageOverlay::pointer`] instead of setting the light (panning with the right or middle
//! button and zooming with the wheel still work). [`ImageOverlay::controls`] draws its panel
//! section in the side panel under "Tools". This shape is kept stable for those who build on it.

use std::sync::Arc;

use egui::{Painter, Pos2, Rect, Response, Ui};
use ptm_core::{Light, ReflectanceMap};
use ptm_transforms::Params;

use crate::view::ViewTransform;

/// Map pixels ↔ screen points for the image area of this frame (map pixels: x right, y down,
/// (0, 0) the top-left corner of the map, pixel (i, j) covering i..i+1 × j..j+1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapScreen {
    /// The image area on screen, in points.
    pub image_rect: Rect,
    /// Zoom and pan.
    pub view: ViewTransform,
    /// The map's width and height in pixels.
    pub map_size: [u32; 2],
}

impl MapScreen {
    /// The screen position of a map point.
    pub fn map_to_screen(&self, map: Pos2) -> Pos2 {
        self.view.map_to_screen(self.image_rect, map)
    }

    /// The map point under a screen position (may be outside the map).
    pub fn screen_to_map(&self, screen: Pos2) -> Pos2 {
        self.view.screen_to_map(self.image_rect, screen)
    }

    /// The map pixel under a screen position, if it is on the map.
    pub fn pixel_at(&self, screen: Pos2) -> Option<[u32; 2]> {
        self.view.pixel_at(self.image_rect, self.map_size, screen)
    }

    /// The screen rectangle of the whole map.
    pub fn map_rect(&self) -> Rect {
        self.view.map_rect(self.image_rect, self.map_size)
    }

    /// Screen points per map pixel.
    pub fn zoom(&self) -> f32 {
        self.view.zoom
    }
}

/// What an overlay is given each frame.
pub struct OverlayContext<'a> {
    /// Paints over the image, clipped to the image area.
    pub painter: &'a Painter,
    /// Map ↔ screen.
    pub transform: MapScreen,
    /// The map on show.
    pub map: &'a Arc<ReflectanceMap>,
    /// Its file; `None` for the built-in sample or a map from memory.
    pub file: Option<&'a str>,
    /// The light on show (annotations record the view they were made under).
    pub light: Light,
    /// The effect on show.
    pub effect: &'a str,
    /// Its parameters.
    pub params: &'a Params,
}

/// Draws an overlay into a snapshot: the RGBA8 image of the whole map at full resolution,
/// its width and height. Runs on the thread that writes the snapshot.
pub type SnapshotLayer = Arc<dyn Fn(&mut [u8], u32, u32) + Send + Sync>;

/// A tool drawn over the image (see the module documentation).
pub trait ImageOverlay {
    /// Its name, shown as the heading of its controls.
    fn name(&self) -> &str;

    /// Draws over the image.
    fn paint(&mut self, ctx: &OverlayContext<'_>);

    /// Whether clicks and drags on the image go to this overlay now instead of the light.
    fn claims_pointer(&self) -> bool {
        false
    }

    /// Pointer input on the image (the image area's response), while it claims the pointer.
    fn pointer(&mut self, response: &Response, ctx: &OverlayContext<'_>) {
        let _ = (response, ctx);
    }

    /// Its controls in the side panel (a tool switch, a list of annotations…).
    fn controls(&mut self, ui: &mut Ui) {
        let _ = ui;
    }

    /// Commands for the viewer that the overlay's controls asked for since the last call
    /// (restoring the view an annotation was made under); the viewer applies them in order.
    fn take_commands(&mut self) -> Vec<crate::Command> {
        Vec::new()
    }

    /// What to draw into full-resolution snapshots, if anything.
    fn snapshot_layer(&self) -> Option<SnapshotLayer> {
        None
    }

    /// Called when another map is shown (annotations belong to their map).
    fn map_changed(&mut self, map: &Arc<ReflectanceMap>, file: Option<&str>) {
        let _ = (map, file);
    }
}
