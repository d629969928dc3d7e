//! Every mouse and key binding, in one list: the help overlay (F1 or ?) shows it, the
//! keyboard handler in `ui.rs` implements it, and a test checks docs/viewer.md lists it.

/// One binding: what to press, and what it does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Binding {
    /// The key, chord or mouse action.
    pub input: &'static str,
    /// What it does.
    pub action: &'static str,
}

const fn b(input: &'static str, action: &'static str) -> Binding {
    Binding { input, action }
}

/// Mouse bindings on the image.
pub const MOUSE: &[Binding] = &[
    b("click", "sets the light: the pointer's place in the image area is its direction (centre = overhead)"),
    b("left-drag", "moves the light"),
    b("right- or middle-drag, Shift + left-drag", "pans"),
    b("wheel, pinch", "zooms about the pointer"),
    b("double-click", "fits the map to the window"),
    b("click or drag in the navigator", "moves the view there"),
];

/// Keyboard bindings (when no text field has the focus).
pub const KEYS: &[Binding] = &[
    b("Ctrl+O", "open a file"),
    b("Ctrl+Shift+O", "open a directory (Relight)"),
    b("Ctrl+S", "save a snapshot (PNG, full resolution)"),
    b("Ctrl+Q", "quit"),
    b("+ / =", "zoom in"),
    b("-", "zoom out"),
    b("0 or F", "fit to window"),
    b("1", "actual size (1:1)"),
    b("Space", "start or stop the light's animation"),
    b("arrow keys", "nudge the light by 0.02 (Shift: 0.1)"),
    b("N", "normals view on or off"),
    b("F1 or ?", "this help"),
    b("Escape", "close the help, the file browser or the newest message"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn docs_list_every_binding() {
        let docs = include_str!("../../docs/viewer.md");
        for binding in MOUSE.iter().chain(KEYS) {
            assert!(
                docs.contains(&format!("| {} |", binding.input)),
                "docs/viewer.md does not list `{}`",
                binding.input
            );
        }
    }
}
