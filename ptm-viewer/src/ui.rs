//! Drawing the viewer: menu bar, controls, image area, status bar.
//!
//! Mouse on the image: left-drag moves the light (as in the seed), right- or middle-drag (or
//! Shift + left-drag) pans, the wheel zooms about the cursor, a double-click fits the map to
//! the window. Arrow keys nudge the light (Shift: further).

use std::sync::atomic::Ordering;

use egui::{Align2, Color32, Key, PointerButton, Rect, RichText, Role, Sense, Ui, WidgetInfo, pos2, vec2};
use ptm_core::Light;

use crate::app::{LIGHT_NUDGE, ViewerApp};
use crate::render::DisplayMode;
use crate::view::ViewTransform;
use crate::widgets;

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

impl ViewerApp {
    /// Draws one frame of the whole viewer into `ui` (the window's root).
    pub fn show(&mut self, ui: &mut Ui) {
        self.poll_background();
        self.take_dropped_files(ui);
        self.follow_animation();
        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        egui::Panel::left("controls").resizable(true).default_size(270.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
        });
        egui::CentralPanel::default().show(ui, |ui| self.image_area(ui));
        if self.show_preferences {
            self.preferences_window(ui);
        }
        self.nudge_light_with_keys(ui);
        self.drive_screenshot(ui);
    }

    fn menu_bar(&mut self, ui: &mut Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                #[cfg(not(target_arch = "wasm32"))]
                self.file_menu_native(ui);
                #[cfg(target_arch = "wasm32")]
                self.file_menu_web(ui);
                if ui.button("Open sample").clicked() {
                    self.open_sample();
                }
            });
            ui.menu_button("View", |ui| {
                if ui.button("Fit to window").clicked() {
                    self.view.fit = true;
                }
                if ui.button("Actual size (1:1)").clicked() {
                    self.view = self.view.actual_size(ui.ctx().pixels_per_point());
                }
                ui.separator();
                ui.radio_value(&mut self.mode, DisplayMode::Relit, "Relit");
                ui.radio_value(&mut self.mode, DisplayMode::Normals, "Normals");
            });
        });
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn file_menu_native(&mut self, ui: &mut Ui) {
        use crate::platform;
        if ui.button("Open…").clicked()
            && let Some(path) = platform::pick_open_file()
        {
            self.open_path(&path);
        }
        if ui.button("Open directory…").clicked()
            && let Some(path) = platform::pick_directory("Open a Relight directory")
        {
            self.open_path(&path);
        }
        ui.menu_button("Recent files", |ui| {
            if self.prefs.recent.is_empty() {
                ui.label("none yet");
            }
            for file in self.prefs.recent.clone() {
                if ui.button(&file).clicked() {
                    self.open_path(std::path::Path::new(&file));
                }
            }
        });
        ui.separator();
        if ui.button("Save snapshot (PNG, full resolution)…").clicked()
            && let Some(path) = platform::pick_save_file("Save snapshot", "snapshot.png", "png")
        {
            self.save_snapshot(&path);
        }
        if ui.button("Save view…").clicked()
            && let Some(path) = platform::pick_save_file("Save view state", "view.ron", "ron")
        {
            self.save_view_state(&path);
        }
        if ui.button("Load view…").clicked()
            && let Some(path) = platform::pick_any_file("View state", &["ron"])
        {
            self.load_view_state(&path);
        }
        ui.separator();
        if ui.button("Load plugin…").clicked()
            && let Some(path) = platform::pick_any_file("Effect plugin", &[std::env::consts::DLL_EXTENSION])
        {
            self.load_plugin(&path);
        }
        if ui.button("Preferences…").clicked() {
            self.show_preferences = true;
        }
        ui.separator();
        if ui.button("Quit").clicked() {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn controls(&mut self, ui: &mut Ui) {
        ui.heading("Effect");
        let current = self.effect.info().name.clone();
        let mut chosen = current.clone();
        let (basis, layout) = (self.doc.map.basis(), self.doc.map.layout());
        egui::ComboBox::from_label("Effect").selected_text(self.effect.info().label.clone()).show_ui(ui, |ui| {
            for effect in self.registry.iter() {
                let info = effect.info();
                let support = effect.supports(basis, layout);
                let item = ui.add_enabled(support.is_ok(), egui::Button::selectable(chosen == info.name, &info.label));
                let item = match &support {
                    Ok(()) => item.on_hover_text(&info.description),
                    Err(why) => item.on_disabled_hover_text(why),
                };
                if item.clicked() {
                    chosen = info.name.clone();
                }
            }
        });
        if chosen != current
            && let Err(e) = self.set_effect(&chosen)
        {
            self.error(e);
        }
        ui.label(RichText::new(&self.effect.info().description).small().weak());
        let effect = self.effect.clone();
        let descs = &effect.info().params;
        let mut browse = |_: &ptm_transforms::ParamDesc| browse_for_path();
        widgets::param_controls(ui, descs, &mut self.params, &mut browse);
        if !descs.is_empty() && ui.button("Reset to defaults").clicked() {
            self.reset_params();
        }

        ui.separator();
        ui.heading("Light");
        ui.horizontal(|ui| {
            let mut light = self.light;
            if widgets::light_sphere(ui, &mut light, 110.0) {
                self.set_animating(false);
                self.light = light;
            }
            ui.vertical(|ui| self.light_numbers(ui));
        });
        let mut animate = self.is_animating();
        if ui.checkbox(&mut animate, "Animate light").changed() {
            self.set_animating(animate);
        }
        let mut speed = self.animation.speed();
        if ui.add(egui::Slider::new(&mut speed, 0.01..=1.0).logarithmic(true).text("Turns per second")).changed() {
            self.animation.set_speed(speed);
        }

        ui.separator();
        ui.heading("Bookmarks");
        self.bookmark_controls(ui);

        ui.separator();
        ui.heading("Pixel");
        self.pixel_panel(ui);
    }

    fn light_numbers(&mut self, ui: &mut Ui) {
        let (mut lu, mut lv) = (self.light.lu(), self.light.lv());
        let mut changed = false;
        for (text, value) in [("lu", &mut lu), ("lv", &mut lv)] {
            ui.horizontal(|ui| {
                let label = ui.label(text);
                changed |= ui
                    .add(egui::DragValue::new(value).range(-1.0..=1.0).speed(0.005).fixed_decimals(3))
                    .labelled_by(label.id)
                    .changed();
            });
        }
        if changed {
            self.set_animating(false);
            self.light = Light::new(lu, lv);
        }
        let [_, _, lw] = self.light.direction();
        let azimuth = self.light.lv().atan2(self.light.lu()).to_degrees();
        ui.label(format!("azimuth {azimuth:.0}°"));
        ui.label(format!("elevation {:.0}°", lw.clamp(-1.0, 1.0).asin().to_degrees()));
    }

    fn bookmark_controls(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            let response =
                ui.add(egui::TextEdit::singleline(&mut self.new_bookmark).desired_width(140.0).hint_text("name"));
            response.widget_info(|| WidgetInfo::labeled(Role::TextInput, true, "Bookmark name"));
            if ui.button("Add").clicked() {
                let name = std::mem::take(&mut self.new_bookmark);
                self.add_bookmark(&name);
            }
        });
        let mut go = None;
        let mut remove = None;
        for b in &self.bookmarks.bookmarks {
            ui.horizontal(|ui| {
                if ui.button(&b.name).on_hover_text("Show this view").clicked() {
                    go = Some(b.name.clone());
                }
                if ui.small_button("Delete").on_hover_text("Delete this bookmark").clicked() {
                    remove = Some(b.name.clone());
                }
            });
        }
        if let Some(name) = go {
            self.go_to_bookmark(&name);
        }
        if let Some(name) = remove {
            self.remove_bookmark(&name);
        }
        if self.doc.path.is_none() {
            ui.label(RichText::new("The sample's bookmarks are not saved.").small().weak());
        }
    }

    fn pixel_panel(&mut self, ui: &mut Ui) {
        self.update_hemisphere();
        match (&self.hemisphere, self.cursor_pixel) {
            (Some((pixel, tex)), Some(_)) => {
                ui.label(format!("Reflectance of pixel ({}, {}) under every light:", pixel[0], pixel[1]));
                ui.image((tex.id(), vec2(96.0, 96.0)));
            }
            _ => {
                ui.label(RichText::new("Point at the image to see a pixel's reflectance function.").small().weak());
            }
        }
    }

    fn image_area(&mut self, ui: &mut Ui) {
        for n in self.notices.clone() {
            ui.horizontal(|ui| {
                let colour = if n.error { ui.visuals().error_fg_color } else { ui.visuals().text_color() };
                ui.label(RichText::new(&n.text).color(colour));
                if ui.small_button("Dismiss").clicked() {
                    self.notices.retain(|m| m != &n);
                }
            });
        }
        let (viewport, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        response.widget_info(|| WidgetInfo::labeled(Role::Image, true, "Image"));
        self.viewport = Some(viewport);
        let size = [self.doc.map.width(), self.doc.map.height()];

        if response.double_clicked() {
            self.view.fit = true;
        }
        let shift = ui.input(|i| i.modifiers.shift);
        let panning = response.dragged_by(PointerButton::Secondary)
            || response.dragged_by(PointerButton::Middle)
            || (shift && response.dragged_by(PointerButton::Primary));
        if panning {
            self.view.pan(response.drag_delta());
        } else if response.dragged_by(PointerButton::Primary)
            && let Some(p) = response.interact_pointer_pos()
        {
            // As in the seed: the pointer's place in the image area is the light's direction.
            let half = viewport.width().min(viewport.height()) * 0.5;
            let d = (p - viewport.center()) / half.max(1.0);
            self.set_animating(false);
            self.light = Light::new(d.x, -d.y);
        }
        if let Some(hover) = response.hover_pos() {
            let (scroll, pinch) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let factor = (scroll / 200.0).exp() * pinch;
            if (factor - 1.0).abs() > 1e-4 {
                if self.view.fit {
                    self.view = ViewTransform::fitted(size, viewport);
                }
                self.view.zoom_about(viewport, hover, factor);
            }
            self.cursor_pixel = self.view.pixel_at(viewport, size, hover);
        }

        self.request_render(viewport);
        let painter = ui.painter_at(viewport);
        painter.rect_filled(viewport, 0.0, Color32::from_gray(24));
        if let (Some(tex), Some(shown)) = (&self.texture, &self.shown) {
            let rect = self.view.region_rect(viewport, &shown.region);
            let uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
            painter.image(tex.id(), rect, uv, Color32::WHITE);
        }
        if let Some(message) = &self.render_error {
            painter.text(
                viewport.center(),
                Align2::CENTER_CENTER,
                message,
                egui::FontId::proportional(15.0),
                ui.visuals().error_fg_color,
            );
        }
        widgets::focus_outline(ui, &response);
    }

    fn status_bar(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            if let Some(load) = &self.loading {
                let (done, total) = (load.done.load(Ordering::Relaxed), load.total.load(Ordering::Relaxed));
                let fraction = if total > 0 { done as f32 / total as f32 } else { 0.0 };
                ui.label(format!("Reading {}", load.name));
                ui.add(egui::ProgressBar::new(fraction).desired_width(160.0).show_percentage());
                ui.separator();
            }
            let map = &self.doc.map;
            let source = self.doc.path.as_deref().unwrap_or("built-in sample");
            ui.label(format!(
                "{} · {} × {} · {} {}",
                short_name(source),
                map.width(),
                map.height(),
                map.layout().name(),
                map.basis().label()
            ))
            .on_hover_text(format!("format: {} · read by: {}", map.source().format, self.doc.reader));
            ui.separator();
            match self.cursor_pixel {
                Some([x, y]) => ui.label(format!("pixel ({x}, {y})")),
                None => ui.label("pixel –"),
            };
            ui.separator();
            ui.label(format!("light ({:.3}, {:.3})", self.light.lu(), self.light.lv()));
            ui.separator();
            ui.label(format!("zoom {:.0}%", self.view.zoom * ui.ctx().pixels_per_point() * 100.0));
            if let Some(region) = self.shown.as_ref().map(|s| s.region)
                && region.step > 1
            {
                ui.label(format!("(1 in {})", region.step));
            }
            ui.separator();
            match self.frame_ms {
                Some(ms) if !self.options.hide_frame_time => ui.label(format!("render {ms:.1} ms")),
                _ => ui.label("render – ms"),
            };
        });
    }

    fn preferences_window(&mut self, ui: &mut Ui) {
        let mut open = self.show_preferences;
        egui::Window::new("Preferences").open(&mut open).show(ui.ctx(), |ui| {
            ui.label("Plugin directory (its plugins load at start):");
            ui.label(self.prefs.plugin_dir.as_deref().unwrap_or("none"));
            #[cfg(not(target_arch = "wasm32"))]
            if ui.button("Choose…").clicked()
                && let Some(dir) = crate::platform::pick_directory("Plugin directory")
            {
                self.set_plugin_dir(&dir);
            }
            if self.prefs.plugin_dir.is_some() && ui.button("Clear").clicked() {
                self.prefs.plugin_dir = None;
                self.save_preferences();
            }
        });
        self.show_preferences = open;
    }

    fn nudge_light_with_keys(&mut self, ui: &mut Ui) {
        if ui.ctx().memory(|m| m.focused().is_some()) {
            return;
        }
        let (dx, dy, shift) = ui.input(|i| {
            let pressed = |k| if i.key_pressed(k) { 1.0 } else { 0.0 };
            (
                pressed(Key::ArrowRight) - pressed(Key::ArrowLeft),
                pressed(Key::ArrowUp) - pressed(Key::ArrowDown),
                i.modifiers.shift,
            )
        });
        if dx != 0.0 || dy != 0.0 {
            let step = if shift { LIGHT_NUDGE * 5.0 } else { LIGHT_NUDGE };
            self.set_animating(false);
            self.light = Light::new(self.light.lu() + dx * step, self.light.lv() + dy * step);
        }
    }

    fn take_dropped_files(&mut self, ui: &mut Ui) {
        let dropped = ui.input(|i| i.raw.dropped_files.clone());
        for file in dropped {
            #[cfg(not(target_arch = "wasm32"))]
            self.open_path(file.path());
            #[cfg(target_arch = "wasm32")]
            crate::web::read_dropped(file, ui.ctx());
        }
    }

    /// For `--screenshot`: once the first view is rendered and shown for a few frames, grab
    /// the window, save it, and close.
    fn drive_screenshot(&mut self, ui: &mut Ui) {
        let ready = self.view_is_current() && self.loading.is_none();
        let Some(plan) = &mut self.screenshot else { return };
        let ctx = ui.ctx().clone();
        if plan.finished.load(Ordering::Relaxed) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        if !ready {
            ctx.request_repaint();
            return;
        }
        plan.frames_after_ready += 1;
        // A few frames let the texture reach the GPU before the grab.
        if plan.frames_after_ready >= 3 && !plan.requested {
            plan.requested = true;
            let (path, finished, waker) = (plan.path.clone(), plan.finished.clone(), ctx.clone());
            ctx.request_screenshot(move |shot| {
                let [w, h] = shot.size;
                let bytes: &[u8] = bytemuck::cast_slice(&shot.pixels);
                if let Err(e) = image::save_buffer(&path, bytes, w as u32, h as u32, image::ExtendedColorType::Rgba8) {
                    eprintln!("ptm-viewer: screenshot {}: {e}", path.display());
                }
                finished.store(true, Ordering::Relaxed);
                waker.request_repaint();
            });
        }
        ctx.request_repaint();
    }
}

fn short_name(path: &str) -> &str {
    path.rsplit(['/', '\\']).next().unwrap_or(path)
}

#[cfg(not(target_arch = "wasm32"))]
fn browse_for_path() -> Option<String> {
    crate::platform::pick_any_file("Choose a file", &[]).map(|p| p.display().to_string())
}

#[cfg(target_arch = "wasm32")]
fn browse_for_path() -> Option<String> {
    None
}
