//! Real units: a scale set from a segment of known length, and measurements in it.

use serde::{Deserialize, Serialize};

use crate::{AnnotationError, Point, Shape};

/// How many real units one map pixel spans (the same along both axes: RTI cameras look
/// straight down on the surface).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scale {
    /// Units per pixel, > 0.
    pub units_per_pixel: f64,
    /// The unit's name, e.g. "mm".
    pub unit: String,
}

impl Scale {
    /// A scale of `units_per_pixel` `unit`s per pixel.
    pub fn new(units_per_pixel: f64, unit: &str) -> Result<Self, AnnotationError> {
        if !(units_per_pixel.is_finite() && units_per_pixel > 0.0) {
            return Err(AnnotationError::BadScale(format!(
                "{units_per_pixel} units per pixel is not a positive number"
            )));
        }
        let unit = unit.trim();
        if unit.is_empty() {
            return Err(AnnotationError::BadScale("the unit has no name".into()));
        }
        Ok(Self { units_per_pixel, unit: unit.to_owned() })
    }

    /// The scale at which the segment `a`–`b` is `length` units long (the user marks a ruler
    /// or a known feature and types its length).
    pub fn from_segment(a: Point, b: Point, length: f64, unit: &str) -> Result<Self, AnnotationError> {
        let pixels = a.distance(b);
        if !(pixels.is_finite() && pixels >= 1.0) {
            return Err(AnnotationError::BadScale(format!(
                "the marked segment is {pixels:.2} pixels long; mark at least one pixel"
            )));
        }
        if !(length.is_finite() && length > 0.0) {
            return Err(AnnotationError::BadScale(format!("a length of {length} is not a positive number")));
        }
        Self::new(length / pixels, unit)
    }

    /// `pixels` in units.
    pub fn length(&self, pixels: f64) -> f64 {
        pixels * self.units_per_pixel
    }

    /// `square_pixels` in square units.
    pub fn area(&self, square_pixels: f64) -> f64 {
        square_pixels * self.units_per_pixel * self.units_per_pixel
    }

    /// A round length for a scale bar about `target_pixels` long: 1, 2 or 5 times a power
    /// of ten units, with its length in pixels.
    pub fn bar(&self, target_pixels: f64) -> (f64, f64) {
        let target = self.length(target_pixels.max(1.0));
        let power = 10f64.powf(target.log10().floor());
        let units = [5.0, 2.0, 1.0].into_iter().map(|m| m * power).find(|&u| u <= target).unwrap_or(power);
        (units, units / self.units_per_pixel)
    }
}

/// Length and area of one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// Length (perimeter of closed shapes) in pixels.
    pub length_pixels: f64,
    /// Area in square pixels (closed shapes only).
    pub area_pixels: Option<f64>,
    /// Length in units, with a scale.
    pub length_units: Option<f64>,
    /// Area in square units, with a scale, for closed shapes.
    pub area_units: Option<f64>,
    /// The unit's name, with a scale.
    pub unit: Option<String>,
}

impl Measurement {
    /// Measures `shape`, in units too when `scale` is given.
    pub fn of(shape: &Shape, scale: Option<&Scale>) -> Self {
        let length_pixels = shape.length();
        let area_pixels = shape.area();
        Self {
            length_pixels,
            area_pixels,
            length_units: scale.map(|s| s.length(length_pixels)),
            area_units: scale.and_then(|s| area_pixels.map(|a| s.area(a))),
            unit: scale.map(|s| s.unit.clone()),
        }
    }

    /// One line for a readout: "123.4 px = 6.17 mm", with the area when there is one.
    pub fn describe(&self) -> String {
        let mut text = format!("{:.1} px", self.length_pixels);
        if let (Some(l), Some(u)) = (self.length_units, &self.unit) {
            text += &format!(" = {} {u}", format_number(l));
        }
        if let Some(a) = self.area_pixels {
            text += &format!(", area {a:.0} px²");
            if let (Some(au), Some(u)) = (self.area_units, &self.unit) {
                text += &format!(" = {} {u}²", format_number(au));
            }
        }
        text
    }

    /// The one figure a label beside the shape shows: the area of a closed shape, else the
    /// length, in units when there is a scale ("6 mm²", "123.4 px").
    pub fn short(&self) -> String {
        match (self.area_pixels, self.area_units, &self.unit) {
            (Some(_), Some(area), Some(unit)) => format!("{} {unit}²", format_number(area)),
            (Some(area), _, _) => format!("{area:.0} px²"),
            (None, _, _) => match (self.length_units, &self.unit) {
                (Some(l), Some(unit)) => format!("{} {unit}", format_number(l)),
                _ => format!("{:.1} px", self.length_pixels),
            },
        }
    }
}

/// A value with four significant digits and no trailing zeros, as readouts show lengths.
pub fn format_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    let text = format!("{v:.digits$}");
    if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_owned() } else { text }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marked_segment_sets_the_scale() {
        let s = Scale::from_segment(Point::new(10.0, 10.0), Point::new(13.0, 14.0), 2.5, " mm ").unwrap();
        assert_eq!(s.units_per_pixel, 0.5);
        assert_eq!(s.unit, "mm");
        assert_eq!(s.length(8.0), 4.0);
        assert_eq!(s.area(8.0), 2.0);
        assert!(Scale::from_segment(Point::new(0.0, 0.0), Point::new(0.2, 0.0), 1.0, "mm").is_err());
        assert!(Scale::from_segment(Point::new(0.0, 0.0), Point::new(9.0, 0.0), -1.0, "mm").is_err());
        assert!(Scale::from_segment(Point::new(0.0, 0.0), Point::new(9.0, 0.0), 1.0, "").is_err());
        assert!(Scale::new(f64::NAN, "mm").is_err());
    }

    #[test]
    fn measurements_convert_lengths_and_areas() {
        let scale = Scale::new(0.1, "mm").unwrap();
        let rect = Shape::Rectangle { from: Point::new(0.0, 0.0), to: Point::new(30.0, 20.0) };
        let m = Measurement::of(&rect, Some(&scale));
        assert_eq!(m.length_pixels, 100.0);
        assert!((m.length_units.unwrap() - 10.0).abs() < 1e-12);
        assert!((m.area_units.unwrap() - 6.0).abs() < 1e-12);
        assert_eq!(m.describe(), "100.0 px = 10 mm, area 600 px² = 6 mm²");
        let bare = Measurement::of(&rect, None);
        assert_eq!(bare.length_units, None);
        assert_eq!(bare.describe(), "100.0 px, area 600 px²");
        assert_eq!(m.short(), "6 mm²");
        assert_eq!(bare.short(), "600 px²");
        let line = Shape::Polyline(vec![Point::new(0.0, 0.0), Point::new(0.0, 12.5)]);
        assert_eq!(Measurement::of(&line, Some(&scale)).short(), "1.25 mm");
        assert_eq!(Measurement::of(&line, None).short(), "12.5 px");
    }

    #[test]
    fn scale_bars_have_round_lengths() {
        let scale = Scale::new(0.037, "mm").unwrap();
        let (units, pixels) = scale.bar(200.0);
        // 200 px = 7.4 mm: the bar is 5 mm, 135.1 px.
        assert_eq!(units, 5.0);
        assert!((pixels - 5.0 / 0.037).abs() < 1e-9);
        assert_eq!(Scale::new(1.0, "cm").unwrap().bar(150.0).0, 100.0);
        assert_eq!(format_number(0.012346), "0.01235");
        assert_eq!(format_number(1234.6), "1235");
    }
}
