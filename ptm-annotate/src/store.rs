//! The annotations file beside the image: RON, written through `ptm_io::atomic` (a temporary
//! file renamed into place), so that a crash or a full disk never leaves half a file where the
//! old one was.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::Annotations;

/// Why annotations could not be read, written or set.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AnnotationError {
    /// The file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The system's error.
        source: std::io::Error,
    },
    /// The file is not a valid annotations file.
    #[error("{file}:{line}:{column}: {problem}")]
    Parse {
        /// The file.
        file: String,
        /// The line of the problem (1-based).
        line: usize,
        /// The column of the problem (1-based).
        column: usize,
        /// What is wrong.
        problem: String,
    },
    /// The annotations could not be turned into text.
    #[error("{file}: cannot write the annotations: {problem}")]
    Write {
        /// The file.
        file: String,
        /// What went wrong.
        problem: String,
    },
    /// A scale that cannot be used.
    #[error("cannot set the scale: {0}")]
    BadScale(String),
}

/// Where an image's annotations live: `IMAGE.annotations.ron` beside it (as the viewer keeps
/// `IMAGE.bookmarks.ron`).
pub fn annotations_path(image: &Path) -> PathBuf {
    beside(image, ".annotations.ron")
}

/// `IMAGE` + `suffix`: a file that belongs to the image, in its directory.
pub(crate) fn beside(image: &Path, suffix: &str) -> PathBuf {
    let mut name = image.as_os_str().to_owned();
    name.push(suffix);
    PathBuf::from(name)
}

impl Annotations {
    /// The set as RON text.
    pub fn to_ron(&self) -> Result<String, AnnotationError> {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .map_err(|e| AnnotationError::Write { file: String::new(), problem: e.to_string() })
    }

    /// A set from RON text; `file` names it in errors. Shapes that cannot be drawn are
    /// dropped and duplicate ids renumbered ([`Annotations::sanitise`]).
    pub fn from_ron(text: &str, file: &str) -> Result<Self, AnnotationError> {
        let mut set: Annotations = ron::from_str(text).map_err(|e| AnnotationError::Parse {
            file: file.to_owned(),
            line: e.span.start.line,
            column: e.span.start.col,
            problem: e.code.to_string(),
        })?;
        if let Some(scale) = &set.scale
            && crate::Scale::new(scale.units_per_pixel, &scale.unit).is_err()
        {
            set.scale = None;
        }
        set.sanitise();
        Ok(set)
    }

    /// Reads a set from a RON file.
    pub fn load(path: &Path) -> Result<Self, AnnotationError> {
        let file = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| AnnotationError::Io { file: file.clone(), source })?;
        Self::from_ron(&text, &file)
    }

    /// Writes the set to `path` as RON: into a temporary file in the same directory, flushed
    /// to disk, then renamed over the old file. On failure the old file is left as it was.
    pub fn save(&self, path: &Path) -> Result<(), AnnotationError> {
        let file = path.display().to_string();
        let text = self.to_ron().map_err(|e| match e {
            AnnotationError::Write { problem, .. } => AnnotationError::Write { file: file.clone(), problem },
            other => other,
        })?;
        write_file(path, text.as_bytes())
    }
}

/// Writes `bytes` to `path` atomically ([`ptm_io::atomic::write_atomically`]); an error names
/// the file.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), AnnotationError> {
    use std::io::Write;
    ptm_io::atomic::write_atomically(path, |out| out.write_all(bytes))
        .map_err(|source| AnnotationError::Io { file: path.display().to_string(), source })
}

#[cfg(test)]
mod tests {
    use ptm_core::Light;
    use ptm_transforms::{ParamValue, Params};

    use super::*;
    use crate::{Colour, MadeUnder, Point, Scale, Shape};

    fn sample() -> Annotations {
        let mut set = Annotations { scale: Some(Scale::new(0.02, "mm").unwrap()), ..Annotations::default() };
        let mut params = Params::default();
        params.set("gain", ParamValue::Float(2.5));
        let under = MadeUnder { light: Light::new(0.5, -0.25), effect: "detail-enhancement".into(), params };
        set.add_made_under(
            Shape::Polygon(vec![Point::new(1.5, 2.0), Point::new(40.0, 2.25), Point::new(20.0, 30.0)]),
            Colour::YELLOW,
            "wedge, left half",
            Some(under),
        );
        set.add(Shape::Text { at: Point::new(5.0, 5.0), text: "Obverse, line 3".into() }, Colour::WHITE, "");
        set.add(Shape::Rectangle { from: Point::new(0.0, 0.0), to: Point::new(8.0, 9.0) }, Colour::CYAN, "");
        set.add(Shape::Polyline(vec![Point::new(0.0, 0.0), Point::new(3.0, 4.0)]), Colour::RED, "ruler");
        set.add(Shape::Point(Point::new(7.25, 8.5)), Colour::BLACK, "pin");
        set
    }

    #[test]
    fn ron_files_round_trip_every_shape_and_the_view() {
        let dir = tempfile::tempdir().unwrap();
        let image = dir.path().join("tablet.ptm");
        let path = annotations_path(&image);
        assert!(path.to_string_lossy().ends_with("tablet.ptm.annotations.ron"));
        let set = sample();
        set.save(&path).unwrap();
        assert_eq!(Annotations::load(&path).unwrap(), set);
        // Saving again replaces the file and leaves no temporary file behind.
        let mut changed = set.clone();
        changed.items.pop();
        changed.save(&path).unwrap();
        assert_eq!(Annotations::load(&path).unwrap(), changed);
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn bad_files_are_clean_errors_that_name_the_place() {
        let err = Annotations::from_ron("(version: 1, items: [(id: 1, shape: Circle((x: 1.0, y: 2.0)))])", "a.ron")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("a.ron:1:"), "{err}");
        assert!(err.contains("Circle"), "{err}");
        let missing = Annotations::load(Path::new("/nonexistent/x.annotations.ron")).unwrap_err().to_string();
        assert!(missing.contains("/nonexistent/x.annotations.ron"), "{missing}");
    }

    #[test]
    fn a_failed_save_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.annotations.ron");
        sample().save(&path).unwrap();
        let before = std::fs::read(&path).unwrap();
        // A directory where the file should go: the rename fails, nothing changes.
        let blocked = dir.path().join("blocked");
        std::fs::create_dir(&blocked).unwrap();
        std::fs::write(blocked.join("inner"), b"x").unwrap();
        assert!(Annotations::default().save(&blocked).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), before);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no temporary file left");
    }

    #[test]
    fn a_file_with_a_bad_scale_or_bad_shapes_still_loads_what_is_good() {
        let text = "(version: 1, scale: Some((units_per_pixel: -1.0, unit: \"mm\")), items: [\
            (id: 1, shape: Point((x: 1.0, y: 2.0)), colour: ((255, 0, 0, 255))),\
            (id: 1, shape: Polyline([(x: 1.0, y: 2.0)]), colour: ((255, 0, 0, 255)))])";
        let set = Annotations::from_ron(text, "x").unwrap();
        assert_eq!(set.scale, None);
        assert_eq!(set.items.len(), 1);
    }
}
