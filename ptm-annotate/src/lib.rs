//! # ptm-annotate: annotations and measurement on reflectance maps
//!
//! The model of what a user marks on an image, kept apart from any GUI so that the viewer, the
//! command line and scripts share it:
//!
//! - [`Annotations`]: the set of one image, with its [`Scale`], saved as RON beside the image
//!   ([`Annotations::save`], [`Annotations::load`], [`annotations_path`]); each
//!   [`Annotation`] has a [`Shape`] (point, polyline, polygon, rectangle, text label) in map
//!   pixel coordinates ([`Point`]), a [`Colour`], a note, and the [`MadeUnder`] view (light,
//!   effect and parameters) it was made under.
//! - Measurement: [`Shape::length`], [`Shape::area`], and a [`Scale`] (real units per pixel,
//!   set from a segment of known length) that turns them into [`Measurement`]s.
//! - [`geojson::export`]: the annotations as GeoJSON-like JSON in pixel coordinates
//!   ([`geojson::save`] writes it beside the image).
//! - [`raster::draw`]: the annotations and a scale bar drawn into an RGBA8 image, as
//!   `ptm render --annotations` and the viewer's snapshots do, with a small built-in bitmap
//!   font for labels ([`font`]).
//!
//! ```
//! use ptm_annotate::{Annotations, Colour, Point, Scale, Shape};
//!
//! let mut set = Annotations::default();
//! set.scale = Some(Scale::from_segment(Point::new(0.0, 0.0), Point::new(200.0, 0.0), 10.0, "mm")?);
//! let id = set.add(Shape::Polyline(vec![Point::new(10.0, 10.0), Point::new(10.0, 50.0)]), Colour::RED, "crack");
//! let m = set.measure(id).unwrap();
//! assert_eq!(m.length_pixels, 40.0);
//! assert_eq!(m.length_units, Some(2.0));
//! let mut rgba = vec![0u8; 64 * 64 * 4];
//! ptm_annotate::raster::draw(&set, &mut rgba, 64, 64, &ptm_annotate::raster::Options::default());
//! # Ok::<(), ptm_annotate::AnnotationError>(())
//! ```

pub mod font;
pub mod geojson;
mod measure;
mod model;
pub mod raster;
mod store;

pub use measure::{Measurement, Scale, format_number};
pub use model::{Annotation, Annotations, Colour, MadeUnder, Point, Shape};
pub use store::{AnnotationError, annotations_path};
