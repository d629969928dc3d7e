//! The viewer's annotation and measurement tools: drawing points, polylines, polygons,
//! rectangles and text labels on the image, selecting, moving, editing and deleting them, a
//! ruler, setting the scale from a segment of known length, and a scale bar.
//!
//! The module is self-contained: the model, files and rasterisation are `ptm_annotate`'s, and
//! the app gives this layer three things per frame (the overlay hook): the image area's
//! [`Response`] (whose primary-button input the layer may claim instead of the light), a
//! [`Painter`] clipped to it, and the map ↔ screen transform ([`MapScreen`]). Everything is
//! stored in map pixel coordinates, so the marks follow zoom and pan.

use egui::{Align2, Color32, FontId, Key, Painter, PointerButton, Pos2, Rect, Response, Stroke, Ui, pos2, vec2};
use ptm_annotate::{Annotations, Colour, MadeUnder, Measurement, Point, Scale, Shape, format_number};

use crate::overlay::{ImageOverlay, MapScreen, OverlayContext, SnapshotLayer};

#[cfg(test)]
mod tests;

/// How far (in screen points) a click may be from a shape or a vertex to pick it.
const PICK_POINTS: f32 = 6.0;

/// The screen position of a map point.
fn to_screen(t: &MapScreen, p: Point) -> Pos2 {
    t.map_to_screen(pos2(p.x as f32, p.y as f32))
}

/// The map point under a screen position.
fn to_map(t: &MapScreen, s: Pos2) -> Point {
    let p = t.screen_to_map(s);
    Point::new(f64::from(p.x), f64::from(p.y))
}

/// What a primary-button press on the image does while annotating.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tool {
    /// Click to select; drag a selected shape's vertex, or the shape, to move it.
    Select,
    /// Click to place a point.
    Point,
    /// Click to add vertices; double-click or Enter finishes.
    Polyline,
    /// Click to add vertices; double-click or Enter closes it.
    Polygon,
    /// Drag from one corner to the other.
    Rectangle,
    /// Click to place the label typed in the panel.
    Text,
    /// Drag to measure a distance.
    Ruler,
    /// Drag along a feature of known length, then type the length.
    Scale,
}

impl Tool {
    /// Every tool, in toolbar order.
    pub const ALL: [Tool; 8] = [
        Tool::Select,
        Tool::Point,
        Tool::Polyline,
        Tool::Polygon,
        Tool::Rectangle,
        Tool::Text,
        Tool::Ruler,
        Tool::Scale,
    ];

    /// The toolbar label.
    pub fn label(self) -> &'static str {
        match self {
            Tool::Select => "Select",
            Tool::Point => "Point",
            Tool::Polyline => "Line",
            Tool::Polygon => "Polygon",
            Tool::Rectangle => "Rectangle",
            Tool::Text => "Text",
            Tool::Ruler => "Ruler",
            Tool::Scale => "Set scale",
        }
    }

    fn hint(self) -> &'static str {
        match self {
            Tool::Select => "Click a mark to select it; drag it or one of its vertices to move; Delete removes it.",
            Tool::Point => "Click to place a point.",
            Tool::Polyline => "Click to add vertices; double-click or Enter finishes, Escape cancels.",
            Tool::Polygon => "Click to add vertices; double-click or Enter closes it, Escape cancels.",
            Tool::Rectangle => "Drag from one corner to the opposite one.",
            Tool::Text => "Type the label below, then click where it goes.",
            Tool::Ruler => "Drag to measure.",
            Tool::Scale => "Drag along a feature of known length, then type its length.",
        }
    }
}

/// A drag in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Gesture {
    Idle,
    MoveVertex { id: u64, index: usize },
    MoveShape { id: u64, last: Point },
    Rectangle { from: Point, to: Point },
    Segment { from: Point },
}

/// What the panel asks the app to do.
#[derive(Clone, Debug, PartialEq)]
pub enum PanelAction {
    /// Export the annotations as GeoJSON-like JSON.
    ExportGeoJson,
    /// Show the view a mark was made under again: its effect, parameters and light.
    RestoreView(MadeUnder),
}

/// The viewer's commands that show `view` again: its effect, that effect's parameters as they
/// were (the others back to their defaults), and its light.
pub fn restore_commands(view: &MadeUnder) -> Vec<crate::Command> {
    use crate::Command;
    let mut commands = vec![Command::SetEffect(view.effect.clone()), Command::ResetParams];
    commands.extend(view.params.iter().map(|(name, value)| Command::SetParam(name.to_owned(), value.clone())));
    commands.push(Command::SetLight(view.light));
    commands
}

/// The annotations of the image on show and the state of the tools.
#[derive(Clone, Debug)]
pub struct AnnotationLayer {
    /// The marks and the scale (what is saved beside the image).
    pub set: Annotations,
    /// Whether the tools are on: then the layer claims primary-button input on the image.
    pub active: bool,
    /// The current tool.
    pub tool: Tool,
    /// The colour of new marks.
    pub colour: Colour,
    /// The selected mark.
    pub selected: Option<u64>,
    /// The vertices of the polyline or polygon being drawn.
    pub draft: Vec<Point>,
    /// The ruler's segment.
    pub ruler: Option<(Point, Point)>,
    /// The segment marked to set the scale.
    pub scale_segment: Option<(Point, Point)>,
    /// The known length typed for the scale segment.
    pub scale_length: String,
    /// The unit typed for the scale.
    pub scale_unit: String,
    /// The scale typed as a number of units per pixel.
    pub units_per_pixel: String,
    /// The text of new labels.
    pub label_text: String,
    /// Whether the scale bar is drawn (on screen and in snapshots).
    pub show_scale_bar: bool,
    /// Whether the set changed since it was last saved.
    pub changed: bool,
    /// The last problem to show (a scale that could not be set).
    pub message: Option<String>,
    gesture: Gesture,
    hover: Option<Point>,
    /// The view on show when the tools last had the pointer (a kept ruler records it).
    view: Option<MadeUnder>,
}

impl Default for AnnotationLayer {
    fn default() -> Self {
        Self::new(Annotations::default())
    }
}

impl AnnotationLayer {
    /// A layer showing `set`, tools off.
    pub fn new(set: Annotations) -> Self {
        Self {
            set,
            active: false,
            tool: Tool::Select,
            colour: Colour::RED,
            selected: None,
            draft: Vec::new(),
            ruler: None,
            scale_segment: None,
            scale_length: String::new(),
            scale_unit: "mm".into(),
            units_per_pixel: String::new(),
            label_text: "Label".into(),
            show_scale_bar: true,
            changed: false,
            message: None,
            gesture: Gesture::Idle,
            hover: None,
            view: None,
        }
    }

    /// Handles the pointer and keys on the image area. Returns true when the layer used the
    /// primary button, so that the app does not also move the light with it.
    pub fn interact(&mut self, ui: &egui::Context, response: &Response, t: MapScreen, made_under: &MadeUnder) -> bool {
        self.hover = response.hover_pos().map(|p| to_map(&t, p));
        if !self.active {
            return false;
        }
        if self.view.as_ref() != Some(made_under) {
            self.view = Some(made_under.clone());
        }
        let tolerance = f64::from(PICK_POINTS / t.zoom().max(1e-6));
        let typing = ui.text_edit_focused();
        let (escape, enter, delete) = ui.input(|i| {
            (
                i.key_pressed(Key::Escape),
                i.key_pressed(Key::Enter),
                i.key_pressed(Key::Delete) || i.key_pressed(Key::Backspace),
            )
        });
        if escape {
            self.draft.clear();
            self.gesture = Gesture::Idle;
        }
        if enter && !typing {
            self.finish_draft(made_under);
        }
        if delete
            && !typing
            && let Some(id) = self.selected.take()
        {
            self.set.remove(id);
            self.changed = true;
        }
        if ui.input(|i| i.modifiers.shift) {
            // Shift + drag pans, as everywhere in the viewer.
            return false;
        }
        let press = ui.input(|i| i.pointer.press_origin()).map(|p| to_map(&t, p));
        let at = response.interact_pointer_pos().map(|p| to_map(&t, p));
        let started = response.drag_started_by(PointerButton::Primary);
        let dragging = response.dragged_by(PointerButton::Primary);
        let stopped = response.drag_stopped_by(PointerButton::Primary);
        let clicked = response.clicked_by(PointerButton::Primary);
        let claimed = started || dragging || stopped || clicked || response.double_clicked();
        match self.tool {
            Tool::Select => {
                if started && let Some(p) = press {
                    self.gesture = self.grab(p, tolerance);
                }
                if (dragging || stopped)
                    && let Some(p) = at
                {
                    self.drag_to(p);
                }
                if clicked && let Some(p) = at {
                    self.selected = self.set.hit(p, tolerance, ptm_annotate::raster::Options::default().label_scale);
                }
            }
            Tool::Point => {
                if clicked && let Some(p) = at {
                    self.add(Shape::Point(p), made_under);
                }
            }
            Tool::Text => {
                if clicked && let Some(p) = at {
                    let text =
                        if self.label_text.trim().is_empty() { "Label".to_owned() } else { self.label_text.clone() };
                    self.add(Shape::Text { at: p, text }, made_under);
                }
            }
            Tool::Polyline | Tool::Polygon => {
                if clicked && let Some(p) = at {
                    self.draft.push(p);
                }
                if response.double_clicked() {
                    self.finish_draft(made_under);
                }
            }
            Tool::Rectangle => {
                if started && let Some(p) = press {
                    self.gesture = Gesture::Rectangle { from: p, to: p };
                }
                if let (Gesture::Rectangle { from, .. }, Some(p)) = (self.gesture, at)
                    && (dragging || stopped)
                {
                    self.gesture = Gesture::Rectangle { from, to: p };
                }
                if stopped && let Gesture::Rectangle { from, to } = self.gesture {
                    self.gesture = Gesture::Idle;
                    if (from.x - to.x).abs() * f64::from(t.zoom()) >= 2.0
                        && (from.y - to.y).abs() * f64::from(t.zoom()) >= 2.0
                    {
                        self.add(Shape::Rectangle { from, to }, made_under);
                    }
                }
            }
            Tool::Ruler | Tool::Scale => {
                if started && let Some(p) = press {
                    self.gesture = Gesture::Segment { from: p };
                }
                if let (Gesture::Segment { from }, Some(p)) = (self.gesture, at)
                    && (dragging || stopped)
                {
                    let target = if self.tool == Tool::Ruler { &mut self.ruler } else { &mut self.scale_segment };
                    *target = Some((from, p));
                }
                if stopped {
                    self.gesture = Gesture::Idle;
                }
            }
        }
        if stopped && matches!(self.gesture, Gesture::MoveShape { .. } | Gesture::MoveVertex { .. }) {
            self.gesture = Gesture::Idle;
        }
        claimed
    }

    /// What a press at `p` takes hold of: a vertex of the selected mark, else a mark
    /// (which becomes selected).
    fn grab(&mut self, p: Point, tolerance: f64) -> Gesture {
        if let Some(id) = self.selected
            && let Some(a) = self.set.get(id)
            && let Some(index) = a.shape.vertices().iter().position(|v| v.distance(p) <= tolerance)
            && !matches!(a.shape, Shape::Text { .. } | Shape::Point(_))
        {
            return Gesture::MoveVertex { id, index };
        }
        match self.set.hit(p, tolerance, ptm_annotate::raster::Options::default().label_scale) {
            Some(id) => {
                self.selected = Some(id);
                Gesture::MoveShape { id, last: p }
            }
            None => Gesture::Idle,
        }
    }

    fn drag_to(&mut self, p: Point) {
        match self.gesture {
            Gesture::MoveVertex { id, index } => {
                if let Some(a) = self.set.get_mut(id) {
                    a.shape.move_vertex(index, p);
                    self.changed = true;
                }
            }
            Gesture::MoveShape { id, last } => {
                if let Some(a) = self.set.get_mut(id) {
                    a.shape.translate(p.x - last.x, p.y - last.y);
                    self.changed = true;
                }
                self.gesture = Gesture::MoveShape { id, last: p };
            }
            _ => {}
        }
    }

    fn add(&mut self, shape: Shape, made_under: &MadeUnder) {
        let id = self.set.add_made_under(shape, self.colour, "", Some(made_under.clone()));
        self.selected = Some(id);
        self.changed = true;
    }

    /// Ends the polyline or polygon being drawn, if it has enough vertices.
    pub fn finish_draft(&mut self, made_under: &MadeUnder) {
        let mut points = std::mem::take(&mut self.draft);
        // A double-click's two clicks add the same place twice.
        points.dedup_by(|a, b| a.distance(*b) < 1e-6);
        let shape = match self.tool {
            Tool::Polygon if points.len() >= 3 => Shape::Polygon(points),
            Tool::Polyline if points.len() >= 2 => Shape::Polyline(points),
            _ => return,
        };
        self.add(shape, made_under);
    }

    /// Sets the scale from the marked segment and the typed length and unit.
    pub fn apply_scale(&mut self) {
        let Some((a, b)) = self.scale_segment else {
            self.message = Some("Drag along a feature of known length first.".into());
            return;
        };
        let length = self.scale_length.trim().replace(',', ".").parse::<f64>().unwrap_or(f64::NAN);
        match Scale::from_segment(a, b, length, &self.scale_unit) {
            Ok(scale) => {
                self.set.scale = Some(scale);
                self.changed = true;
                self.message = None;
            }
            Err(e) => self.message = Some(e.to_string()),
        }
    }

    /// Sets the scale from the typed number of units per pixel and the typed unit.
    pub fn apply_typed_scale(&mut self) {
        let value = self.units_per_pixel.trim().replace(',', ".").parse::<f64>().unwrap_or(f64::NAN);
        match Scale::new(value, &self.scale_unit) {
            Ok(scale) => {
                self.set.scale = Some(scale);
                self.changed = true;
                self.message = None;
            }
            Err(e) => self.message = Some(e.to_string()),
        }
    }

    /// The ruler's length, with the scale's units when set.
    pub fn ruler_measurement(&self) -> Option<Measurement> {
        self.ruler.map(|(a, b)| Measurement::of(&Shape::Polyline(vec![a, b]), self.set.scale.as_ref()))
    }

    /// Paints the marks, the drawing in progress, the ruler, the scale segment and the scale
    /// bar. `image` is the image area (the scale bar sits in its bottom-left corner).
    pub fn paint(&self, painter: &Painter, t: MapScreen, image: Rect) {
        let font = FontId::proportional(13.0);
        for a in &self.set.items {
            let colour = colour32(a.colour);
            let selected = self.selected == Some(a.id);
            let stroke = Stroke::new(if selected { 3.5 } else { 2.0 }, colour);
            let points: Vec<Pos2> = a.shape.vertices().into_iter().map(|p| to_screen(&t, p)).collect();
            match &a.shape {
                Shape::Point(_) => {
                    painter.circle_filled(points[0], 5.0, Color32::BLACK);
                    painter.circle_filled(points[0], if selected { 4.5 } else { 3.5 }, colour);
                }
                Shape::Text { text, .. } => {
                    let rect = painter.text(points[0], Align2::LEFT_TOP, text, font.clone(), colour);
                    painter.rect_filled(rect.expand(2.0), 2.0, Color32::from_black_alpha(140));
                    painter.text(points[0], Align2::LEFT_TOP, text, font.clone(), colour);
                    if selected {
                        painter.rect_stroke(rect.expand(3.0), 2.0, Stroke::new(1.5, colour), egui::StrokeKind::Outside);
                    }
                }
                shape => {
                    if shape.is_closed() {
                        if is_convex(&points) {
                            painter.add(egui::Shape::convex_polygon(
                                points.clone(),
                                colour.gamma_multiply(0.25),
                                stroke,
                            ));
                        } else {
                            painter.add(egui::Shape::closed_line(points.clone(), stroke));
                        }
                    } else {
                        painter.add(egui::Shape::line(points.clone(), stroke));
                    }
                    let m = Measurement::of(shape, self.set.scale.as_ref());
                    let end = points[points.len() - 1];
                    readout(painter, end + vec2(6.0, 6.0), &m.short(), colour);
                    if selected {
                        for p in &points {
                            painter.rect_filled(Rect::from_center_size(*p, vec2(7.0, 7.0)), 1.0, Color32::WHITE);
                            painter.rect_stroke(
                                Rect::from_center_size(*p, vec2(7.0, 7.0)),
                                1.0,
                                Stroke::new(1.0, Color32::BLACK),
                                egui::StrokeKind::Inside,
                            );
                        }
                    }
                }
            }
        }
        let draft_colour = colour32(self.colour);
        if !self.draft.is_empty() {
            let mut points: Vec<Pos2> = self.draft.iter().map(|p| to_screen(&t, *p)).collect();
            if let Some(h) = self.hover {
                points.push(to_screen(&t, h));
            }
            painter.add(egui::Shape::line(points.clone(), Stroke::new(1.5, draft_colour)));
            for p in &points[..self.draft.len()] {
                painter.circle_filled(*p, 3.0, draft_colour);
            }
        }
        if let Gesture::Rectangle { from, to } = self.gesture {
            painter.rect_stroke(
                Rect::from_two_pos(to_screen(&t, from), to_screen(&t, to)),
                0.0,
                Stroke::new(1.5, draft_colour),
                egui::StrokeKind::Middle,
            );
        }
        if let (Some((a, b)), Some(m)) = (self.ruler, self.ruler_measurement()) {
            segment(painter, to_screen(&t, a), to_screen(&t, b), Color32::WHITE);
            readout(painter, to_screen(&t, b) + vec2(8.0, 8.0), &m.describe(), Color32::WHITE);
        }
        if let Some((a, b)) = self.scale_segment
            && self.active
            && self.tool == Tool::Scale
        {
            let yellow = Color32::from_rgb(250, 210, 30);
            segment(painter, to_screen(&t, a), to_screen(&t, b), yellow);
            readout(painter, to_screen(&t, b) + vec2(8.0, 8.0), &format!("{:.1} px", a.distance(b)), yellow);
        }
        if self.show_scale_bar
            && let Some(scale) = &self.set.scale
        {
            let zoom = f64::from(t.zoom().max(1e-6));
            let (units, map_pixels) = scale.bar(f64::from(image.width()) / 5.0 / zoom);
            let length = (map_pixels * zoom) as f32;
            let left = image.left() + 12.0;
            let bottom = image.bottom() - 12.0;
            let bar = Rect::from_min_max(pos2(left, bottom - 6.0), pos2(left + length, bottom));
            let text = format!("{} {}", format_number(units), scale.unit);
            let label =
                painter.text(pos2(left, bar.top() - 4.0), Align2::LEFT_BOTTOM, &text, font.clone(), Color32::WHITE);
            painter.rect_filled(bar.union(label).expand(4.0), 3.0, Color32::from_black_alpha(150));
            painter.rect_filled(bar, 0.0, Color32::WHITE);
            painter.text(pos2(left, bar.top() - 4.0), Align2::LEFT_BOTTOM, &text, font, Color32::WHITE);
        }
    }

    /// The tools, the scale, and the list of marks with the selected one's editor.
    pub fn panel(&mut self, ui: &mut Ui) -> Option<PanelAction> {
        let mut action = None;
        ui.checkbox(&mut self.active, "Annotate")
            .on_hover_text("While on, the left button draws and edits marks instead of moving the light.");
        if self.active {
            ui.horizontal_wrapped(|ui| {
                for tool in Tool::ALL {
                    if ui.selectable_value(&mut self.tool, tool, tool.label()).changed() {
                        self.draft.clear();
                    }
                }
            });
            ui.label(egui::RichText::new(self.tool.hint()).small());
            ui.horizontal(|ui| {
                ui.label("Colour");
                let mut c = colour32(self.colour);
                if ui.color_edit_button_srgba(&mut c).changed() {
                    self.colour = Colour(c.to_srgba_unmultiplied());
                }
            });
            if self.tool == Tool::Text {
                ui.horizontal(|ui| {
                    let label = ui.label("Label").id;
                    ui.text_edit_singleline(&mut self.label_text).labelled_by(label);
                });
            }
        }
        if let Some(m) = self.ruler_measurement() {
            ui.horizontal(|ui| {
                ui.label(format!("Ruler: {}", m.describe()));
                if ui.small_button("Keep").on_hover_text("Keep the ruler as a line annotation.").clicked()
                    && let Some((a, b)) = self.ruler.take()
                {
                    let id =
                        self.set.add_made_under(Shape::Polyline(vec![a, b]), self.colour, "ruler", self.view.clone());
                    self.selected = Some(id);
                    self.changed = true;
                }
                if ui.small_button("Clear").clicked() {
                    self.ruler = None;
                }
            });
        }
        self.scale_controls(ui);
        ui.separator();
        let mut remove = None;
        for a in &self.set.items {
            let text = match &a.shape {
                Shape::Text { text, .. } => format!("#{} text “{text}”", a.id),
                shape if a.note.is_empty() => format!("#{} {}", a.id, shape.kind()),
                shape => format!("#{} {} — {}", a.id, shape.kind(), a.note),
            };
            if ui.selectable_label(self.selected == Some(a.id), text).clicked() {
                self.selected = Some(a.id);
            }
        }
        let scale = self.set.scale.clone();
        if let Some(id) = self.selected
            && let Some(a) = self.set.get_mut(id)
        {
            ui.separator();
            ui.label(Measurement::of(&a.shape, scale.as_ref()).describe());
            if let Shape::Text { text, .. } = &mut a.shape {
                ui.horizontal(|ui| {
                    let label = ui.label("Text").id;
                    self.changed |= ui.text_edit_singleline(text).labelled_by(label).changed();
                });
            }
            if let Some(under) = &a.made_under {
                ui.label(
                    egui::RichText::new(format!(
                        "Made under {} with the light at ({:.2}, {:.2})",
                        under.effect,
                        under.light.lu(),
                        under.light.lv()
                    ))
                    .small(),
                );
                if ui
                    .button("Restore view")
                    .on_hover_text("Show the effect, its parameters and the light this mark was made under.")
                    .clicked()
                {
                    action = Some(PanelAction::RestoreView(under.clone()));
                }
            }
            let note = ui.label("Note").id;
            self.changed |= ui.text_edit_multiline(&mut a.note).labelled_by(note).changed();
            ui.horizontal(|ui| {
                let mut c = colour32(a.colour);
                if ui.color_edit_button_srgba(&mut c).changed() {
                    a.colour = Colour(c.to_srgba_unmultiplied());
                    self.changed = true;
                }
                if ui.button("Delete").clicked() {
                    remove = Some(id);
                }
            });
        }
        if let Some(id) = remove {
            self.set.remove(id);
            self.selected = None;
            self.changed = true;
        }
        ui.separator();
        ui.checkbox(&mut self.show_scale_bar, "Scale bar");
        if ui.button("Export GeoJSON…").clicked() {
            action = Some(PanelAction::ExportGeoJson);
        }
        action
    }

    fn scale_controls(&mut self, ui: &mut Ui) {
        match self.set.scale.clone() {
            Some(s) => {
                ui.horizontal(|ui| {
                    ui.label(format!("Scale: {} {} per pixel", format_number(s.units_per_pixel), s.unit));
                    if ui.small_button("Clear scale").clicked() {
                        self.set.scale = None;
                        self.changed = true;
                    }
                });
            }
            None => {
                ui.label("No scale set: lengths are in pixels.");
            }
        }
        if self.active && self.tool == Tool::Scale {
            ui.horizontal(|ui| {
                let length = ui.label("Known length").id;
                ui.add(egui::TextEdit::singleline(&mut self.scale_length).desired_width(60.0)).labelled_by(length);
                let unit = ui.label("unit").id;
                ui.add(egui::TextEdit::singleline(&mut self.scale_unit).desired_width(40.0)).labelled_by(unit);
                if ui.button("Apply scale").clicked() {
                    self.apply_scale();
                }
            });
            ui.horizontal(|ui| {
                let typed = ui.label("or units per pixel").id;
                let field = ui
                    .add(egui::TextEdit::singleline(&mut self.units_per_pixel).desired_width(60.0))
                    .labelled_by(typed);
                let entered = field.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                if ui.button("Set").clicked() || entered {
                    self.apply_typed_scale();
                }
            });
        }
        if let Some(m) = &self.message {
            ui.colored_label(ui.visuals().error_fg_color, m);
        }
    }

    /// Draws the marks (and the scale bar, when shown) into an image: `rgba` is a
    /// `width × height` image whose top-left pixel shows map pixel `origin`, `zoom` image
    /// pixels per map pixel.
    pub fn draw_into(&self, rgba: &mut [u8], width: u32, height: u32, placement: ptm_annotate::raster::Placement) {
        let options = ptm_annotate::raster::Options { placement, scale_bar: self.show_scale_bar, ..Default::default() };
        ptm_annotate::raster::draw(&self.set, rgba, width, height, &options);
    }
}

fn colour32(c: Colour) -> Color32 {
    let [r, g, b, a] = c.0;
    Color32::from_rgba_unmultiplied(r, g, b, a)
}

fn segment(painter: &Painter, a: Pos2, b: Pos2, colour: Color32) {
    painter.line_segment([a, b], Stroke::new(4.0, Color32::from_black_alpha(160)));
    painter.line_segment([a, b], Stroke::new(2.0, colour));
    let normal = (b - a).normalized().rot90() * 5.0;
    for p in [a, b] {
        painter.line_segment([p - normal, p + normal], Stroke::new(2.0, colour));
    }
}

fn readout(painter: &Painter, at: Pos2, text: &str, colour: Color32) {
    let font = FontId::proportional(12.0);
    let rect = painter.text(at, Align2::LEFT_TOP, text, font.clone(), colour);
    painter.rect_filled(rect.expand(2.0), 2.0, Color32::from_black_alpha(150));
    painter.text(at, Align2::LEFT_TOP, text, font, colour);
}

fn is_convex(points: &[Pos2]) -> bool {
    let n = points.len();
    let mut sign = 0.0f32;
    for i in 0..n {
        let (a, b, c) = (points[i], points[(i + 1) % n], points[(i + 2) % n]);
        let cross = (b - a).x * (c - b).y - (b - a).y * (c - b).x;
        if cross.abs() > 1e-3 {
            if sign != 0.0 && cross.signum() != sign {
                return false;
            }
            sign = cross.signum();
        }
    }
    true
}

/// The annotation layer as the viewer's overlay: it loads `IMAGE.annotations.ron` when a map
/// is shown, saves it (atomically) after every change, claims the pointer while *Annotate* is
/// on, draws the marks on the image while *Show marks* is on, and into snapshots when *In
/// snapshots* is on.
#[derive(Debug)]
pub struct AnnotationOverlay {
    /// The marks and tools.
    pub layer: AnnotationLayer,
    /// The image whose annotations these are; `None` for the sample (nothing is saved).
    pub image: Option<std::path::PathBuf>,
    /// Whether the marks (and the scale bar) are drawn on the image.
    pub shown: bool,
    /// Whether snapshots include the marks and the scale bar.
    pub in_snapshots: bool,
    /// The last save or load problem.
    pub problem: Option<String>,
    /// Commands for the viewer (restoring a mark's view), taken by [`ImageOverlay::take_commands`].
    commands: Vec<crate::Command>,
}

impl Default for AnnotationOverlay {
    fn default() -> Self {
        Self {
            layer: AnnotationLayer::default(),
            image: None,
            shown: true,
            in_snapshots: false,
            problem: None,
            commands: Vec::new(),
        }
    }
}

impl AnnotationOverlay {
    /// The overlay as the command line sets it up: `--with-annotations` turns *In snapshots* on
    /// and, in a `--screenshot` run, draws the marks and the scale bar into the screenshot,
    /// which otherwise shows the image alone.
    pub fn from_command_line(with_annotations: bool, screenshot: bool) -> Self {
        Self { shown: with_annotations || !screenshot, in_snapshots: with_annotations, ..Self::default() }
    }

    /// Writes the annotations beside the image if they changed and no drag is under way.
    pub fn save_if_changed(&mut self) {
        if !self.layer.changed || self.layer.gesture != Gesture::Idle {
            return;
        }
        self.layer.changed = false;
        if let Some(image) = &self.image {
            let file = ptm_annotate::annotations_path(image);
            self.problem = self.layer.set.save(&file).err().map(|e| e.to_string());
        }
    }

    fn export_geojson(&mut self) {
        let Some(image) = &self.image else {
            self.problem = Some("the sample has no file to export beside".into());
            return;
        };
        let path = ptm_annotate::geojson::export_path(image);
        self.problem = Some(match ptm_annotate::geojson::save(&self.layer.set, &path) {
            Ok(()) => format!("exported {}", path.display()),
            Err(e) => e.to_string(),
        });
    }
}

impl ImageOverlay for AnnotationOverlay {
    fn name(&self) -> &str {
        "Annotations"
    }

    fn paint(&mut self, ctx: &OverlayContext<'_>) {
        if self.shown || self.layer.active {
            self.layer.paint(ctx.painter, ctx.transform, ctx.transform.image_rect);
        }
        self.save_if_changed();
    }

    fn claims_pointer(&self) -> bool {
        self.layer.active
    }

    fn pointer(&mut self, response: &Response, ctx: &OverlayContext<'_>) {
        let made_under = MadeUnder { light: ctx.light, effect: ctx.effect.to_owned(), params: ctx.params.clone() };
        self.layer.interact(&response.ctx, response, ctx.transform, &made_under);
    }

    fn controls(&mut self, ui: &mut Ui) {
        match self.layer.panel(ui) {
            Some(PanelAction::ExportGeoJson) => self.export_geojson(),
            Some(PanelAction::RestoreView(view)) => self.commands.extend(restore_commands(&view)),
            None => {}
        }
        ui.checkbox(&mut self.shown, "Show marks").on_hover_text("Draw the marks and the scale bar on the image.");
        ui.checkbox(&mut self.in_snapshots, "In snapshots");
        if let Some(p) = &self.problem {
            ui.label(egui::RichText::new(p).small());
        }
    }

    fn take_commands(&mut self) -> Vec<crate::Command> {
        std::mem::take(&mut self.commands)
    }

    fn snapshot_layer(&self) -> Option<SnapshotLayer> {
        if !self.in_snapshots {
            return None;
        }
        let layer = self.layer.clone();
        Some(std::sync::Arc::new(move |rgba: &mut [u8], w: u32, h: u32| {
            layer.draw_into(rgba, w, h, ptm_annotate::raster::Placement::default());
        }))
    }

    fn map_changed(&mut self, _map: &std::sync::Arc<ptm_core::ReflectanceMap>, file: Option<&str>) {
        self.save_if_changed();
        self.image = file.map(std::path::PathBuf::from);
        let set = match &self.image {
            Some(image) => {
                let path = ptm_annotate::annotations_path(image);
                if path.exists() {
                    match Annotations::load(&path) {
                        Ok(set) => set,
                        Err(e) => {
                            // Keep the unreadable file as it is: nothing is saved over it until
                            // the user changes something.
                            self.problem = Some(e.to_string());
                            Annotations::default()
                        }
                    }
                } else {
                    Annotations::default()
                }
            }
            None => Annotations::default(),
        };
        let (active, tool, colour) = (self.layer.active, self.layer.tool, self.layer.colour);
        self.layer = AnnotationLayer { active, tool, colour, ..AnnotationLayer::new(set) };
    }
}
