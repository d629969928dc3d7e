//! The effect registry: the one place that knows which effects exist.

use std::sync::Arc;

use crate::{Effect, EffectError};

/// The effects available to a program: the built-ins, then any added (plugins). As ptm-io's
/// `Registry`: [`Default`] holds the built-ins, [`EffectRegistry::empty`] nothing.
#[derive(Clone)]
pub struct EffectRegistry {
    effects: Vec<Arc<dyn Effect>>,
}

impl std::fmt::Debug for EffectRegistry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.effects.iter().map(|e| &e.info().name)).finish()
    }
}

impl Default for EffectRegistry {
    fn default() -> Self {
        Self::with_builtins()
    }
}

impl EffectRegistry {
    /// A registry with no effects.
    pub fn empty() -> Self {
        Self { effects: Vec::new() }
    }

    /// A registry holding every built-in effect, the default first.
    pub fn with_builtins() -> Self {
        let mut r = Self::empty();
        for e in crate::effects::builtins() {
            r.register(e).expect("built-in effect names are unique");
        }
        r
    }

    /// Adds an effect; its name must be new.
    pub fn register(&mut self, effect: Arc<dyn Effect>) -> Result<(), EffectError> {
        let name = &effect.info().name;
        if self.get(name).is_some() {
            return Err(EffectError::DuplicateEffect(name.clone()));
        }
        self.effects.push(effect);
        Ok(())
    }

    /// The effect named `name`.
    pub fn get(&self, name: &str) -> Option<&Arc<dyn Effect>> {
        self.effects.iter().find(|e| e.info().name == name)
    }

    /// The effect named `name`, or an error listing the names that exist.
    pub fn lookup(&self, name: &str) -> Result<&Arc<dyn Effect>, EffectError> {
        self.get(name).ok_or_else(|| EffectError::UnknownEffect { name: name.to_owned(), known: self.names() })
    }

    /// All effects in registration order.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<dyn Effect>> {
        self.effects.iter()
    }

    /// All effect names in registration order.
    pub fn names(&self) -> Vec<String> {
        self.effects.iter().map(|e| e.info().name.clone()).collect()
    }

    /// The default effect (the first registered: directional light).
    pub fn default_effect(&self) -> Option<&Arc<dyn Effect>> {
        self.effects.first()
    }
}
