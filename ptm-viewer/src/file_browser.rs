//! Choosing files: what each dialog is for ([`DialogPurpose`]), and the in-app file browser
//! ([`FileBrowser`]) that the viewer falls back to when the native dialog cannot open (no XDG
//! desktop portal and no zenity on Linux, for instance: rfd then returns at once with
//! nothing), so that Open, Save snapshot, Save/Load view, Load plugin and Browse… always work.

use std::path::{Path, PathBuf};

use egui::RichText;

use crate::command::Command;

/// What a file dialog is asked for; it decides the title, the filter and the command the
/// chosen path becomes.
#[derive(Clone, Debug, PartialEq)]
pub enum DialogPurpose {
    /// A map to open.
    Open,
    /// A Relight directory to open.
    OpenDirectory,
    /// Where to save a snapshot.
    SaveSnapshot,
    /// Where to save the view state.
    SaveView,
    /// A view state to load.
    LoadView,
    /// A plugin library to load.
    LoadPlugin,
    /// The plugin directory of the preferences.
    PluginDir,
    /// A path parameter of the current effect (its name).
    ParamPath(String),
}

/// Whether a dialog opens a file, a directory, or saves (with a default file name).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DialogKind {
    /// Choose an existing file.
    Open,
    /// Choose a directory.
    Directory,
    /// Choose where to write, suggesting this name.
    Save(&'static str),
}

impl DialogPurpose {
    /// The dialog's title.
    pub fn title(&self) -> &'static str {
        match self {
            Self::Open => "Open a reflectance map",
            Self::OpenDirectory => "Open a Relight directory",
            Self::SaveSnapshot => "Save snapshot",
            Self::SaveView => "Save view state",
            Self::LoadView => "Load view state",
            Self::LoadPlugin => "Load an effect plugin",
            Self::PluginDir => "Plugin directory",
            Self::ParamPath(_) => "Choose a file",
        }
    }

    /// The file name extensions offered first; empty for any file.
    pub fn extensions(&self) -> &'static [&'static str] {
        match self {
            Self::Open => &["ptm", "rti", "hsh", "json"],
            Self::SaveSnapshot => &["png"],
            Self::SaveView | Self::LoadView => &["ron"],
            Self::LoadPlugin => &[std::env::consts::DLL_EXTENSION],
            Self::OpenDirectory | Self::PluginDir | Self::ParamPath(_) => &[],
        }
    }

    /// Open, directory or save.
    pub fn kind(&self) -> DialogKind {
        match self {
            Self::OpenDirectory | Self::PluginDir => DialogKind::Directory,
            Self::SaveSnapshot => DialogKind::Save("snapshot.png"),
            Self::SaveView => DialogKind::Save("view.ron"),
            _ => DialogKind::Open,
        }
    }

    /// What choosing `path` does.
    pub fn command(&self, path: PathBuf) -> Command {
        match self {
            Self::Open | Self::OpenDirectory => Command::Open(path),
            Self::SaveSnapshot => Command::SaveSnapshot(path),
            Self::SaveView => Command::SaveView(path),
            Self::LoadView => Command::LoadView(path),
            Self::LoadPlugin => Command::LoadPlugin(path),
            Self::PluginDir => Command::SetPluginDir(Some(path)),
            Self::ParamPath(name) => {
                Command::SetParam(name.clone(), ptm_transforms::ParamValue::Path(path.display().to_string()))
            }
        }
    }
}

/// The in-app file browser: a window listing one directory, with a path field, "Up", and
/// (for saving) a file name field.
#[derive(Clone, Debug)]
pub struct FileBrowser {
    purpose: DialogPurpose,
    dir: PathBuf,
    name: String,
    path_text: String,
    entries: Vec<(String, bool)>,
    error: Option<String>,
}

impl FileBrowser {
    /// A browser for `purpose`, starting in `dir`.
    pub fn new(purpose: DialogPurpose, dir: PathBuf) -> Self {
        let name = match purpose.kind() {
            DialogKind::Save(name) => name.to_owned(),
            _ => String::new(),
        };
        let mut browser =
            Self { purpose, dir: PathBuf::new(), name, path_text: String::new(), entries: Vec::new(), error: None };
        browser.enter(dir);
        browser
    }

    /// What the browser was opened for.
    pub fn purpose(&self) -> &DialogPurpose {
        &self.purpose
    }

    /// The directory listed.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Lists `dir` (directories first, then files matching the purpose's extensions).
    pub fn enter(&mut self, dir: PathBuf) {
        let dir = std::fs::canonicalize(&dir).unwrap_or(dir);
        match list(&dir, self.purpose.extensions(), self.purpose.kind() == DialogKind::Directory) {
            Ok(entries) => {
                self.entries = entries;
                self.path_text = dir.display().to_string();
                self.dir = dir;
                self.error = None;
            }
            Err(e) => self.error = Some(format!("{}: {e}", dir.display())),
        }
    }

    /// Draws the browser in its window. Returns the command for a chosen path, and whether
    /// the browser is still open.
    pub fn show(&mut self, ctx: &egui::Context) -> (Option<Command>, bool) {
        let mut open = true;
        let mut chosen = None;
        let mut enter = None;
        egui::Window::new(self.purpose.title())
            .id(egui::Id::unique("ptm-file-browser"))
            .open(&mut open)
            .collapsible(false)
            .default_size([520.0, 420.0])
            .show(ctx, |ui| {
                ui.label(RichText::new("The in-app file browser (no native dialog could open).").small().weak());
                ui.horizontal(|ui| {
                    if ui.button("Up").clicked()
                        && let Some(parent) = self.dir.parent()
                    {
                        enter = Some(parent.to_path_buf());
                    }
                    let field = ui.add(egui::TextEdit::singleline(&mut self.path_text).desired_width(380.0));
                    field.widget_info(|| egui::WidgetInfo::labeled(egui::Role::TextInput, true, "Directory"));
                    if field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                        enter = Some(PathBuf::from(&self.path_text));
                    }
                });
                if let Some(e) = &self.error {
                    ui.add(egui::Label::new(RichText::new(e).color(ui.visuals().error_fg_color)).wrap());
                }
                egui::ScrollArea::vertical().max_height(280.0).show(ui, |ui| {
                    for (name, is_dir) in &self.entries {
                        let text = if *is_dir { format!("📁 {name}") } else { name.clone() };
                        let item = ui.selectable_label(!*is_dir && self.name == *name, text);
                        if item.clicked() {
                            if *is_dir {
                                enter = Some(self.dir.join(name));
                            } else {
                                self.name = name.clone();
                            }
                        }
                        if item.double_clicked() && !*is_dir {
                            chosen = Some(self.dir.join(name));
                        }
                    }
                });
                ui.separator();
                ui.horizontal(|ui| {
                    let picking_dir = self.purpose.kind() == DialogKind::Directory;
                    if !picking_dir {
                        let label = ui.label("File name");
                        ui.add(egui::TextEdit::singleline(&mut self.name).desired_width(260.0)).labelled_by(label.id);
                    }
                    let action = match self.purpose.kind() {
                        DialogKind::Save(_) => "Save",
                        DialogKind::Directory => "Choose this directory",
                        DialogKind::Open => "Open",
                    };
                    if ui.button(action).clicked() {
                        chosen = if picking_dir {
                            Some(self.dir.clone())
                        } else if self.name.trim().is_empty() {
                            None
                        } else {
                            Some(self.dir.join(self.name.trim()))
                        };
                    }
                });
            });
        if let Some(dir) = enter {
            self.enter(dir);
        }
        let command = chosen.map(|path| self.purpose.command(path));
        let still_open = open && command.is_none();
        (command, still_open)
    }
}

/// The entries of `dir`: directories first, then files with one of `extensions` (any file
/// if empty; none when only directories are wanted), each sorted by name; hidden entries left out.
fn list(dir: &Path, extensions: &[&str], only_dirs: bool) -> std::io::Result<Vec<(String, bool)>> {
    let mut dirs = Vec::new();
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        let path = entry.path();
        if path.is_dir() {
            dirs.push(name);
        } else if !only_dirs
            && (extensions.is_empty()
                || path.extension().is_some_and(|e| extensions.iter().any(|x| e.eq_ignore_ascii_case(x))))
        {
            files.push(name);
        }
    }
    dirs.sort();
    files.sort();
    Ok(dirs.into_iter().map(|d| (d, true)).chain(files.into_iter().map(|f| (f, false))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_directories_first_and_filters_by_extension() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        std::fs::write(dir.path().join("b.ptm"), b"x").unwrap();
        std::fs::write(dir.path().join("a.txt"), b"x").unwrap();
        std::fs::write(dir.path().join(".hidden.ptm"), b"x").unwrap();
        let browser = FileBrowser::new(DialogPurpose::Open, dir.path().to_path_buf());
        assert_eq!(browser.entries, vec![("sub".to_owned(), true), ("b.ptm".to_owned(), false)]);
        let any = FileBrowser::new(DialogPurpose::ParamPath("image".into()), dir.path().to_path_buf());
        assert_eq!(any.entries.len(), 3);
    }

    #[test]
    fn a_missing_directory_is_an_error_not_a_panic() {
        let mut browser = FileBrowser::new(DialogPurpose::Open, std::env::temp_dir());
        browser.enter(PathBuf::from("/no/such/dir/here"));
        assert!(browser.error.as_deref().is_some_and(|e| e.contains("/no/such/dir/here")));
    }
}
