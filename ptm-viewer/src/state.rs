//! What the viewer saves: the view state (file, effect, parameters, light, zoom) as RON, named
//! bookmarks in a RON file beside the image (as RTIViewer keeps XMP bookmarks), and the
//! preferences (recent files, plugin directory, the last session).
//!
//! This module turns them into text and back; reading and writing files is the platform's job.

use ptm_core::Light;
use ptm_transforms::Params;
use serde::{Deserialize, Serialize};

use crate::render::DisplayMode;
use crate::view::ViewTransform;

/// How many files the recent list keeps.
pub const RECENT_FILES: usize = 10;

/// Everything needed to show the same view again.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ViewState {
    /// The map's path; `None` for the built-in sample (and inside bookmarks, which belong to
    /// their image).
    #[serde(default)]
    pub file: Option<String>,
    /// The effect's name.
    pub effect: String,
    /// The effect's parameters.
    #[serde(default)]
    pub params: Params,
    /// The light.
    #[serde(default)]
    pub light: Light,
    /// Zoom and pan.
    #[serde(default)]
    pub view: ViewTransform,
    /// Relit or normals.
    #[serde(default)]
    pub mode: DisplayMode,
}

/// A named view of one image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bookmark {
    /// What the user called it.
    pub name: String,
    /// The view (its `file` is `None`).
    pub state: ViewState,
}

/// The bookmarks file beside an image.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Bookmarks {
    /// In the order they were added.
    pub bookmarks: Vec<Bookmark>,
}

impl Bookmarks {
    /// Adds `bookmark`, replacing one of the same name.
    pub fn put(&mut self, bookmark: Bookmark) {
        match self.bookmarks.iter_mut().find(|b| b.name == bookmark.name) {
            Some(existing) => *existing = bookmark,
            None => self.bookmarks.push(bookmark),
        }
    }

    /// Removes the bookmark named `name`.
    pub fn remove(&mut self, name: &str) {
        self.bookmarks.retain(|b| b.name != name);
    }
}

/// The preferences kept between runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preferences {
    /// Recently opened files, newest first.
    #[serde(default)]
    pub recent: Vec<String>,
    /// A directory whose plugins are loaded at start.
    #[serde(default)]
    pub plugin_dir: Option<String>,
    /// Whether the last session (file, effect, parameters, light, view) is restored at start.
    #[serde(default = "yes")]
    pub restore_session: bool,
    /// The last session, written while the viewer runs.
    #[serde(default)]
    pub session: Option<ViewState>,
}

impl Default for Preferences {
    fn default() -> Self {
        Self { recent: Vec::new(), plugin_dir: None, restore_session: true, session: None }
    }
}

fn yes() -> bool {
    true
}

impl Preferences {
    /// Puts `file` first in the recent list.
    pub fn remember(&mut self, file: &str) {
        self.recent.retain(|f| f != file);
        self.recent.insert(0, file.to_owned());
        self.recent.truncate(RECENT_FILES);
    }
}

/// A state file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// The file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The text is not valid RON for this kind of file.
    #[error("{file}: line {line}, column {column}: {problem}")]
    Parse {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        problem: String,
    },
    /// The value could not be written as RON.
    #[error("{file}: {problem}")]
    Write {
        /// The file.
        file: String,
        /// What is wrong.
        problem: String,
    },
}

/// Writes a state value as pretty RON.
pub fn to_ron<T: Serialize>(value: &T, file: &str) -> Result<String, StateError> {
    ron::ser::to_string_pretty(value, ron::ser::PrettyConfig::default())
        .map_err(|e| StateError::Write { file: file.to_owned(), problem: e.to_string() })
}

/// Reads a state value from RON text; `file` names it in errors.
pub fn from_ron<T: for<'de> Deserialize<'de>>(text: &str, file: &str) -> Result<T, StateError> {
    ron::from_str(text).map_err(|e| StateError::Parse {
        file: file.to_owned(),
        line: e.span.start.line,
        column: e.span.start.col,
        problem: e.code.to_string(),
    })
}

/// Where an image's bookmarks live: `IMAGE.bookmarks.ron` beside it.
pub fn bookmarks_path(image: &str) -> String {
    format!("{image}.bookmarks.ron")
}

#[cfg(test)]
mod tests {
    use ptm_transforms::ParamValue;

    use super::*;

    #[test]
    fn view_state_round_trips_through_ron() {
        let mut params = Params::default();
        params.set("ambient", ParamValue::Float(0.25));
        let state = ViewState {
            file: Some("a/b.ptm".into()),
            effect: "directional".into(),
            params,
            light: Light::new(0.3, -0.4),
            view: ViewTransform { zoom: 2.5, centre: [10.0, 20.0], fit: false },
            mode: DisplayMode::Normals,
        };
        let text = to_ron(&state, "v.ron").unwrap();
        assert_eq!(from_ron::<ViewState>(&text, "v.ron").unwrap(), state);
    }

    #[test]
    fn old_preferences_without_a_session_still_read_and_restore_by_default() {
        let prefs: Preferences = from_ron("(recent: [\"a.ptm\"])", "p.ron").unwrap();
        assert!(prefs.restore_session);
        assert_eq!(prefs.session, None);
        assert_eq!(prefs.recent, vec!["a.ptm".to_owned()]);
    }

    #[test]
    fn a_bad_file_names_file_and_line() {
        let err = from_ron::<ViewState>("(\n effect: 3,\n)", "bad.ron").unwrap_err().to_string();
        assert!(err.starts_with("bad.ron: line 2"), "{err}");
    }

    #[test]
    fn recent_files_are_unique_newest_first_and_bounded() {
        let mut p = Preferences::default();
        for i in 0..15 {
            p.remember(&format!("f{i}"));
        }
        p.remember("f10");
        assert_eq!(p.recent.len(), RECENT_FILES);
        assert_eq!(p.recent[0], "f10");
        assert_eq!(p.recent.iter().filter(|f| *f == "f10").count(), 1);
    }

    #[test]
    fn bookmarks_replace_by_name() {
        let mut b = Bookmarks::default();
        let mark = |name: &str, lu| Bookmark {
            name: name.into(),
            state: ViewState { light: Light::new(lu, 0.0), ..ViewState::default() },
        };
        b.put(mark("rim", 0.1));
        b.put(mark("crack", 0.2));
        b.put(mark("rim", 0.9));
        assert_eq!(b.bookmarks.len(), 2);
        assert_eq!(b.bookmarks[0].state.light.lu(), 0.9);
        b.remove("rim");
        assert_eq!(b.bookmarks[0].name, "crack");
    }
}
