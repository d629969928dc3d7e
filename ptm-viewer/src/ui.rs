//! Drawing the viewer: menu bar, side panels, image area (with the message area, the progress
//! overlay and the overlay hook), status bar, and the help, About, preferences and file
//! browser windows. Everything the user does becomes a [`Command`] for
//! [`ViewerApp::handle`]; the bindings are listed in [`crate::help`].

use egui::{Align2, Color32, Key, PointerButton, Rect, RichText, Role, Sense, Ui, UiBuilder, WidgetInfo, pos2, vec2};
use ptm_core::Light;

use crate::app::{LIGHT_NUDGE, ViewerApp, short_name};
use crate::command::{Command, angles, raking};
use crate::file_browser::DialogPurpose;
use crate::overlay::OverlayContext;
use crate::render::DisplayMode;
use crate::viewer_state::ViewerState;
use crate::widgets;

/// The eight raking directions offered, by compass name (up is north), and their azimuths.
const RAKING: [(&str, f32); 8] =
    [("E", 0.0), ("NE", 45.0), ("N", 90.0), ("NW", 135.0), ("W", 180.0), ("SW", 225.0), ("S", 270.0), ("SE", 315.0)];
/// How much one zoom key press zooms.
const ZOOM_STEP: f32 = 1.25;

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
        egui::Panel::right("explore").resizable(true).default_size(200.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.explore_panel(ui));
        });
        egui::CentralPanel::default().show(ui, |ui| self.image_area(ui));
        self.windows(ui);
        self.keyboard(ui);
        self.drive_screenshot(ui);
    }

    fn menu_bar(&mut self, ui: &mut Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| self.file_menu(ui));
            ui.menu_button("View", |ui| {
                if ui.add(egui::Button::new("Fit to window").shortcut_text("0 / F")).clicked() {
                    self.handle(Command::Fit);
                }
                if ui.add(egui::Button::new("Actual size (1:1)").shortcut_text("1")).clicked() {
                    self.handle(Command::ActualSize);
                }
                if ui.add(egui::Button::new("Zoom in").shortcut_text("+")).clicked() {
                    self.handle(Command::Zoom(ZOOM_STEP));
                }
                if ui.add(egui::Button::new("Zoom out").shortcut_text("−")).clicked() {
                    self.handle(Command::Zoom(1.0 / ZOOM_STEP));
                }
                ui.separator();
                let mut mode = self.state.mode();
                ui.radio_value(&mut mode, DisplayMode::Relit, "Relit");
                ui.radio_value(&mut mode, DisplayMode::Normals, "Normals (N)");
                if mode != self.state.mode() {
                    self.handle(Command::SetMode(mode));
                }
                ui.separator();
                let mut animate = self.is_animating();
                if ui.checkbox(&mut animate, "Animate light (Space)").changed() {
                    self.handle(Command::SetAnimating(animate));
                }
            });
            ui.menu_button("Help", |ui| {
                if ui.add(egui::Button::new("Keys and mouse").shortcut_text("F1")).clicked() {
                    self.handle(Command::ToggleHelp);
                }
                if ui.button("About ptm viewer").clicked() {
                    self.handle(Command::ShowAbout);
                }
            });
        });
    }

    fn file_menu(&mut self, ui: &mut Ui) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let choose =
                |ui: &mut Ui, text: &str, keys: &str| ui.add(egui::Button::new(text).shortcut_text(keys)).clicked();
            if choose(ui, "Open…", "Ctrl+O") {
                self.handle(Command::Choose(DialogPurpose::Open));
            }
            if choose(ui, "Open directory…", "Ctrl+Shift+O") {
                self.handle(Command::Choose(DialogPurpose::OpenDirectory));
            }
            ui.menu_button("Recent files", |ui| {
                if self.prefs.recent.is_empty() {
                    ui.label("none yet");
                }
                for file in self.prefs.recent.clone() {
                    if ui.button(&file).clicked() {
                        self.handle(Command::Open(file.into()));
                    }
                }
            });
        }
        #[cfg(target_arch = "wasm32")]
        self.file_menu_web(ui);
        if ui.button("Open sample").clicked() {
            self.handle(Command::OpenSample);
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            ui.separator();
            if ui.add(egui::Button::new("Save snapshot (PNG, full resolution)…").shortcut_text("Ctrl+S")).clicked() {
                self.handle(Command::Choose(DialogPurpose::SaveSnapshot));
            }
            if ui.button("Save view…").clicked() {
                self.handle(Command::Choose(DialogPurpose::SaveView));
            }
            if ui.button("Load view…").clicked() {
                self.handle(Command::Choose(DialogPurpose::LoadView));
            }
            ui.separator();
            if ui.button("Load plugin…").clicked() {
                self.handle(Command::Choose(DialogPurpose::LoadPlugin));
            }
            ui.separator();
            if ui.button("Preferences…").clicked() {
                self.handle(Command::ShowPreferences(true));
            }
            ui.separator();
            if ui.add(egui::Button::new("Quit").shortcut_text("Ctrl+Q")).clicked() {
                self.handle(Command::Quit);
            }
        }
    }

    fn controls(&mut self, ui: &mut Ui) {
        ui.heading("Effect");
        let current = self.state.effect().info().name.clone();
        let mut chosen = current.clone();
        let (basis, layout) = (self.state.map().basis(), self.state.map().layout());
        let label = self.state.effect().info().label.clone();
        egui::ComboBox::from_label("Effect").selected_text(label).show_ui(ui, |ui| {
            for effect in self.state.registry().iter() {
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
        if chosen != current {
            self.handle(Command::SetEffect(chosen));
        }
        let effect = self.state.effect().clone();
        ui.label(RichText::new(&effect.info().description).small().weak());
        let descs = &effect.info().params;
        let params = self.state.params();
        let mut browse_for = None;
        let mut browse = |desc: &ptm_transforms::ParamDesc| {
            browse_for = Some(desc.name.clone());
            None
        };
        for (name, value) in widgets::param_controls(ui, descs, &params, &mut browse) {
            self.handle(Command::SetParam(name, value));
        }
        if let Some(name) = browse_for {
            self.handle(Command::Choose(DialogPurpose::ParamPath(name)));
        }
        if !descs.is_empty() && ui.button("Reset to defaults").on_hover_text("This effect's own defaults").clicked() {
            self.handle(Command::ResetParams);
        }

        ui.separator();
        ui.heading("Light");
        ui.horizontal(|ui| {
            let mut light = self.state.light();
            if widgets::light_sphere(ui, &mut light, 110.0) {
                self.handle(Command::SetLight(light));
            }
            ui.vertical(|ui| self.light_numbers(ui));
        });
        self.light_presets(ui);
        let mut animate = self.is_animating();
        if ui.checkbox(&mut animate, "Animate light").changed() {
            self.handle(Command::SetAnimating(animate));
        }
        let mut speed = self.animation.speed();
        if ui.add(egui::Slider::new(&mut speed, 0.01..=1.0).logarithmic(true).text("Turns per second")).changed() {
            self.animation.set_speed(speed);
        }
    }

    fn light_numbers(&mut self, ui: &mut Ui) {
        let light = self.state.light();
        let (mut lu, mut lv) = (light.lu(), light.lv());
        let (mut azimuth, mut elevation) = angles(light);
        let mut by_uv = false;
        let mut by_angles = false;
        let field = |ui: &mut Ui,
                     text: &str,
                     value: &mut f32,
                     range: std::ops::RangeInclusive<f32>,
                     speed: f64,
                     decimals: usize| {
            ui.horizontal(|ui| {
                let label = ui.label(text);
                ui.add(egui::DragValue::new(value).range(range).speed(speed).fixed_decimals(decimals))
                    .labelled_by(label.id)
                    .changed()
            })
            .inner
        };
        by_uv |= field(ui, "lu", &mut lu, -1.0..=1.0, 0.005, 3);
        by_uv |= field(ui, "lv", &mut lv, -1.0..=1.0, 0.005, 3);
        by_angles |= field(ui, "azimuth °", &mut azimuth, 0.0..=360.0, 1.0, 0);
        by_angles |= field(ui, "elevation °", &mut elevation, 0.0..=90.0, 0.5, 0);
        if by_uv {
            self.handle(Command::SetLight(Light::new(lu, lv)));
        } else if by_angles {
            self.handle(Command::SetLight(raking(azimuth, elevation)));
        }
    }

    fn light_presets(&mut self, ui: &mut Ui) {
        ui.horizontal_wrapped(|ui| {
            ui.label("Raking from");
            for (name, azimuth) in RAKING {
                let hover = format!("Raking light from {name} at {:.0}° elevation", self.raking_elevation);
                if ui.small_button(name).on_hover_text(hover).clicked() {
                    self.handle(Command::SetLight(raking(azimuth, self.raking_elevation)));
                }
            }
            if ui.small_button("Overhead").clicked() {
                self.handle(Command::SetLight(Light::OVERHEAD));
            }
        });
        ui.add(egui::Slider::new(&mut self.raking_elevation, 2.0..=45.0).text("Raking elevation °"));
    }

    /// The right panel: navigator, bookmarks, pixel, tools. Its sections stay where they are
    /// whatever the effect's controls are.
    fn explore_panel(&mut self, ui: &mut Ui) {
        ui.heading("Navigator");
        if let Some(tex) = self.thumbnail() {
            let map = self.state.map();
            let size = [map.width(), map.height()];
            let visible = self.viewport.map(|v| {
                Rect::from_min_max(self.state.view.screen_to_map(v, v.min), self.state.view.screen_to_map(v, v.max))
            });
            if let Some(centre) = widgets::navigator(ui, &tex, size, visible) {
                self.handle(Command::CentreOn(centre));
            }
        }

        ui.separator();
        ui.heading("Bookmarks");
        self.bookmark_controls(ui);

        ui.separator();
        ui.heading("Pixel");
        self.pixel_panel(ui);

        for overlay in &mut self.overlays {
            ui.separator();
            ui.heading(overlay.name().to_owned());
            overlay.controls(ui);
        }
        let commands: Vec<Command> = self.overlays.iter_mut().flat_map(|o| o.take_commands()).collect();
        for command in commands {
            self.handle(command);
        }
    }

    fn bookmark_controls(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            let response =
                ui.add(egui::TextEdit::singleline(&mut self.new_bookmark).desired_width(110.0).hint_text("name"));
            response.widget_info(|| WidgetInfo::labeled(Role::TextInput, true, "Bookmark name"));
            if ui.button("Add").clicked() {
                let name = std::mem::take(&mut self.new_bookmark);
                self.handle(Command::AddBookmark(name));
            }
        });
        let mut commands = Vec::new();
        for b in &self.state.bookmarks.bookmarks {
            ui.horizontal(|ui| {
                if ui.button(&b.name).on_hover_text("Show this view").clicked() {
                    commands.push(Command::GoToBookmark(b.name.clone()));
                }
                if ui.small_button("Delete").on_hover_text("Delete this bookmark").clicked() {
                    commands.push(Command::RemoveBookmark(b.name.clone()));
                }
            });
        }
        for c in commands {
            self.handle(c);
        }
        if self.file().is_none() {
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
        let (viewport, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        response.widget_info(|| WidgetInfo::labeled(Role::Image, true, "Image"));
        self.viewport = Some(viewport);
        let map = self.state.map().clone();
        let size = [map.width(), map.height()];
        let transform = self.map_screen();
        let painter = ui.painter_at(viewport);
        let claimed = self.overlays.iter().any(|o| o.claims_pointer());
        let (effect, params) = (self.effect_name().to_owned(), self.params());

        if response.double_clicked() {
            self.handle(Command::Fit);
        }
        let shift = ui.input(|i| i.modifiers.shift);
        let panning = response.dragged_by(PointerButton::Secondary)
            || response.dragged_by(PointerButton::Middle)
            || (shift && response.dragged_by(PointerButton::Primary));
        if panning {
            self.handle(Command::Pan(response.drag_delta()));
        } else if claimed {
            if let Some(transform) = transform {
                let ctx = overlay_context(&self.state, &painter, transform, &map, &effect, &params);
                for overlay in self.overlays.iter_mut().filter(|o| o.claims_pointer()) {
                    overlay.pointer(&response, &ctx);
                }
            }
        } else if (response.dragged_by(PointerButton::Primary) || response.clicked_by(PointerButton::Primary))
            && let Some(p) = response.interact_pointer_pos()
        {
            // As in the seed and RTIViewer: the pointer's place in the image area is the
            // light's direction (centre = overhead, edge of the shorter side = grazing).
            let half = viewport.width().min(viewport.height()) * 0.5;
            let d = (p - viewport.center()) / half.max(1.0);
            self.handle(Command::SetLight(Light::new(d.x, -d.y)));
        }
        match response.hover_pos() {
            Some(hover) => {
                let (scroll, pinch) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
                let factor = (scroll / 200.0).exp() * pinch;
                if (factor - 1.0).abs() > 1e-4 {
                    if self.state.view.fit {
                        self.state.view = crate::view::ViewTransform::fitted(size, viewport);
                    }
                    self.state.view.zoom_about(viewport, hover, factor);
                }
                self.cursor_pixel = self.state.view.pixel_at(viewport, size, hover);
            }
            // The Pixel panel and the status bar show nothing stale once the pointer leaves.
            None => self.cursor_pixel = None,
        }

        self.request_render(viewport);
        painter.rect_filled(viewport, 0.0, Color32::from_gray(24));
        if let (Some(tex), Some(shown)) = (&self.texture, &self.shown) {
            let rect = self.state.view.region_rect(viewport, &shown.region);
            let uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
            painter.image(tex.id(), rect, uv, Color32::WHITE);
        }
        if let Some(transform) = self.map_screen() {
            let ctx = overlay_context(&self.state, &painter, transform, &map, &effect, &params);
            for overlay in &mut self.overlays {
                overlay.paint(&ctx);
            }
        }
        if let Some(message) = &self.render_error {
            let galley = painter.layout(
                message.clone(),
                egui::FontId::proportional(15.0),
                ui.visuals().error_fg_color,
                viewport.width() - 40.0,
            );
            painter.galley(viewport.center() - galley.size() / 2.0, galley, Color32::WHITE);
        }
        widgets::focus_outline(ui, &response);
        self.progress_overlay(ui, viewport);
        self.message_area(ui, viewport);
    }

    /// The messages, over the top of the image (never pushing it away): each wrapped, its
    /// Dismiss button first so that it is always on screen, long ones with a details expander.
    fn message_area(&mut self, ui: &mut Ui, viewport: Rect) {
        if self.notices.is_empty() {
            return;
        }
        let area = Rect::from_min_max(viewport.min + vec2(8.0, 8.0), pos2(viewport.max.x - 8.0, viewport.max.y - 8.0));
        let mut dismiss = None;
        ui.scope_builder(UiBuilder::new().max_rect(area), |ui| {
            for (i, n) in self.notices.iter().enumerate() {
                let colour = if n.error { ui.visuals().error_fg_color } else { ui.visuals().text_color() };
                egui::Frame::popup(ui.style()).show(ui, |ui| {
                    ui.set_max_width(area.width() - 16.0);
                    ui.horizontal_top(|ui| {
                        if ui.small_button("Dismiss").clicked() {
                            dismiss = Some(i);
                        }
                        ui.add(egui::Label::new(RichText::new(n.summary()).color(colour)).wrap());
                    });
                    if n.has_details() {
                        egui::CollapsingHeader::new("details").id_salt(("notice", i)).show(ui, |ui| {
                            egui::ScrollArea::vertical().max_height(160.0).show(ui, |ui| {
                                ui.add(egui::Label::new(&n.text).wrap().selectable(true));
                            });
                        });
                    }
                });
            }
        });
        if let Some(i) = dismiss {
            self.handle(Command::Dismiss(i));
        }
    }

    /// Over the old image while something takes longer than a moment: what, how far, Cancel.
    fn progress_overlay(&mut self, ui: &mut Ui, viewport: Rect) {
        let Some((text, fraction)) = self.waiting_for() else { return };
        let rect = Rect::from_center_size(viewport.center(), vec2(320.0_f32.min(viewport.width()), 92.0));
        let mut cancel = false;
        ui.scope_builder(UiBuilder::new().max_rect(rect), |ui| {
            egui::Frame::popup(ui.style()).show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label(&text);
                });
                if let Some(f) = fraction {
                    ui.add(egui::ProgressBar::new(f).show_percentage());
                }
                cancel = ui.button("Cancel").clicked();
            });
        });
        if cancel {
            self.handle(Command::CancelWait);
        }
    }

    fn status_bar(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            let map = self.state.map();
            let source = self.state.doc().path.as_deref().unwrap_or("built-in sample");
            ui.label(format!(
                "{} · {} × {} · {} {}",
                short_name(source),
                map.width(),
                map.height(),
                map.layout().name(),
                map.basis().label()
            ))
            .on_hover_text(format!(
                "format: {} · read by: {}",
                map.source().format,
                self.state.doc().reader
            ));
            ui.separator();
            match self.cursor_pixel {
                Some([x, y]) => ui.label(format!("pixel ({x}, {y})")),
                None => ui.label("pixel –"),
            };
            ui.separator();
            let light = self.state.light();
            let (az, el) = angles(light);
            ui.label(format!("light ({:.3}, {:.3}) · {az:.0}° / {el:.0}°", light.lu(), light.lv()));
            ui.separator();
            ui.label(format!("zoom {:.0}%", self.state.view.zoom * ui.ctx().pixels_per_point() * 100.0));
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
            ui.separator();
            ui.label(RichText::new("F1: keys and mouse").weak());
        });
    }

    fn windows(&mut self, ui: &mut Ui) {
        let ctx = ui.ctx().clone();
        if self.windows.help {
            let mut open = true;
            egui::Window::new("Keys and mouse")
                .open(&mut open)
                .collapsible(false)
                .anchor(Align2::CENTER_CENTER, [0.0, 0.0])
                .show(&ctx, |ui| {
                    for (heading, list) in [("On the image", crate::help::MOUSE), ("Keys", crate::help::KEYS)] {
                        ui.strong(heading);
                        egui::Grid::new(heading).striped(true).show(ui, |ui| {
                            for b in list {
                                ui.label(RichText::new(b.input).monospace());
                                ui.label(b.action);
                                ui.end_row();
                            }
                        });
                        ui.add_space(6.0);
                    }
                });
            self.windows.help = open;
        }
        if self.windows.about {
            let mut open = true;
            egui::Window::new("About ptm viewer").open(&mut open).collapsible(false).show(&ctx, |ui| {
                ui.label(format!("ptm viewer {}", env!("CARGO_PKG_VERSION")));
                ui.label("Relights Polynomial Texture Maps and RTI files under a moving light.");
                let readers = ptm_io::Registry::with_builtins();
                let formats: Vec<String> = readers.readers().map(|r| r.name().to_owned()).collect();
                ui.add(egui::Label::new(format!("Reads: {}", formats.join(", "))).wrap());
                ui.add(egui::Label::new(format!("Effects: {}", self.state.registry().names().join(", "))).wrap());
                ui.label("Licence: MIT OR Apache-2.0");
            });
            self.windows.about = open;
        }
        if self.windows.preferences {
            let mut open = true;
            let mut commands = Vec::new();
            egui::Window::new("Preferences").open(&mut open).show(&ctx, |ui| {
                ui.label("Plugin directory (its plugins load at start):");
                ui.label(self.prefs.plugin_dir.as_deref().unwrap_or("none"));
                #[cfg(not(target_arch = "wasm32"))]
                if ui.button("Choose…").clicked() {
                    commands.push(Command::Choose(DialogPurpose::PluginDir));
                }
                if self.prefs.plugin_dir.is_some() && ui.button("Clear").clicked() {
                    commands.push(Command::SetPluginDir(None));
                }
                let mut restore = self.prefs.restore_session;
                if ui.checkbox(&mut restore, "Restore the last file, effect, light and view at start").changed() {
                    commands.push(Command::SetRestoreSession(restore));
                }
            });
            self.windows.preferences = open;
            for c in commands {
                self.handle(c);
            }
        }
        if let Some(browser) = &mut self.windows.browser {
            let (command, open) = browser.show(&ctx);
            if !open {
                self.windows.browser = None;
            }
            if let Some(c) = command {
                self.handle(c);
            }
        }
    }

    /// The keyboard bindings of [`crate::help::KEYS`].
    fn keyboard(&mut self, ui: &mut Ui) {
        let ctx = ui.ctx().clone();
        // The file and quit shortcuts exist only where there are files and a window to close.
        #[cfg(not(target_arch = "wasm32"))]
        use egui::{KeyboardShortcut, Modifiers};
        #[cfg(not(target_arch = "wasm32"))]
        let shortcut = |m: Modifiers, k: Key| ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(m, k)));
        // With Shift before without: a shortcut without Shift also matches with it.
        #[cfg(not(target_arch = "wasm32"))]
        {
            if shortcut(Modifiers::COMMAND | Modifiers::SHIFT, Key::O) {
                self.handle(Command::Choose(DialogPurpose::OpenDirectory));
            }
            if shortcut(Modifiers::COMMAND, Key::O) {
                self.handle(Command::Choose(DialogPurpose::Open));
            }
            if shortcut(Modifiers::COMMAND, Key::S) {
                self.handle(Command::Choose(DialogPurpose::SaveSnapshot));
            }
            if shortcut(Modifiers::COMMAND, Key::Q) {
                self.handle(Command::Quit);
            }
        }
        if ctx.input(|i| i.key_pressed(Key::F1)) {
            self.handle(Command::ToggleHelp);
        }
        if ctx.input(|i| i.key_pressed(Key::Escape)) {
            if self.windows.help {
                self.windows.help = false;
            } else if self.windows.browser.is_some() {
                self.windows.browser = None;
            } else if !self.notices.is_empty() {
                self.handle(Command::Dismiss(self.notices.len() - 1));
            }
        }
        // Plain keys act only when no text field takes them.
        if ctx.memory(|m| m.focused().is_some()) {
            return;
        }
        let (pressed, shift) = ctx.input(|i| {
            let keys = [
                Key::Plus,
                Key::Equals,
                Key::Minus,
                Key::Num0,
                Key::F,
                Key::Num1,
                Key::Space,
                Key::N,
                Key::Questionmark,
                Key::ArrowLeft,
                Key::ArrowRight,
                Key::ArrowUp,
                Key::ArrowDown,
            ];
            let pressed: Vec<Key> = keys.into_iter().filter(|k| i.key_pressed(*k) && !i.modifiers.command).collect();
            (pressed, i.modifiers.shift)
        });
        let step = if shift { LIGHT_NUDGE * 5.0 } else { LIGHT_NUDGE };
        for key in pressed {
            let command = match key {
                Key::Plus | Key::Equals => Command::Zoom(ZOOM_STEP),
                Key::Minus => Command::Zoom(1.0 / ZOOM_STEP),
                Key::Num0 | Key::F => Command::Fit,
                Key::Num1 => Command::ActualSize,
                Key::Space => Command::SetAnimating(!self.is_animating()),
                Key::N => Command::SetMode(match self.state.mode() {
                    DisplayMode::Relit => DisplayMode::Normals,
                    DisplayMode::Normals => DisplayMode::Relit,
                }),
                Key::Questionmark => Command::ToggleHelp,
                Key::ArrowLeft => Command::NudgeLight(-step, 0.0),
                Key::ArrowRight => Command::NudgeLight(step, 0.0),
                Key::ArrowUp => Command::NudgeLight(0.0, step),
                _ => Command::NudgeLight(0.0, -step),
            };
            self.handle(command);
        }
    }

    fn take_dropped_files(&mut self, ui: &mut Ui) {
        let dropped = ui.input(|i| i.raw.dropped_files.clone());
        for file in dropped {
            #[cfg(not(target_arch = "wasm32"))]
            self.handle(Command::Open(file.path().to_path_buf()));
            #[cfg(target_arch = "wasm32")]
            crate::platform::web::read_dropped(file, ui.ctx());
        }
    }

    /// For `--screenshot`: once the first view is rendered and shown for a few frames, grab
    /// the window, save it, and close.
    fn drive_screenshot(&mut self, ui: &mut Ui) {
        let ready = self.view_is_current() && !self.is_loading();
        let Some(plan) = &mut self.screenshot else { return };
        let ctx = ui.ctx().clone();
        if plan.finished.load(std::sync::atomic::Ordering::Relaxed) {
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
                let written = ptm_io::atomic::write_atomically(&path, |out| {
                    crate::app::encode_png(out, bytes, w as u32, h as u32)
                });
                if let Err(e) = written {
                    eprintln!("ptm-viewer: screenshot {}: {e}", path.display());
                }
                finished.store(true, std::sync::atomic::Ordering::Relaxed);
                waker.request_repaint();
            });
        }
        ctx.request_repaint();
    }
}

/// What the overlays see of the view: the map, file, light, effect and parameters on show.
fn overlay_context<'a>(
    state: &'a ViewerState,
    painter: &'a egui::Painter,
    transform: crate::overlay::MapScreen,
    map: &'a std::sync::Arc<ptm_core::ReflectanceMap>,
    effect: &'a str,
    params: &'a ptm_transforms::Params,
) -> OverlayContext<'a> {
    OverlayContext { painter, transform, map, file: state.doc().path.as_deref(), light: state.light(), effect, params }
}
