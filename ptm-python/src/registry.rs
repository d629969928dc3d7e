//! The effects the module knows: one registry for the process, holding the built-ins, the
//! plugins loaded with `ptm.load_plugin` and the effects written in Python (`@ptm.effect`), so
//! that each is looked up and rendered alike.

use std::collections::BTreeSet;
use std::sync::{Arc, LazyLock, PoisonError, RwLock};

use ptm_transforms::{Effect, EffectError, EffectRegistry};

struct Effects {
    registry: EffectRegistry,
    /// Names of the effects written in Python: these may be defined again (a notebook cell run
    /// twice), the others never.
    python: BTreeSet<String>,
}

static EFFECTS: LazyLock<RwLock<Effects>> =
    LazyLock::new(|| RwLock::new(Effects { registry: EffectRegistry::with_builtins(), python: BTreeSet::new() }));

/// A copy of the registry (cheap: the effects are shared).
pub fn registry() -> EffectRegistry {
    EFFECTS.read().unwrap_or_else(PoisonError::into_inner).registry.clone()
}

/// The effect named `name`.
pub fn lookup(name: &str) -> Result<Arc<dyn Effect>, EffectError> {
    EFFECTS.read().unwrap_or_else(PoisonError::into_inner).registry.lookup(name).cloned()
}

/// Runs `f` on the registry for a change (plugins are registered through this).
pub fn with_registry<T>(f: impl FnOnce(&mut EffectRegistry) -> T) -> T {
    f(&mut EFFECTS.write().unwrap_or_else(PoisonError::into_inner).registry)
}

/// Registers an effect written in Python; an earlier Python effect of the same name is
/// replaced, a built-in or plugin effect of that name is an error.
pub fn register_python(effect: Arc<dyn Effect>) -> Result<(), EffectError> {
    let mut effects = EFFECTS.write().unwrap_or_else(PoisonError::into_inner);
    let name = effect.info().name.clone();
    if effects.python.contains(&name) {
        let mut fresh = EffectRegistry::empty();
        for e in effects.registry.iter().filter(|e| e.info().name != name) {
            fresh.register(Arc::clone(e))?;
        }
        effects.registry = fresh;
    }
    effects.registry.register(effect)?;
    effects.python.insert(name);
    Ok(())
}

/// The effects written in Python, in registration order (for hosts that embed Python).
pub fn python_effects() -> Vec<Arc<dyn Effect>> {
    let effects = EFFECTS.read().unwrap_or_else(PoisonError::into_inner);
    effects.registry.iter().filter(|e| effects.python.contains(&e.info().name)).cloned().collect()
}
