//! The viewer's own widgets: the light sphere, controls generated from parameter descriptors,
//! and the reflectance-function hemisphere of one pixel.

use egui::{Color32, ColorImage, Response, Role, Sense, Stroke, Ui, Vec2, WidgetInfo, pos2};
use ptm_core::{Light, ReflectanceMap};
use ptm_transforms::{ParamDesc, ParamKind, ParamValue, Params};

/// A disc showing the light direction seen from above (lu right, lv up); clicking or dragging
/// in it sets the light. Returns whether the light changed.
pub fn light_sphere(ui: &mut Ui, light: &mut Light, side: f32) -> bool {
    let (rect, response) = ui.allocate_exact_size(Vec2::splat(side), Sense::click_and_drag());
    response.widget_info(|| WidgetInfo::labeled(Role::Canvas, ui.is_enabled(), "Light direction"));
    let centre = rect.center();
    let radius = side * 0.5 - 2.0;
    let mut changed = false;
    if let Some(p) = response.interact_pointer_pos().filter(|_| response.dragged() || response.clicked()) {
        let d = (p - centre) / radius;
        let new = Light::new(d.x, -d.y);
        changed = new != *light;
        *light = new;
    }
    let painter = ui.painter_at(rect);
    let visuals = ui.visuals();
    painter.circle_filled(centre, radius, visuals.extreme_bg_color);
    // Rings at 30° and 60° elevation help read the light's height.
    for elevation in [30f32, 60.0] {
        painter.circle_stroke(
            centre,
            radius * elevation.to_radians().cos(),
            Stroke::new(1.0, visuals.weak_text_color()),
        );
    }
    painter.circle_stroke(centre, radius, Stroke::new(1.5, visuals.strong_text_color()));
    let dot = centre + egui::vec2(light.lu(), -light.lv()) * radius;
    painter.line_segment([centre, dot], Stroke::new(1.0, visuals.weak_text_color()));
    painter.circle_filled(dot, 5.0, Color32::from_rgb(255, 210, 80));
    painter.circle_stroke(dot, 5.0, Stroke::new(1.0, Color32::BLACK));
    changed
}

/// One control per parameter, built from the descriptors alone; `browse` is asked for a path
/// when a path parameter's "Browse…" button is pressed. Returns the values the user changed
/// this frame (only those: a slider's f64 round trip must not count as a change).
pub fn param_controls(
    ui: &mut Ui,
    descs: &[ParamDesc],
    params: &Params,
    browse: &mut dyn FnMut(&ParamDesc) -> Option<String>,
) -> Vec<(String, ParamValue)> {
    let mut changed = Vec::new();
    for desc in descs {
        let value = params.get(&desc.name).cloned().unwrap_or_else(|| desc.default.clone());
        if let Some(new) = param_control(ui, desc, value.clone(), browse)
            && new != value
        {
            changed.push((desc.name.clone(), new));
        }
    }
    changed
}

/// The control of one parameter; `Some(value)` when the user changed it.
fn param_control(
    ui: &mut Ui,
    desc: &ParamDesc,
    value: ParamValue,
    browse: &mut dyn FnMut(&ParamDesc) -> Option<String>,
) -> Option<ParamValue> {
    let hint = desc.description.as_str();
    match (&desc.kind, value) {
        (ParamKind::Float { min, max, step }, ParamValue::Float(mut v)) => {
            let old = v;
            let mut slider = egui::Slider::new(&mut v, *min..=*max).text(&desc.label);
            if *step > 0.0 {
                slider = slider.step_by(f64::from(*step));
            }
            let changed = ui.add(slider).on_hover_text(hint).changed();
            // The slider works in f64 and rounds to its step: 0.8f32 comes back as the f32
            // nearest 0.8f64, which is no change the user made.
            let moved = (v - old).abs() > f32::EPSILON * old.abs().max(1.0) * 4.0;
            (changed && moved).then_some(ParamValue::Float(v))
        }
        (ParamKind::Int { min, max }, ParamValue::Int(mut v)) => {
            let changed =
                ui.add(egui::Slider::new(&mut v, *min..=*max).text(&desc.label)).on_hover_text(hint).changed();
            changed.then_some(ParamValue::Int(v))
        }
        (ParamKind::Bool, ParamValue::Bool(mut v)) => {
            let changed = ui.checkbox(&mut v, &desc.label).on_hover_text(hint).changed();
            changed.then_some(ParamValue::Bool(v))
        }
        (ParamKind::Choice { options }, ParamValue::Choice(mut v)) => {
            let before = v.clone();
            egui::ComboBox::from_label(&desc.label).selected_text(v.clone()).show_ui(ui, |ui| {
                for option in options {
                    ui.selectable_value(&mut v, option.clone(), option);
                }
            });
            (v != before).then_some(ParamValue::Choice(v))
        }
        (ParamKind::Colour, ParamValue::Colour(mut rgb)) => {
            let changed = ui
                .horizontal(|ui| {
                    let label = ui.label(&desc.label);
                    ui.color_edit_button_srgb(&mut rgb).labelled_by(label.id).on_hover_text(hint).changed()
                })
                .inner;
            changed.then_some(ParamValue::Colour(rgb))
        }
        (ParamKind::Path, ParamValue::Path(mut path)) => {
            let before = path.clone();
            ui.label(&desc.label).on_hover_text(hint);
            let mut committed = false;
            ui.horizontal(|ui| {
                let response = ui.add(egui::TextEdit::singleline(&mut path).desired_width(140.0).hint_text("none"));
                response.widget_info(|| WidgetInfo::labeled(Role::TextInput, true, &desc.label));
                // A typed path counts when the field is left, not at every key.
                committed = response.lost_focus();
                if ui.button("Browse…").on_hover_text(hint).clicked()
                    && let Some(chosen) = browse(desc)
                {
                    path = chosen;
                    committed = true;
                }
                if !path.is_empty() && ui.button("Clear").clicked() {
                    path.clear();
                    committed = true;
                }
            });
            (committed && path != before).then_some(ParamValue::Path(path))
        }
        (ParamKind::Text, ParamValue::Text(mut text)) => {
            let before = text.clone();
            ui.label(&desc.label).on_hover_text(hint);
            let response = ui.add(egui::TextEdit::singleline(&mut text).desired_width(200.0));
            response.widget_info(|| WidgetInfo::labeled(Role::TextInput, true, &desc.label));
            // As a path: the text counts when the field is left (or Enter), not at every key.
            (response.lost_focus() && text != before).then_some(ParamValue::Text(text))
        }
        // A value of the wrong kind (an old saved state): show nothing, keep the default.
        _ => None,
    }
}

/// The reflectance function of map pixel (x, y): the colour it takes under every light
/// direction, drawn as the hemisphere seen from above (lu right, lv up), `side` pixels square.
/// Outside the disc is transparent. Uses the model's reference formula, not the effect.
pub fn reflectance_image(map: &ReflectanceMap, x: u32, y: u32, side: usize) -> ColorImage {
    let mut pixels = vec![Color32::TRANSPARENT; side * side];
    let half = side as f32 / 2.0;
    for (k, px) in pixels.iter_mut().enumerate() {
        let p = pos2((k % side) as f32 + 0.5, (k / side) as f32 + 0.5);
        let (lu, lv) = ((p.x - half) / half, (half - p.y) / half);
        if lu * lu + lv * lv <= 1.0 {
            let rgb = map.evaluate(x, y, Light::new(lu, lv)).map(|c| (c + 0.5).clamp(0.0, 255.0) as u8);
            *px = Color32::from_rgb(rgb[0], rgb[1], rgb[2]);
        }
    }
    ColorImage::new([side, side], pixels)
}

/// The navigator's longest side, in points.
pub const NAVIGATOR_SIDE: usize = 180;

/// The whole map under an overhead light, at most `side` pixels on its longest side (the
/// navigator's picture). Uses the model's reference formula on a grid of sample pixels.
pub fn thumbnail_image(map: &ReflectanceMap, side: usize) -> ColorImage {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let scale = (side as f32 / w.max(h) as f32).min(1.0);
    let (tw, th) = (((w as f32 * scale).round() as usize).max(1), ((h as f32 * scale).round() as usize).max(1));
    let mut pixels = Vec::with_capacity(tw * th);
    for j in 0..th {
        let y = ((j as f32 + 0.5) / th as f32 * h as f32) as u32;
        for i in 0..tw {
            let x = ((i as f32 + 0.5) / tw as f32 * w as f32) as u32;
            let rgb = map
                .evaluate(x.min(map.width() - 1), y.min(map.height() - 1), Light::OVERHEAD)
                .map(|c| (c + 0.5).clamp(0.0, 255.0) as u8);
            pixels.push(Color32::from_rgb(rgb[0], rgb[1], rgb[2]));
        }
    }
    ColorImage::new([tw, th], pixels)
}

/// The navigator: the whole map with the visible part outlined. Clicking or dragging in it
/// returns the map point to centre the view on.
pub fn navigator(
    ui: &mut Ui,
    texture: &egui::TextureHandle,
    map_size: [u32; 2],
    visible: Option<egui::Rect>,
) -> Option<[f32; 2]> {
    // Shown NAVIGATOR_SIDE points on its longest side, whatever the picture's resolution.
    let longest = map_size[0].max(map_size[1]).max(1) as f32;
    let size = egui::vec2(map_size[0] as f32, map_size[1] as f32) * (NAVIGATOR_SIDE as f32 / longest);
    let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
    response.widget_info(|| WidgetInfo::labeled(Role::Image, ui.is_enabled(), "Navigator"));
    let painter = ui.painter_at(rect);
    let uv = egui::Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
    painter.image(texture.id(), rect, uv, Color32::WHITE);
    let per_map_pixel = egui::vec2(rect.width() / map_size[0] as f32, rect.height() / map_size[1] as f32);
    if let Some(v) = visible {
        let shown = egui::Rect::from_min_max(
            rect.min + v.min.to_vec2() * per_map_pixel,
            rect.min + v.max.to_vec2() * per_map_pixel,
        )
        .intersect(rect);
        painter.rect_stroke(shown, 0.0, Stroke::new(2.0, Color32::from_rgb(255, 210, 80)), egui::StrokeKind::Inside);
    }
    let p = response.interact_pointer_pos().filter(|_| response.dragged() || response.clicked())?;
    let d = (p - rect.min) / per_map_pixel;
    Some([d.x.clamp(0.0, map_size[0] as f32), d.y.clamp(0.0, map_size[1] as f32)])
}

/// Draws a response's outline when it has keyboard focus (the image area takes arrow keys).
pub fn focus_outline(ui: &Ui, response: &Response) {
    if response.has_focus() {
        ui.painter().rect_stroke(
            response.rect.shrink(1.0),
            0.0,
            ui.visuals().selection.stroke,
            egui::StrokeKind::Inside,
        );
    }
}

#[cfg(test)]
mod tests {
    use ptm_core::synthetic;

    use super::*;

    #[test]
    fn thumbnail_keeps_the_aspect_and_fits_the_side() {
        let map = synthetic::from_normals(400, 100, |_, _| [0.0, 0.0, 1.0], |_, _| [200; 3]).unwrap();
        let img = thumbnail_image(&map, 180);
        assert_eq!(img.size, [180, 45]);
        assert!(img.pixels[0].r() > 150);
    }

    #[test]
    fn hemisphere_is_bright_where_the_surface_faces() {
        // A surface tilted towards +u reflects most light coming from +u.
        let map = synthetic::from_normals(4, 4, |_, _| [0.5, 0.0, 0.866], |_, _| [255; 3]).unwrap();
        let img = reflectance_image(&map, 1, 1, 33);
        let at = |i: usize, j: usize| img.pixels[j * 33 + i];
        assert_eq!(at(0, 0), Color32::TRANSPARENT);
        assert!(at(26, 16).r() > at(6, 16).r() + 40, "{:?} vs {:?}", at(26, 16), at(6, 16));
    }
}
