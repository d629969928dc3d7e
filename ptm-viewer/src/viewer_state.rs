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
    /// Per effect name, the values the user gave it (only those: the rest are the effect's
    /// defaults, so a new build's new defaults show).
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

    /// Puts a new registry in place (a plugin's new build swapped in): the current effect is
    /// swapped in place by name, keeping the parameter values given to every effect (a value a
    /// new build no longer accepts falls back to its default). Returns a message if the current
    /// effect is gone and the default effect took over.
    pub fn set_registry(&mut self, registry: EffectRegistry) -> Option<String> {
        self.registry = registry;
        let name = self.effect.info().name.clone();
        match self.registry.get(&name).cloned() {
            Some(current) => {
                self.effect = current;
                None
            }
            None => {
                let fallback = self.registry.default_effect().map(|e| e.info().name.clone()).unwrap_or_default();
                let _ = self.set_effect(&fallback);
                Some(format!("{name} is no longer there; showing {fallback}"))
            }
        }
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
        match self.params.get(&effect.info().name) {
            Some(given) => carried_over(effect, given),
            None => Params::defaults(&effect.info().params),
        }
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
        self.params.entry(info.name.clone()).or_default().set(name, value);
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
        let (name, value) = specular_defaults
            .iter()
            .find_map(|(n, v)| match v {
                ParamValue::Float(f) => Some((n.to_owned(), *f)),
                _ => None,
            })
            .expect("specular has a number parameter");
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
    fn a_new_registry_swaps_the_current_effect_in_place_keeping_values() {
        let mut s = state();
        s.set_effect("specular").unwrap();
        s.set_param("ks", ParamValue::Float(0.9)).unwrap();
        assert!(s.set_registry(EffectRegistry::with_builtins()).is_none());
        assert_eq!(s.effect().info().name, "specular");
        assert_eq!(s.params().get("ks"), Some(&ParamValue::Float(0.9)));
        assert!(!Arc::ptr_eq(s.effect(), EffectRegistry::with_builtins().get("specular").unwrap()));
        // The effect gone: the default takes over, and says so.
        let mut only = EffectRegistry::empty();
        only.register(EffectRegistry::with_builtins().get("directional").unwrap().clone()).unwrap();
        assert!(s.set_registry(only).is_some_and(|m| m.contains("specular")));
        assert_eq!(s.effect().info().name, "directional");
    }
}
