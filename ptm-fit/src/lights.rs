//! Light files (`.lp`): which photograph was taken under which light.
//!
//! HP's PTMfitter reads a count line and then one `name x y z` line per photograph; the count
//! line is optional here, because many tools write the entries alone. Names are paths relative
//! to the light file (absolute paths are kept). x points right on the image, y up, z towards the
//! camera (docs/formats.md §2.1). Blank lines and lines starting with `#` are skipped.

use std::path::{Path, PathBuf};

mod detect;

pub use detect::{
    Camera, DetectOptions, DetectedLight, Detection, GreyPhoto, Highlight, Sphere, angle_between, contact_sheet,
    detect, find_spheres, light_from_highlight,
};

use crate::FitError;

/// How far from 1 a light vector's length may be before it is reported (and normalised).
pub const UNIT_TOLERANCE: f64 = 1e-3;

/// The largest light-vector component accepted. Light files hold unit vectors or, from some
/// domes, positions in millimetres; a component past a million is a corrupt line (and
/// `1e308 1e308 1e308` would overflow the length to infinity and be fitted as overhead).
pub const MAX_COMPONENT: f64 = 1e6;

/// One line of a light file.
#[derive(Clone, Debug, PartialEq)]
pub struct LightEntry {
    /// The image name as written in the file.
    pub name: String,
    /// The image path, resolved against the light file's directory.
    pub path: PathBuf,
    /// The unit light direction (normalised if the file's was not).
    pub direction: [f64; 3],
    /// The 1-based line of the light file.
    pub line: usize,
}

/// A parsed light file and what it had to say.
#[derive(Clone, Debug, PartialEq)]
pub struct LightFile {
    /// The entries in file order.
    pub entries: Vec<LightEntry>,
    /// Things worth telling the user that did not stop the parse (e.g. non-unit vectors).
    pub warnings: Vec<String>,
}

impl LightFile {
    /// Reads and parses a light file; image paths are resolved against its directory.
    pub fn read(path: &Path) -> Result<Self, FitError> {
        let file = path.display().to_string();
        let text = std::fs::read(path).map_err(|source| FitError::Io { file: file.clone(), source })?;
        let text = String::from_utf8(text).map_err(|e| FitError::LightFile {
            file: file.clone(),
            line: 1 + e.as_bytes()[..e.utf8_error().valid_up_to()].iter().filter(|&&b| b == b'\n').count(),
            problem: "not UTF-8 text".into(),
        })?;
        Self::parse(&text, &file, path.parent().unwrap_or(Path::new("")))
    }

    /// Parses light-file text; `file` is used in messages and `base` resolves relative names.
    pub fn parse(text: &str, file: &str, base: &Path) -> Result<Self, FitError> {
        let error = |line: usize, problem: String| FitError::LightFile { file: file.to_owned(), line, problem };
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
            .peekable();
        let mut declared = None;
        if let Some(&(line, first)) = lines.peek()
            && first.split_whitespace().count() == 1
        {
            let count = first
                .parse::<usize>()
                .map_err(|_| error(line, format!("expected the number of lights or 'name x y z', found '{first}'")))?;
            declared = Some((line, count));
            lines.next();
        }
        let mut entries = Vec::new();
        let mut warnings = Vec::new();
        for (line, text) in lines {
            let tokens: Vec<&str> = text.split_whitespace().collect();
            if tokens.len() < 4 {
                return Err(error(line, format!("expected 'name x y z', found '{text}'")));
            }
            // The name may contain spaces: it is everything before the last three numbers.
            let (name_tokens, numbers) = tokens.split_at(tokens.len() - 3);
            let name = name_tokens.join(" ");
            let mut direction = [0.0f64; 3];
            for ((d, token), axis) in direction.iter_mut().zip(numbers).zip(["x", "y", "z"]) {
                *d =
                    token.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                        error(line, format!("the light's {axis} component '{token}' is not a number"))
                    })?;
            }
            if let Some(v) = direction.iter().find(|v| v.abs() > MAX_COMPONENT) {
                return Err(error(
                    line,
                    format!(
                        "the light vector of {name} has a component {v:e}: not a direction (components up to {MAX_COMPONENT:e} are accepted)"
                    ),
                ));
            }
            let length = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
            if length < 1e-9 {
                return Err(error(line, format!("the light vector of {name} is zero, so it has no direction")));
            }
            if direction[2] < 0.0 {
                return Err(error(
                    line,
                    format!("the light of {name} points below the surface (z = {}); z must be ≥ 0", direction[2]),
                ));
            }
            if (length - 1.0).abs() > UNIT_TOLERANCE {
                warnings.push(format!(
                    "{file} line {line}: the light vector of {name} has length {length:.4}, not 1; it was normalised"
                ));
            }
            let direction = direction.map(|v| v / length);
            entries.push(LightEntry { path: base.join(&name), name, direction, line });
        }
        if let Some((line, count)) = declared {
            if entries.len() < count {
                return Err(error(line, format!("the count line says {count} lights, but {} follow", entries.len())));
            }
            if entries.len() > count {
                warnings.push(format!(
                    "{file} line {line}: the count line says {count} lights, but {} follow; the extra lines were ignored",
                    entries.len()
                ));
                entries.truncate(count);
            }
        }
        if entries.is_empty() {
            return Err(error(text.lines().count().max(1), "the light file lists no lights".into()));
        }
        Ok(Self { entries, warnings })
    }

    /// The text of a light file in the fitter's format: the count line, then `name x y z` per
    /// entry with 9 decimals (enough for 1e-9 of a unit vector).
    pub fn to_text(&self) -> String {
        let mut out = format!("{}\n", self.entries.len());
        for e in &self.entries {
            let [x, y, z] = e.direction;
            out += &format!("{} {x:.9} {y:.9} {z:.9}\n", e.name);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_line_is_optional() {
        let with = LightFile::parse("2\na.jpg 0 0 1\nb.jpg 0.6 0 0.8\n", "l.lp", Path::new("/d")).unwrap();
        let without = LightFile::parse("a.jpg 0 0 1\nb.jpg 0.6 0 0.8\n", "l.lp", Path::new("/d")).unwrap();
        let strip =
            |f: &LightFile| f.entries.iter().map(|e| (e.name.clone(), e.path.clone(), e.direction)).collect::<Vec<_>>();
        assert_eq!(strip(&with), strip(&without));
        assert_eq!(with.entries[1].path, Path::new("/d/b.jpg"));
        assert_eq!(with.entries[1].line, 3);
        assert!(with.warnings.is_empty());
    }

    #[test]
    fn non_unit_vectors_are_normalised_with_a_warning() {
        let f = LightFile::parse("a.png 0 0 2\n", "l.lp", Path::new("")).unwrap();
        assert_eq!(f.entries[0].direction, [0.0, 0.0, 1.0]);
        assert!(f.warnings[0].contains("length 2.0000"), "{:?}", f.warnings);
    }

    #[test]
    fn errors_name_the_line() {
        let e = LightFile::parse("3\na.png 0 0 1\n\nb.png 0 x 1\n", "l.lp", Path::new("")).unwrap_err();
        assert_eq!(e.to_string(), "l.lp line 4: the light's y component 'x' is not a number");
        let e = LightFile::parse("3\na.png 0 0 1\n", "l.lp", Path::new("")).unwrap_err();
        assert!(e.to_string().starts_with("l.lp line 1: the count line says 3"), "{e}");
        let e = LightFile::parse("a.png 0 0.2 -1\n", "l.lp", Path::new("")).unwrap_err();
        assert!(e.to_string().contains("below the surface"), "{e}");
        let e = LightFile::parse("a.png 0 0\n", "l.lp", Path::new("")).unwrap_err();
        assert!(e.to_string().starts_with("l.lp line 1: expected 'name x y z'"), "{e}");
    }

    #[test]
    fn absurd_components_are_refused_with_the_line() {
        let e = LightFile::parse("a.png 0 0 1\nb.png 1e308 1e308 1e308\n", "l.lp", Path::new("")).unwrap_err();
        assert!(e.to_string().starts_with("l.lp line 2: the light vector of b.png has a component 1e308"), "{e}");
        // Millimetre positions of a dome are still accepted (and normalised).
        let f = LightFile::parse("a.png 300 0 400\n", "l.lp", Path::new("")).unwrap();
        assert_eq!(f.entries[0].direction, [0.6, 0.0, 0.8]);
    }

    #[test]
    fn text_reads_back() {
        let f = LightFile::parse("my photo.jpg 0.6 0 0.8\nb.jpg 0 0 1\n", "l.lp", Path::new("")).unwrap();
        let again = LightFile::parse(&f.to_text(), "l.lp", Path::new("")).unwrap();
        assert_eq!(
            f.entries.iter().map(|e| (&e.name, e.direction)).collect::<Vec<_>>(),
            again.entries.iter().map(|e| (&e.name, e.direction)).collect::<Vec<_>>()
        );
    }

    #[test]
    fn names_with_spaces_are_kept() {
        let f = LightFile::parse("my photo 1.tif 0 0 1\n", "l.lp", Path::new("")).unwrap();
        assert_eq!(f.entries[0].name, "my photo 1.tif");
    }
}
