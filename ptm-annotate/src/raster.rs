//! Annotations drawn into an RGBA8 image: lines with anti-aliased edges, polygons filled
//! translucently and outlined, points as ringed dots, labels in the built-in font on a dark
//! box, ruler and area readouts, and a scale bar. `ptm render --annotations` and the viewer's
//! snapshots use this, so a saved image shows what the screen showed.
//!
//! Lines, dots and labels keep their size in image pixels whatever the placement, as on
//! screen; only the positions follow the map.

use crate::font;
use crate::{Annotations, Colour, Measurement, Point, Shape, format_number};

/// Where the image sits on the map: image pixel (i, j) shows map position
/// origin + (i, j) / zoom. A full-resolution render of the whole map is the default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The map position at the image's top-left corner.
    pub origin: Point,
    /// Image pixels per map pixel.
    pub zoom: f64,
}

impl Default for Placement {
    fn default() -> Self {
        Self { origin: Point::new(0.0, 0.0), zoom: 1.0 }
    }
}

impl Placement {
    /// The placement of a render of a map region starting at map pixel (x, y), one output
    /// pixel every `step` map pixels (ptm-transforms' `Region`).
    pub fn region(x: u32, y: u32, step: u32) -> Self {
        Self { origin: Point::new(f64::from(x), f64::from(y)), zoom: 1.0 / f64::from(step.max(1)) }
    }

    /// The image position of a map position.
    pub fn to_image(&self, p: Point) -> Point {
        Point::new((p.x - self.origin.x) * self.zoom, (p.y - self.origin.y) * self.zoom)
    }
}

/// What to draw and how.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Where the image sits on the map.
    pub placement: Placement,
    /// Line width in image pixels.
    pub line_width: f64,
    /// Integer scale of the 5 × 7 font.
    pub label_scale: u32,
    /// Draw a scale bar in the bottom-left corner when the set has a scale.
    pub scale_bar: bool,
    /// Write the length of polylines and the area of closed shapes beside them.
    pub measurements: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self { placement: Placement::default(), line_width: 2.0, label_scale: 2, scale_bar: true, measurements: true }
    }
}

/// Draws `set` over `rgba` (`width × height` RGBA8 pixels, rows top-down), blending by each
/// colour's alpha. The image's alpha is left as it was.
pub fn draw(set: &Annotations, rgba: &mut [u8], width: u32, height: u32, options: &Options) {
    if rgba.len() != width as usize * height as usize * 4 {
        return;
    }
    let mut canvas = Canvas { rgba, width: width as i64, height: height as i64 };
    let place = |p: Point| options.placement.to_image(p);
    let half = (options.line_width / 2.0).max(0.5);
    let label_scale = options.label_scale.max(1);
    for a in &set.items {
        if !a.shape.is_valid() {
            continue;
        }
        let points: Vec<Point> = a.shape.vertices().into_iter().map(place).collect();
        match &a.shape {
            Shape::Point(_) => {
                canvas.disc(points[0], half * 2.0 + 2.0, Colour([0, 0, 0, a.colour.0[3]]));
                canvas.disc(points[0], half * 2.0, a.colour);
            }
            Shape::Text { text, .. } => canvas.label(points[0], text, label_scale, a.colour),
            shape => {
                if shape.is_closed() {
                    let [r, g, b, alpha] = a.colour.0;
                    canvas.fill(&points, Colour([r, g, b, alpha / 4]));
                }
                let mut outline = points.clone();
                if shape.is_closed() {
                    outline.push(points[0]);
                }
                for w in outline.windows(2) {
                    canvas.line(w[0], w[1], half, a.colour);
                }
                if options.measurements {
                    let text = Measurement::of(shape, set.scale.as_ref()).short();
                    let end = points[points.len() - 1];
                    canvas.label(Point::new(end.x + 6.0, end.y + 6.0), &text, label_scale, a.colour);
                }
            }
        }
    }
    if options.scale_bar
        && let Some(scale) = &set.scale
    {
        let zoom = options.placement.zoom.max(1e-9);
        let (units, map_pixels) = scale.bar(width as f64 / 5.0 / zoom);
        let length = map_pixels * zoom;
        let text = format!("{} {}", format_number(units), scale.unit);
        let (tw, th) = font::text_size(&text, label_scale);
        let margin = 12.0;
        let bar_height = 6.0;
        let left = margin;
        let bottom = height as f64 - margin;
        let box_width = length.max(f64::from(tw)) + 8.0;
        let box_height = bar_height + f64::from(th) + 12.0;
        canvas.rectangle(left - 4.0, bottom - box_height + 4.0, box_width, box_height, Colour([0, 0, 0, 150]));
        canvas.rectangle(left, bottom - bar_height, length, bar_height, Colour::WHITE);
        let text_at = Point::new(left, bottom - bar_height - 4.0 - f64::from(th));
        font::for_each_pixel(&text, label_scale, |x, y| {
            canvas.blend(text_at.x as i64 + i64::from(x), text_at.y as i64 + i64::from(y), Colour::WHITE, 1.0);
        });
    }
}

struct Canvas<'a> {
    rgba: &'a mut [u8],
    width: i64,
    height: i64,
}

impl Canvas<'_> {
    /// Blends `colour` into pixel (x, y) with `coverage` (0..1) times its alpha.
    fn blend(&mut self, x: i64, y: i64, colour: Colour, coverage: f64) {
        if x < 0 || y < 0 || x >= self.width || y >= self.height || coverage <= 0.0 {
            return;
        }
        let a = coverage.min(1.0) * f64::from(colour.0[3]) / 255.0;
        let i = ((y * self.width + x) * 4) as usize;
        for c in 0..3 {
            let old = f64::from(self.rgba[i + c]);
            self.rgba[i + c] = (old + (f64::from(colour.0[c]) - old) * a).round() as u8;
        }
    }

    /// The image pixels whose centres lie within `margin` of the box `min`–`max`, clipped.
    fn pixels_near(&self, min: Point, max: Point, margin: f64) -> (std::ops::Range<i64>, std::ops::Range<i64>) {
        let clip = |lo: f64, hi: f64, limit: i64| {
            let first = ((lo - margin - 0.5).floor() as i64).clamp(0, limit);
            let last = ((hi + margin + 0.5).ceil() as i64 + 1).clamp(0, limit);
            first..last
        };
        (clip(min.x, max.x, self.width), clip(min.y, max.y, self.height))
    }

    /// A segment of half width `half`, its edges anti-aliased over one pixel.
    fn line(&mut self, a: Point, b: Point, half: f64, colour: Colour) {
        let min = Point::new(a.x.min(b.x), a.y.min(b.y));
        let max = Point::new(a.x.max(b.x), a.y.max(b.y));
        let (xs, ys) = self.pixels_near(min, max, half + 1.0);
        for y in ys {
            for x in xs.clone() {
                let d = Point::new(x as f64 + 0.5, y as f64 + 0.5).distance_to_segment(a, b);
                self.blend(x, y, colour, half + 0.5 - d);
            }
        }
    }

    /// A filled disc of radius `r`.
    fn disc(&mut self, c: Point, r: f64, colour: Colour) {
        let (xs, ys) = self.pixels_near(c, c, r + 1.0);
        for y in ys {
            for x in xs.clone() {
                let d = Point::new(x as f64 + 0.5, y as f64 + 0.5).distance(c);
                self.blend(x, y, colour, r + 0.5 - d);
            }
        }
    }

    /// The inside of a polygon (even-odd rule), by scanlines through pixel centres.
    fn fill(&mut self, points: &[Point], colour: Colour) {
        let top = points.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let bottom = points.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let (_, ys) = self.pixels_near(Point::new(0.0, top), Point::new(0.0, bottom), 0.0);
        let mut crossings = Vec::new();
        for y in ys {
            let yc = y as f64 + 0.5;
            crossings.clear();
            for (i, a) in points.iter().enumerate() {
                let b = points[(i + 1) % points.len()];
                if (a.y > yc) != (b.y > yc) {
                    crossings.push(a.x + (yc - a.y) / (b.y - a.y) * (b.x - a.x));
                }
            }
            crossings.sort_by(f64::total_cmp);
            for pair in crossings.chunks_exact(2) {
                let first = ((pair[0] - 0.5).ceil() as i64).max(0);
                let last = ((pair[1] - 0.5).floor() as i64).min(self.width - 1);
                for x in first..=last {
                    self.blend(x, y, colour, 1.0);
                }
            }
        }
    }

    /// An axis-aligned filled box.
    fn rectangle(&mut self, x: f64, y: f64, w: f64, h: f64, colour: Colour) {
        let (x0, y0) = (x.round() as i64, y.round() as i64);
        for yy in y0..y0 + h.round() as i64 {
            for xx in x0..x0 + w.round() as i64 {
                self.blend(xx, yy, colour, 1.0);
            }
        }
    }

    /// Text on a translucent dark box, top-left corner at `at`.
    fn label(&mut self, at: Point, text: &str, scale: u32, colour: Colour) {
        let (w, h) = font::text_size(text, scale);
        let pad = f64::from(scale);
        self.rectangle(
            at.x - pad,
            at.y - pad,
            f64::from(w) + 2.0 * pad,
            f64::from(h) + 2.0 * pad,
            Colour([0, 0, 0, 140]),
        );
        let (x0, y0) = (at.x.round() as i64, at.y.round() as i64);
        font::for_each_pixel(text, scale, |x, y| self.blend(x0 + i64::from(x), y0 + i64::from(y), colour, 1.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scale;

    fn pixel(rgba: &[u8], w: u32, x: u32, y: u32) -> [u8; 4] {
        let i = ((y * w + x) * 4) as usize;
        [rgba[i], rgba[i + 1], rgba[i + 2], rgba[i + 3]]
    }

    fn grey(w: u32, h: u32) -> Vec<u8> {
        [100u8, 100, 100, 255].repeat((w * h) as usize)
    }

    fn no_readouts() -> Options {
        Options { measurements: false, ..Options::default() }
    }

    #[test]
    fn lines_cover_their_pixels_and_nothing_far_away() {
        let (w, h) = (40, 30);
        let mut img = grey(w, h);
        let mut set = Annotations::default();
        set.add(Shape::Polyline(vec![Point::new(5.0, 10.5), Point::new(35.0, 10.5)]), Colour::RED, "");
        draw(&set, &mut img, w, h, &no_readouts());
        assert_eq!(pixel(&img, w, 20, 10), [230, 40, 40, 255], "on the line");
        assert_eq!(pixel(&img, w, 20, 14), [100, 100, 100, 255], "off the line");
        assert_eq!(pixel(&img, w, 2, 10), [100, 100, 100, 255], "beyond its end");
    }

    #[test]
    fn polygons_are_filled_translucently_inside_only() {
        let (w, h) = (40, 40);
        let mut img = grey(w, h);
        let mut set = Annotations::default();
        set.add(Shape::Rectangle { from: Point::new(10.0, 10.0), to: Point::new(30.0, 30.0) }, Colour::WHITE, "");
        draw(&set, &mut img, w, h, &no_readouts());
        let inside = pixel(&img, w, 20, 20);
        assert!(inside[0] > 100 && inside[0] < 200, "a quarter-alpha fill: {inside:?}");
        assert_eq!(pixel(&img, w, 10, 20)[0], 255, "the outline");
        assert_eq!(pixel(&img, w, 35, 20), [100, 100, 100, 255], "outside");
        assert_eq!(pixel(&img, w, 5, 5), [100, 100, 100, 255], "outside");
    }

    #[test]
    fn placement_follows_the_region_and_points_are_ringed() {
        let (w, h) = (20, 20);
        let mut img = grey(w, h);
        let mut set = Annotations::default();
        // Map pixel (30, 50) in a region starting at (10, 10) with step 2: image pixel (10, 20)
        // would be outside, (30, 30) is image (10, 10).
        set.add(Shape::Point(Point::new(30.5, 30.5)), Colour::CYAN, "");
        let options = Options { placement: Placement::region(10, 10, 2), ..no_readouts() };
        draw(&set, &mut img, w, h, &options);
        assert_eq!(pixel(&img, w, 10, 10), [40, 210, 230, 255]);
        assert_eq!(pixel(&img, w, 10, 13), [0, 0, 0, 255], "the dark ring");
        assert_eq!(pixel(&img, w, 18, 18), [100, 100, 100, 255]);
    }

    #[test]
    fn labels_readouts_and_the_scale_bar_are_drawn() {
        let (w, h) = (200, 120);
        let mut set = Annotations { scale: Some(Scale::new(0.1, "mm").unwrap()), ..Annotations::default() };
        set.add(Shape::Text { at: Point::new(10.0, 10.0), text: "I".into() }, Colour::YELLOW, "");
        let mut img = grey(w, h);
        draw(&set, &mut img, w, h, &Options::default());
        // The "I" glyph's top bar at scale 2 starts one glyph column in.
        assert_eq!(pixel(&img, w, 13, 10), [250, 210, 30, 255]);
        // The scale bar: 200/5 = 40 px = 4 mm → a 2 mm bar of 20 px, 12 px above the bottom.
        assert_eq!(pixel(&img, w, 12 + 10, h - 12 - 3), [255, 255, 255, 255]);
        assert_ne!(pixel(&img, w, 12 + 25, h - 12 - 3), [255, 255, 255, 255], "the bar ends at 20 px");
        // Without a scale there is no bar.
        let mut plain = grey(w, h);
        set.scale = None;
        draw(&set, &mut plain, w, h, &Options::default());
        assert_eq!(pixel(&plain, w, 12 + 10, h - 12 - 3), [100, 100, 100, 255]);
        // A ruler gets its length written beside its end.
        let mut ruler = Annotations::default();
        ruler.add(Shape::Polyline(vec![Point::new(10.0, 60.0), Point::new(50.0, 60.0)]), Colour::WHITE, "");
        let mut with = grey(w, h);
        let mut without = grey(w, h);
        draw(&ruler, &mut with, w, h, &Options::default());
        draw(&ruler, &mut without, w, h, &no_readouts());
        let changed = (0..h)
            .flat_map(|y| (56..120).map(move |x| (x, y)))
            .any(|(x, y)| pixel(&with, w, x, y) != pixel(&without, w, x, y));
        assert!(changed, "the readout is drawn right of the ruler's end");
    }

    #[test]
    fn shapes_outside_the_image_and_wrong_buffers_are_harmless() {
        let (w, h) = (10, 10);
        let mut img = grey(w, h);
        let mut set = Annotations::default();
        set.add(
            Shape::Polygon(vec![Point::new(-1e9, -5.0), Point::new(1e9, 3.0), Point::new(4.0, 1e12)]),
            Colour::RED,
            "",
        );
        set.add(Shape::Text { at: Point::new(-3.0, 8.0), text: "long label text".into() }, Colour::RED, "");
        draw(&set, &mut img, w, h, &Options::default());
        let mut small = vec![0u8; 7];
        draw(&set, &mut small, w, h, &Options::default());
        assert_eq!(small, vec![0u8; 7]);
    }
}
