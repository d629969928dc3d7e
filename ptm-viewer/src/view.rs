//! Where the map sits on screen: zoom, pan, fit, and which part of the map to render at what
//! resolution so that only what is visible is computed, at the resolution it is shown.

use egui::{Pos2, Rect, Vec2, pos2, vec2};
use ptm_transforms::Region;
use serde::{Deserialize, Serialize};

/// The least and most screen points per map pixel.
const MIN_ZOOM: f32 = 1.0 / 256.0;
const MAX_ZOOM: f32 = 64.0;

/// How the map is placed in the image area.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewTransform {
    /// Screen points per map pixel.
    pub zoom: f32,
    /// The map point (in map pixels, y down) shown at the centre of the image area.
    pub centre: [f32; 2],
    /// Whether the view follows the image area's size (fit to window) until zoomed or panned.
    pub fit: bool,
}

impl Default for ViewTransform {
    fn default() -> Self {
        Self { zoom: 1.0, centre: [0.0, 0.0], fit: true }
    }
}

impl ViewTransform {
    /// The whole map, as large as fits in `viewport`.
    pub fn fitted(map_size: [u32; 2], viewport: Rect) -> Self {
        let size = map_vec(map_size);
        let zoom = (viewport.width() / size.x).min(viewport.height() / size.y).clamp(MIN_ZOOM, MAX_ZOOM);
        Self { zoom, centre: [size.x / 2.0, size.y / 2.0], fit: true }
    }

    /// One map pixel per physical screen pixel, keeping the centre.
    pub fn actual_size(self, pixels_per_point: f32) -> Self {
        Self { zoom: 1.0 / pixels_per_point, fit: false, ..self }
    }

    /// The screen position of a map point.
    pub fn map_to_screen(&self, viewport: Rect, map: Pos2) -> Pos2 {
        viewport.center() + (map - self.centre_pos()) * self.zoom
    }

    /// The map point under a screen position.
    pub fn screen_to_map(&self, viewport: Rect, screen: Pos2) -> Pos2 {
        self.centre_pos() + (screen - viewport.center()) / self.zoom
    }

    /// The map pixel under a screen position, if it is on the map.
    pub fn pixel_at(&self, viewport: Rect, map_size: [u32; 2], screen: Pos2) -> Option<[u32; 2]> {
        let p = self.screen_to_map(viewport, screen);
        let inside = p.x >= 0.0 && p.y >= 0.0 && p.x < map_size[0] as f32 && p.y < map_size[1] as f32;
        inside.then_some([p.x as u32, p.y as u32])
    }

    /// Zooms by `factor`, keeping the map point under `anchor` where it is on screen.
    pub fn zoom_about(&mut self, viewport: Rect, anchor: Pos2, factor: f32) {
        let fixed = self.screen_to_map(viewport, anchor);
        self.zoom = (self.zoom * factor).clamp(MIN_ZOOM, MAX_ZOOM);
        let centre = fixed - (anchor - viewport.center()) / self.zoom;
        self.centre = [centre.x, centre.y];
        self.fit = false;
    }

    /// Moves the map by a screen-space drag.
    pub fn pan(&mut self, delta: Vec2) {
        self.centre[0] -= delta.x / self.zoom;
        self.centre[1] -= delta.y / self.zoom;
        self.fit = false;
    }

    /// The screen rectangle of the whole map.
    pub fn map_rect(&self, viewport: Rect, map_size: [u32; 2]) -> Rect {
        Rect::from_min_max(
            self.map_to_screen(viewport, Pos2::ZERO),
            self.map_to_screen(viewport, map_vec(map_size).to_pos2()),
        )
    }

    /// The part of the map to render for this view, at one output pixel per physical screen
    /// pixel or coarser, never more than `max_side` output pixels a side (the GPU's largest
    /// texture). `None` when no part of the map is visible.
    pub fn visible_region(
        &self,
        viewport: Rect,
        map_size: [u32; 2],
        pixels_per_point: f32,
        max_side: u32,
    ) -> Option<Region> {
        let top_left = self.screen_to_map(viewport, viewport.min);
        let bottom_right = self.screen_to_map(viewport, viewport.max);
        let x0 = top_left.x.floor().max(0.0) as u32;
        let y0 = top_left.y.floor().max(0.0) as u32;
        let x1 = (bottom_right.x.ceil().max(0.0) as u32).min(map_size[0]);
        let y1 = (bottom_right.y.ceil().max(0.0) as u32).min(map_size[1]);
        if x1 <= x0 || y1 <= y0 {
            return None;
        }
        let (width, height) = (x1 - x0, y1 - y0);
        let physical_per_map_pixel = self.zoom * pixels_per_point;
        let mut step = if physical_per_map_pixel >= 1.0 { 1 } else { (1.0 / physical_per_map_pixel).floor() as u32 };
        let max_side = max_side.max(1);
        step = step.max(width.div_ceil(max_side)).max(height.div_ceil(max_side)).max(1);
        // Aligning the region to the step keeps output pixels on the same map pixels while
        // panning, so a pan does not shimmer.
        let x = x0 - x0 % step;
        let y = y0 - y0 % step;
        Some(Region { x, y, width: x1 - x, height: y1 - y, step })
    }

    /// The screen rectangle an output image of `region` covers.
    pub fn region_rect(&self, viewport: Rect, region: &Region) -> Rect {
        let min = pos2(region.x as f32, region.y as f32);
        let size = vec2((region.output_width() * region.step) as f32, (region.output_height() * region.step) as f32);
        Rect::from_min_max(self.map_to_screen(viewport, min), self.map_to_screen(viewport, min + size))
    }

    fn centre_pos(&self) -> Pos2 {
        pos2(self.centre[0], self.centre[1])
    }
}

fn map_vec(map_size: [u32; 2]) -> Vec2 {
    vec2(map_size[0] as f32, map_size[1] as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn viewport() -> Rect {
        Rect::from_min_size(pos2(100.0, 50.0), vec2(1280.0, 800.0))
    }

    #[test]
    fn fit_shows_the_whole_map_reduced() {
        let v = ViewTransform::fitted([4096, 4096], viewport());
        assert!((v.zoom - 800.0 / 4096.0).abs() < 1e-6);
        let r = v.visible_region(viewport(), [4096, 4096], 1.0, 8192).unwrap();
        assert_eq!((r.x, r.y, r.width, r.height), (0, 0, 4096, 4096));
        assert_eq!(r.step, 5);
        assert!(r.output_width() <= 820 && r.output_height() <= 820);
    }

    #[test]
    fn zoom_keeps_the_point_under_the_cursor() {
        let mut v = ViewTransform::fitted([1000, 600], viewport());
        let anchor = pos2(300.0, 200.0);
        let before = v.screen_to_map(viewport(), anchor);
        v.zoom_about(viewport(), anchor, 3.0);
        let after = v.screen_to_map(viewport(), anchor);
        assert!((before - after).length() < 1e-3, "{before:?} → {after:?}");
        assert!(!v.fit);
    }

    #[test]
    fn one_to_one_renders_only_the_visible_part() {
        let v = ViewTransform { zoom: 1.0, centre: [4000.0, 4000.0], fit: false };
        let r = v.visible_region(viewport(), [8192, 8192], 1.0, 8192).unwrap();
        assert_eq!(r.step, 1);
        assert_eq!((r.width, r.height), (1280, 800));
        assert_eq!((r.x, r.y), (4000 - 640, 4000 - 400));
    }

    #[test]
    fn texture_limit_forces_a_coarser_step() {
        let v = ViewTransform { zoom: 1.0, centre: [6000.0, 6000.0], fit: false };
        let big = Rect::from_min_size(Pos2::ZERO, vec2(12000.0, 12000.0));
        let r = v.visible_region(big, [12000, 12000], 1.0, 4096).unwrap();
        assert!(r.output_width() <= 4096 && r.output_height() <= 4096, "{r:?}");
        assert_eq!(r.step, 3);
    }

    #[test]
    fn off_map_is_none_and_pan_moves() {
        let mut v = ViewTransform::fitted([100, 100], viewport());
        v.pan(vec2(-1.0e6, 0.0));
        assert!(v.visible_region(viewport(), [100, 100], 1.0, 8192).is_none());
    }
}
