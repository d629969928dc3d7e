//! [`ViewerState`]: what the viewer shows (the map, the effect registry, the effect and each
//! effect's own parameters, the light, the display mode, the view, the bookmarks), with methods
//! that keep it consistent: the effect always supports the map, the parameters shown are the
//! current effect's, every effect keeps its own values, and the light stays on the unit disc.
//!
//! It has no services (threads, textures, files): [`crate::ViewerApp`] owns it and the
//! services, and changes it only through [`crate::Command`]s.

use std::collections::BTreeMap;
use std::sync::Arc;

use ptm_core::{Light, ReflectanceMap};
use ptm_transforms::{Effect, EffectRegistry, ParamValue, Params};

use crate::render::DisplayMode;
use crate::state::{Bookmarks, ViewState};
use crate::view::ViewTransform;

/// The map on show.
#[derive(Clone)]
pub struct Document {
    /// The map.
    pub map: Arc<ReflectanceMap>,
    /// The file it came from; `None` for the sample or a map from memory.
    pub path: Option<String>,
    /// The reader that read it, or "sample".
    pub reader: String,
}

/// What the viewer shows (see the module documentation).
pub struct ViewerState {
    registry: EffectRegistry,
    doc: Document,
    effect: Arc<dyn Effect>,
    /// Per effect name, the values the user gave it (complete: every parameter of that effect).
    params: BTreeMap<String, Params>,
    light: Light,
    mode: DisplayMode,
    /// Zoom and pan; changed freely by the image area.
    pub view: ViewTransform,
    /// The bookmarks of the map on show.
    pub bookmarks: Bookmarks,
}

impl ViewerState {
    /// `doc` shown with the registry's default effect at its defaults.
    pub fn new(registry: EffectRegistry, doc: Document) -> Self {
        let effect = registry.default_effect().expect("there is at least one built-in effect").clone();
        Self {
            registry,
            doc,
            effect,
            params: BTreeMap::new(),
            light: Light::from_angles(2.4, 0.6),
            mode: DisplayMode::Relit,
            view: ViewTransform::default(),
            bookmarks: Bookmarks::default(),
        }
    }

    /// The effects on offer.
    pub fn registry(&self) -> &EffectRegistry {
        &self.registry
    }

    /// Adds an effect to the registry.
    pub fn register(&mut self, effect: Arc<dyn Effect>) -> Result<(), String> {
        self.registry.register(effect).map_err(|e| e.to_string())
    }

    /// Replaces effects of the same names (a plugin's new build), keeping each one's
    /// parameter values that still exist with the same kind; the current effect is swapped in
    /// place. Returns the names replaced.
    pub fn replace_effects(&mut self, effects: Vec<Arc<dyn Effect>>) -> Vec<String> {
        let mut fresh = EffectRegistry::new();
        let mut replaced = Vec::new();
        for old in self.registry.iter() {
            let name = &old.info().name;
            let new = effects.iter().find(|e| &e.info().name == name);
            if new.is_some() {
                replaced.push(name.clone());
            }
            // Names come from a registry, so they are unique.
            let _ = fresh.register(new.unwrap_or(old).clone());
        }
        for effect in &effects {
            if fresh.get(&effect.info().name).is_none() {
                let _ = fresh.register(effect.clone());
            }
        }
        self.registry = fresh;
        for name in &replaced {
            if let Some(effect) = self.registry.get(name).cloned()
                && let Some(old) = self.params.remove(name)
            {
                self.params.insert(name.clone(), carried_over(&*effect, &old));
            }
        }
        if let Some(current) = self.registry.get(&self.effect.info().name).cloned() {
            self.effect = current;
        }
        replaced
    }

    /// The map on show and where it came from.
    pub fn doc(&self) -> &Document {
        &self.doc
    }

    /// The map on show.
    pub fn map(&self) -> &Arc<ReflectanceMap> {
        &self.doc.map
    }

    /// Shows another map with its bookmarks; the view fits it. If the current effect cannot
    /// show it, the default effect takes over and the reason is returned.
    pub fn show_map(&mut self, doc: Document, bookmarks: Bookmarks) -> Option<String> {
        self.doc = doc;
        self.bookmarks = bookmarks;
        self.view = ViewTransform::default();
        let map = &self.doc.map;
        if let Err(e) = self.effect.supports(map.basis(), map.layout()) {
            let fallback = self.registry.default_effect().map(|e| e.info().name.clone()).unwrap_or_default();
            let message = format!("{}: {e}; showing {fallback} instead", self.effect.info().label);
            let _ = self.set_effect(&fallback);
            return Some(message);
        }
        None
    }

    /// The current effect.
    pub fn effect(&self) -> &Arc<dyn Effect> {
        &self.effect
    }

    /// The effect to render for the display mode: the current one, or the registry's
    /// `normals` effect in the Normals view.
    pub fn shown_effect(&self) -> Arc<dyn Effect> {
        match self.mode {
            DisplayMode::Normals => self.registry.get("normals").cloned().unwrap_or_else(|| self.effect.clone()),
            DisplayMode::Relit => self.effect.clone(),
        }
    }

    /// The current effect's parameters, complete (its defaults where the user set nothing).
    pub fn params(&self) -> Params {
        self.params_of(&*self.effect)
    }

    /// The parameters the render of [`ViewerState::shown_effect`] takes.
    pub fn shown_params(&self) -> Params {
        self.params_of(&*self.shown_effect())
    }

    fn params_of(&self, effect: &dyn Effect) -> Params {
        let info = effect.info();
        self.params.get(&info.name).cloned().unwrap_or_else(|| Params::defaults(&info.params))
    }

    /// Chooses the effect named `name`. Its parameters are the values it had when last shown,
    /// else its own defaults: an effect looks the same whatever was shown before it.
    pub fn set_effect(&mut self, name: &str) -> Result<(), String> {
        let effect = self.registry.lookup(name).map_err(|e| e.to_string())?.clone();
        let info = effect.info();
        effect
            .supports(self.doc.map.basis(), self.doc.map.layout())
            .map_err(|reason| format!("{} cannot show this map: {reason}", info.label))?;
        self.effect = effect;
        Ok(())
    }

    /// Sets one parameter of the current effect; a value of the wrong kind or out of range
    /// is refused with the reason.
    pub fn set_param(&mut self, name: &str, value: ParamValue) -> Result<(), String> {
        let info = self.effect.info();
        let desc = info
            .params
            .iter()
            .find(|d| d.name == name)
            .ok_or_else(|| format!("{} has no parameter `{name}`", info.label))?;
        desc.check(&info.name, &value).map_err(|e| e.to_string())?;
        let mut params = self.params();
        params.set(name, value);
        self.params.insert(info.name.clone(), params);
        Ok(())
    }

    /// The current effect's parameters back to its own defaults.
    pub fn reset_params(&mut self) {
        self.params.remove(&self.effect.info().name);
    }

    /// The light.
    pub fn light(&self) -> Light {
        self.light
    }

    /// Sets the light (kept on the unit disc by [`Light::new`]).
    pub fn set_light(&mut self, light: Light) {
        self.light = Light::new(light.lu(), light.lv());
    }

    /// Relit or normals.
    pub fn mode(&self) -> DisplayMode {
        self.mode
    }

    /// Sets relit or normals.
    pub fn set_mode(&mut self, mode: DisplayMode) {
        self.mode = mode;
    }

    /// What would be saved as the view state.
    pub fn view_state(&self) -> ViewState {
        ViewState {
            file: self.doc.path.clone(),
            effect: self.effect.info().name.clone(),
            params: self.params(),
            light: self.light,
            view: self.view,
            mode: self.mode,
        }
    }

    /// Shows a saved view of the map on show (the file is not reopened). Returns what could
    /// not be applied (an unknown effect, parameters that no longer fit).
    pub fn apply_view(&mut self, state: &ViewState) -> Vec<String> {
        let mut problems = Vec::new();
        match self.set_effect(&state.effect) {
            Ok(()) => {
                let info = self.effect.info();
                match Params::resolve(&info.name, &info.params, &state.params) {
                    Ok(p) => {
                        self.params.insert(info.name.clone(), p);
                    }
                    Err(e) => problems.push(format!("saved parameters ignored: {e}")),
                }
            }
            Err(e) => problems.push(e),
        }
        self.set_light(state.light);
        self.view = state.view;
        self.mode = state.mode;
        problems
    }
}

/// The values of `old` that `effect` still has with the same kind and range, the rest at its
/// defaults.
fn carried_over(effect: &dyn Effect, old: &Params) -> Params {
    let info = effect.info();
    let mut params = Params::defaults(&info.params);
    for desc in &info.params {
        if let Some(value) = old.get(&desc.name)
            && desc.check(&info.name, value).is_ok()
        {
            params.set(desc.name.clone(), value.clone());
        }
    }
    params
}

#[cfg(test)]
mod tests {
    use ptm_core::{Basis, Layout, synthetic};

    use super::*;

    fn state() -> ViewerState {
        let map = synthetic::noise(16, 16, Basis::Ptm, Layout::Lrgb, 1).unwrap();
        let doc = Document { map: Arc::new(map), path: None, reader: "test".into() };
        ViewerState::new(EffectRegistry::with_builtins(), doc)
    }

    #[test]
    fn each_effect_keeps_its_own_parameters_and_resets_to_its_own_defaults() {
        let mut s = state();
        s.set_effect("specular").unwrap();
        let specular_defaults = s.params();
        let (name, value) = specular_defaults.iter().find_map(|(n, v)| match v {
            ParamValue::Float(f) => Some((n.to_owned(), *f)),
            _ => None,
        }).expect("specular has a number parameter");
        s.set_param(&name, ParamValue::Float(value * 0.5 + 0.01)).unwrap();
        let changed = s.params();
        // Another effect shows its own defaults, not the values carried over.
        s.set_effect("environment").unwrap();
        let env = s.params();
        let env_info = s.effect().info().clone();
        assert_eq!(env, Params::defaults(&env_info.params));
        // Back: the values given are still there; reset gives specular's own defaults.
        s.set_effect("specular").unwrap();
        assert_eq!(s.params(), changed);
        s.reset_params();
        assert_eq!(s.params(), specular_defaults);
    }

    #[test]
    fn a_value_of_the_wrong_kind_is_refused_with_the_reason() {
        let mut s = state();
        let err = s.set_param("no_such", ParamValue::Bool(true)).unwrap_err();
        assert!(err.contains("no_such"), "{err}");
    }

    #[test]
    fn a_new_build_of_an_effect_replaces_the_old_in_place_keeping_values() {
        let mut s = state();
        s.set_effect("specular").unwrap();
        let before = s.params();
        let same_name = s.registry().get("specular").unwrap().clone();
        let replaced = s.replace_effects(vec![same_name]);
        assert_eq!(replaced, vec!["specular".to_owned()]);
        assert_eq!(s.effect().info().name, "specular");
        assert_eq!(s.params(), before);
        assert_eq!(s.registry().names().len(), EffectRegistry::with_builtins().names().len());
    }
}
