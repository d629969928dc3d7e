//! The built-in effects. Adding one is one new file here plus one line in [`builtins`].

use std::sync::Arc;

use crate::Effect;

mod directional;
pub mod shared;

/// Every built-in effect, the default (directional light) first.
pub fn builtins() -> Vec<Arc<dyn Effect>> {
    vec![Arc::new(directional::Directional::new())]
}
