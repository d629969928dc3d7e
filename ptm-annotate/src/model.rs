//! The annotation model: shapes in map pixel coordinates, with a colour, a note and the view
//! they were made under.

use ptm_core::Light;
use ptm_transforms::Params;
use serde::{Deserialize, Serialize};

use crate::{Measurement, Scale};

/// A position in map pixel coordinates: x to the right, y down, (0, 0) the top-left corner of
/// the top-left pixel, so that pixel (i, j) covers i..i+1 × j..j+1 and its centre is
/// (i + 0.5, j + 0.5). Fractions are kept: annotations stay where they were drawn at any zoom.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Columns from the left edge.
    pub x: f64,
    /// Rows from the top edge.
    pub y: f64,
}

impl Point {
    /// A point at (x, y).
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// The distance to `other`, in pixels.
    pub fn distance(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// The distance to the segment `a`–`b`, in pixels.
    pub fn distance_to_segment(self, a: Point, b: Point) -> f64 {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 { (((self.x - a.x) * dx + (self.y - a.y) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
        self.distance(Point::new(a.x + t * dx, a.y + t * dy))
    }

    fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

/// What an annotation marks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// One position.
    Point(Point),
    /// An open line through the points (a ruler is a polyline of two points).
    Polyline(Vec<Point>),
    /// A closed outline; the last point joins the first.
    Polygon(Vec<Point>),
    /// An axis-aligned rectangle between two opposite corners.
    Rectangle {
        /// One corner.
        from: Point,
        /// The opposite corner.
        to: Point,
    },
    /// A text label anchored at its top-left corner.
    Text {
        /// Where the text starts.
        at: Point,
        /// What it says.
        text: String,
    },
}

impl Shape {
    /// The kind of shape, as JSON and the viewer name it.
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Point(_) => "point",
            Shape::Polyline(_) => "polyline",
            Shape::Polygon(_) => "polygon",
            Shape::Rectangle { .. } => "rectangle",
            Shape::Text { .. } => "text",
        }
    }

    /// The outline's vertices: a rectangle's four corners, a point's or label's anchor.
    pub fn vertices(&self) -> Vec<Point> {
        match self {
            Shape::Point(p) | Shape::Text { at: p, .. } => vec![*p],
            Shape::Polyline(points) | Shape::Polygon(points) => points.clone(),
            Shape::Rectangle { from, to } => {
                vec![*from, Point::new(to.x, from.y), *to, Point::new(from.x, to.y)]
            }
        }
    }

    /// Whether the outline closes (polygons and rectangles).
    pub fn is_closed(&self) -> bool {
        matches!(self, Shape::Polygon(_) | Shape::Rectangle { .. })
    }

    /// The segments of the outline.
    pub fn segments(&self) -> Vec<(Point, Point)> {
        let v = self.vertices();
        let mut out: Vec<(Point, Point)> = v.windows(2).map(|w| (w[0], w[1])).collect();
        if self.is_closed() && v.len() > 2 {
            out.push((v[v.len() - 1], v[0]));
        }
        out
    }

    /// The length in pixels: a polyline's length, a closed shape's perimeter, 0 for points
    /// and labels.
    pub fn length(&self) -> f64 {
        match self {
            Shape::Point(_) | Shape::Text { .. } => 0.0,
            _ => self.segments().iter().map(|(a, b)| a.distance(*b)).sum(),
        }
    }

    /// The enclosed area in square pixels (shoelace formula; a self-crossing polygon counts
    /// its loops with their signs), for polygons and rectangles only.
    pub fn area(&self) -> Option<f64> {
        if !self.is_closed() {
            return None;
        }
        let v = self.vertices();
        let twice: f64 = (0..v.len())
            .map(|i| {
                let (a, b) = (v[i], v[(i + 1) % v.len()]);
                a.x * b.y - b.x * a.y
            })
            .sum();
        Some(twice.abs() / 2.0)
    }

    /// The distance from `p` to the shape in pixels: to the outline, 0 inside a closed shape;
    /// to the anchor of a point; to the box of a label of `label_size` (width, height) pixels.
    pub fn distance(&self, p: Point, label_size: (f64, f64)) -> f64 {
        match self {
            Shape::Point(at) => p.distance(*at),
            Shape::Text { at, .. } => {
                let dx = (at.x - p.x).max(p.x - (at.x + label_size.0)).max(0.0);
                let dy = (at.y - p.y).max(p.y - (at.y + label_size.1)).max(0.0);
                dx.hypot(dy)
            }
            _ => {
                if self.is_closed() && self.contains(p) {
                    return 0.0;
                }
                self.segments().iter().map(|(a, b)| p.distance_to_segment(*a, *b)).fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// Whether `p` lies inside a closed shape (even-odd rule); false for open shapes.
    pub fn contains(&self, p: Point) -> bool {
        if !self.is_closed() {
            return false;
        }
        let mut inside = false;
        for (a, b) in self.segments() {
            if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                inside = !inside;
            }
        }
        inside
    }

    /// Moves every vertex by (dx, dy).
    pub fn translate(&mut self, dx: f64, dy: f64) {
        let shift = |p: &mut Point| {
            p.x += dx;
            p.y += dy;
        };
        match self {
            Shape::Point(p) | Shape::Text { at: p, .. } => shift(p),
            Shape::Polyline(points) | Shape::Polygon(points) => points.iter_mut().for_each(shift),
            Shape::Rectangle { from, to } => {
                shift(from);
                shift(to);
            }
        }
    }

    /// Moves vertex `index` (of [`Shape::vertices`]) to `to`; a rectangle's corner drags its
    /// two edges. Out-of-range indices change nothing.
    pub fn move_vertex(&mut self, index: usize, to: Point) {
        match self {
            Shape::Point(p) | Shape::Text { at: p, .. } if index == 0 => *p = to,
            Shape::Polyline(points) | Shape::Polygon(points) => {
                if let Some(p) = points.get_mut(index) {
                    *p = to;
                }
            }
            Shape::Rectangle { from, to: corner } => match index {
                0 => *from = to,
                1 => (corner.x, from.y) = (to.x, to.y),
                2 => *corner = to,
                3 => (from.x, corner.y) = (to.x, to.y),
                _ => {}
            },
            _ => {}
        }
    }

    /// Whether the shape can be drawn: enough vertices, all finite.
    pub fn is_valid(&self) -> bool {
        let v = self.vertices();
        let enough = match self {
            Shape::Polyline(p) => p.len() >= 2,
            Shape::Polygon(p) => p.len() >= 3,
            _ => true,
        };
        enough && v.iter().all(|p| p.is_finite())
    }
}

/// An sRGB colour with alpha.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Colour(pub [u8; 4]);

impl Colour {
    /// Opaque red, the first colour offered.
    pub const RED: Colour = Colour([230, 40, 40, 255]);
    /// Opaque yellow.
    pub const YELLOW: Colour = Colour([250, 210, 30, 255]);
    /// Opaque cyan.
    pub const CYAN: Colour = Colour([40, 210, 230, 255]);
    /// Opaque white.
    pub const WHITE: Colour = Colour([255, 255, 255, 255]);
    /// Opaque black.
    pub const BLACK: Colour = Colour([0, 0, 0, 255]);

    /// `#rrggbbaa`.
    pub fn hex(self) -> String {
        let [r, g, b, a] = self.0;
        format!("#{r:02x}{g:02x}{b:02x}{a:02x}")
    }
}

/// The view an annotation was made under, so that it can be shown again as its author saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MadeUnder {
    /// The light.
    pub light: Light,
    /// The effect's name.
    pub effect: String,
    /// The effect's parameters.
    #[serde(default)]
    pub params: Params,
}

/// One mark on the image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Annotation {
    /// Unique within its set; kept when others are deleted.
    pub id: u64,
    /// What it marks.
    pub shape: Shape,
    /// Its colour.
    pub colour: Colour,
    /// Free text.
    #[serde(default)]
    pub note: String,
    /// The view it was made under, when known.
    #[serde(default)]
    pub made_under: Option<MadeUnder>,
}

/// The annotations of one image and its scale: what the RON file beside the image holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Annotations {
    /// The file layout's version (1).
    #[serde(default = "version_one")]
    pub version: u32,
    /// Real units per pixel, when set.
    #[serde(default)]
    pub scale: Option<Scale>,
    /// The marks, in drawing order.
    #[serde(default)]
    pub items: Vec<Annotation>,
}

fn version_one() -> u32 {
    1
}

impl Default for Annotations {
    fn default() -> Self {
        Self { version: 1, scale: None, items: Vec::new() }
    }
}

impl Annotations {
    /// Adds an annotation and returns its id.
    pub fn add(&mut self, shape: Shape, colour: Colour, note: &str) -> u64 {
        self.add_made_under(shape, colour, note, None)
    }

    /// Adds an annotation with the view it was made under and returns its id.
    pub fn add_made_under(&mut self, shape: Shape, colour: Colour, note: &str, made_under: Option<MadeUnder>) -> u64 {
        let id = self.items.iter().map(|a| a.id + 1).max().unwrap_or(1);
        self.items.push(Annotation { id, shape, colour, note: note.to_owned(), made_under });
        id
    }

    /// The annotation with this id.
    pub fn get(&self, id: u64) -> Option<&Annotation> {
        self.items.iter().find(|a| a.id == id)
    }

    /// The annotation with this id, to edit.
    pub fn get_mut(&mut self, id: u64) -> Option<&mut Annotation> {
        self.items.iter_mut().find(|a| a.id == id)
    }

    /// Removes the annotation with this id; returns it if there was one.
    pub fn remove(&mut self, id: u64) -> Option<Annotation> {
        let i = self.items.iter().position(|a| a.id == id)?;
        Some(self.items.remove(i))
    }

    /// The topmost annotation within `tolerance` pixels of `p` (labels measured with the
    /// built-in font at `label_scale`).
    pub fn hit(&self, p: Point, tolerance: f64, label_scale: u32) -> Option<u64> {
        self.items
            .iter()
            .rev()
            .map(|a| {
                let size = match &a.shape {
                    Shape::Text { text, .. } => crate::font::text_size(text, label_scale),
                    _ => (0, 0),
                };
                (a.id, a.shape.distance(p, (f64::from(size.0), f64::from(size.1))))
            })
            .filter(|(_, d)| *d <= tolerance)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id)
    }

    /// Length and area of an annotation, in pixels and, with a scale, in its units.
    pub fn measure(&self, id: u64) -> Option<Measurement> {
        self.get(id).map(|a| Measurement::of(&a.shape, self.scale.as_ref()))
    }

    /// Drops what cannot be drawn (too few or non-finite vertices) and renumbers duplicate
    /// ids; returns how many were dropped. Run on every file read.
    pub fn sanitise(&mut self) -> usize {
        let before = self.items.len();
        self.items.retain(|a| a.shape.is_valid());
        let mut seen = std::collections::BTreeSet::new();
        let mut next = self.items.iter().map(|a| a.id + 1).max().unwrap_or(1);
        for a in &mut self.items {
            if !seen.insert(a.id) {
                a.id = next;
                next += 1;
                seen.insert(a.id);
            }
        }
        before - self.items.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Shape {
        Shape::Polygon(vec![Point::new(0.0, 0.0), Point::new(4.0, 0.0), Point::new(4.0, 3.0), Point::new(0.0, 3.0)])
    }

    #[test]
    fn lengths_and_areas_of_each_shape() {
        assert_eq!(square().length(), 14.0);
        assert_eq!(square().area(), Some(12.0));
        let line = Shape::Polyline(vec![Point::new(0.0, 0.0), Point::new(3.0, 4.0), Point::new(3.0, 10.0)]);
        assert_eq!(line.length(), 11.0);
        assert_eq!(line.area(), None);
        let rect = Shape::Rectangle { from: Point::new(5.0, 7.0), to: Point::new(1.0, 1.0) };
        assert_eq!(rect.area(), Some(24.0));
        assert_eq!(rect.length(), 20.0);
        // A triangle listed clockwise has the same area.
        let tri = Shape::Polygon(vec![Point::new(0.0, 0.0), Point::new(0.0, 6.0), Point::new(4.0, 0.0)]);
        assert_eq!(tri.area(), Some(12.0));
        assert_eq!(Shape::Point(Point::new(1.0, 1.0)).length(), 0.0);
    }

    #[test]
    fn hits_pick_the_nearest_topmost_shape() {
        let mut set = Annotations::default();
        let a = set.add(square(), Colour::RED, "");
        let b = set.add(Shape::Point(Point::new(10.0, 10.0)), Colour::RED, "");
        assert_eq!(set.hit(Point::new(2.0, 1.0), 2.0, 1), Some(a), "inside the polygon");
        assert_eq!(set.hit(Point::new(11.0, 10.5), 2.0, 1), Some(b));
        assert_eq!(set.hit(Point::new(30.0, 30.0), 2.0, 1), None);
        assert!(set.remove(a).is_some());
        assert_eq!(set.hit(Point::new(2.0, 1.0), 2.0, 1), None);
        // Ids are not reused while higher ones exist.
        let c = set.add(square(), Colour::RED, "");
        assert!(c > b);
    }

    #[test]
    fn editing_moves_vertices_and_whole_shapes() {
        let mut s = Shape::Rectangle { from: Point::new(0.0, 0.0), to: Point::new(2.0, 2.0) };
        s.move_vertex(1, Point::new(5.0, -1.0));
        assert_eq!(s, Shape::Rectangle { from: Point::new(0.0, -1.0), to: Point::new(5.0, 2.0) });
        s.translate(1.0, 1.0);
        assert_eq!(s.vertices()[0], Point::new(1.0, 0.0));
        let mut p = square();
        p.move_vertex(2, Point::new(8.0, 3.0));
        assert_eq!(p.area(), Some(18.0));
        p.move_vertex(9, Point::new(0.0, 0.0));
        assert_eq!(p.area(), Some(18.0));
    }

    #[test]
    fn sanitise_drops_undrawable_shapes_and_fixes_duplicate_ids() {
        let mut set = Annotations::default();
        set.add(square(), Colour::RED, "");
        set.add(Shape::Polyline(vec![Point::new(0.0, 0.0)]), Colour::RED, "");
        set.add(Shape::Point(Point::new(f64::NAN, 0.0)), Colour::RED, "");
        set.items.push(set.items[0].clone());
        assert_eq!(set.sanitise(), 2);
        assert_eq!(set.items.len(), 2);
        assert_ne!(set.items[0].id, set.items[1].id);
    }
}
