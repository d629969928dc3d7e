//! Parameter descriptors and values: how an effect declares its controls.
//!
//! The command line and the viewer build their controls from these descriptors alone, so an
//! effect never needs code in either of them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::EffectError;

/// What kind of value a parameter takes, with its limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ParamKind {
    /// A real number in `min..=max`, moved in steps of `step` by sliders.
    Float {
        /// Smallest value.
        min: f32,
        /// Largest value.
        max: f32,
        /// Slider step.
        step: f32,
    },
    /// A whole number in `min..=max`.
    Int {
        /// Smallest value.
        min: i64,
        /// Largest value.
        max: i64,
    },
    /// On or off.
    Bool,
    /// One of a list of named options.
    Choice {
        /// The option names, as stored in values.
        options: Vec<String>,
    },
    /// An sRGB colour.
    Colour,
    /// A file path (for example an environment-map image); empty means none.
    Path,
    /// A line of text (a label, a formula, a list of values), passed as is; never a file.
    Text,
}

/// A parameter value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ParamValue {
    /// For [`ParamKind::Float`].
    Float(f32),
    /// For [`ParamKind::Int`].
    Int(i64),
    /// For [`ParamKind::Bool`].
    Bool(bool),
    /// For [`ParamKind::Choice`]: the option's name.
    Choice(String),
    /// For [`ParamKind::Colour`].
    Colour([u8; 3]),
    /// For [`ParamKind::Path`].
    Path(String),
    /// For [`ParamKind::Text`].
    Text(String),
}

/// One control of an effect.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamDesc {
    /// The stable key, used on the command line (`--param name=value`) and in saved state.
    pub name: String,
    /// A short label for controls.
    pub label: String,
    /// One sentence on what it does.
    pub description: String,
    /// The kind and limits.
    pub kind: ParamKind,
    /// The value it starts at.
    pub default: ParamValue,
}

impl ParamDesc {
    /// A float parameter.
    pub fn float(name: &str, label: &str, description: &str, min: f32, max: f32, step: f32, default: f32) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Float { min, max, step },
            default: ParamValue::Float(default),
        }
    }

    /// An integer parameter.
    pub fn int(name: &str, label: &str, description: &str, min: i64, max: i64, default: i64) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Int { min, max },
            default: ParamValue::Int(default),
        }
    }

    /// A boolean parameter.
    pub fn bool(name: &str, label: &str, description: &str, default: bool) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Bool,
            default: ParamValue::Bool(default),
        }
    }

    /// A choice among named options; the default is `options[default]`.
    pub fn choice(name: &str, label: &str, description: &str, options: &[&str], default: usize) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Choice { options: options.iter().map(|s| (*s).to_owned()).collect() },
            default: ParamValue::Choice(options.get(default).copied().unwrap_or_default().to_owned()),
        }
    }

    /// A colour parameter.
    pub fn colour(name: &str, label: &str, description: &str, default: [u8; 3]) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Colour,
            default: ParamValue::Colour(default),
        }
    }

    /// A file path parameter, empty by default.
    pub fn path(name: &str, label: &str, description: &str) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Path,
            default: ParamValue::Path(String::new()),
        }
    }

    /// A text parameter.
    pub fn text(name: &str, label: &str, description: &str, default: &str) -> Self {
        Self {
            name: name.into(),
            label: label.into(),
            description: description.into(),
            kind: ParamKind::Text,
            default: ParamValue::Text(default.into()),
        }
    }

    /// Checks that `value` has this parameter's kind and lies in its range.
    pub fn check(&self, effect: &str, value: &ParamValue) -> Result<(), EffectError> {
        let out_of_range = |shown: String| EffectError::ParamOutOfRange {
            effect: effect.to_owned(),
            name: self.name.clone(),
            value: shown,
            range: self.range_text(),
        };
        match (&self.kind, value) {
            (ParamKind::Float { min, max, .. }, ParamValue::Float(v)) => {
                if !(v.is_finite() && *v >= *min && *v <= *max) {
                    return Err(out_of_range(v.to_string()));
                }
            }
            (ParamKind::Int { min, max }, ParamValue::Int(v)) => {
                if v < min || v > max {
                    return Err(out_of_range(v.to_string()));
                }
            }
            (ParamKind::Choice { options }, ParamValue::Choice(v)) => {
                if !options.contains(v) {
                    return Err(out_of_range(v.clone()));
                }
            }
            (ParamKind::Bool, ParamValue::Bool(_))
            | (ParamKind::Colour, ParamValue::Colour(_))
            | (ParamKind::Path, ParamValue::Path(_))
            | (ParamKind::Text, ParamValue::Text(_)) => {}
            _ => {
                return Err(EffectError::ParamKindMismatch {
                    effect: effect.to_owned(),
                    name: self.name.clone(),
                    expected: self.kind_name(),
                });
            }
        }
        Ok(())
    }

    /// Parses a command-line value (`1.5`, `7`, `true`, an option name, `#rrggbb` or
    /// `r,g,b`, a path, a text taken as is) for this parameter, and checks its range.
    pub fn parse(&self, effect: &str, text: &str) -> Result<ParamValue, EffectError> {
        let bad = || EffectError::BadParamValue {
            effect: effect.to_owned(),
            name: self.name.clone(),
            value: text.to_owned(),
            expected: self.kind_name(),
        };
        let text_t = text.trim();
        let value = match &self.kind {
            ParamKind::Float { .. } => ParamValue::Float(text_t.parse().map_err(|_| bad())?),
            ParamKind::Int { .. } => ParamValue::Int(text_t.parse().map_err(|_| bad())?),
            ParamKind::Bool => ParamValue::Bool(match text_t.to_ascii_lowercase().as_str() {
                "true" | "1" | "on" | "yes" => true,
                "false" | "0" | "off" | "no" => false,
                _ => return Err(bad()),
            }),
            ParamKind::Choice { .. } => ParamValue::Choice(text_t.to_owned()),
            ParamKind::Colour => ParamValue::Colour(parse_colour(text_t).ok_or_else(bad)?),
            ParamKind::Path => ParamValue::Path(text.to_owned()),
            ParamKind::Text => ParamValue::Text(text.to_owned()),
        };
        self.check(effect, &value)?;
        Ok(value)
    }

    /// The allowed values, as text for messages and listings.
    pub fn range_text(&self) -> String {
        match &self.kind {
            ParamKind::Float { min, max, .. } => format!("{min} to {max}"),
            ParamKind::Int { min, max } => format!("{min} to {max}"),
            ParamKind::Bool => "true or false".to_owned(),
            ParamKind::Choice { options } => options.join(", "),
            ParamKind::Colour => "#rrggbb or r,g,b".to_owned(),
            ParamKind::Path => "a file path".to_owned(),
            ParamKind::Text => "any text".to_owned(),
        }
    }

    fn kind_name(&self) -> &'static str {
        match self.kind {
            ParamKind::Float { .. } => "a number",
            ParamKind::Int { .. } => "a whole number",
            ParamKind::Bool => "true or false",
            ParamKind::Choice { .. } => "one of the listed options",
            ParamKind::Colour => "a colour (#rrggbb or r,g,b)",
            ParamKind::Path => "a file path",
            ParamKind::Text => "a text",
        }
    }
}

fn parse_colour(text: &str) -> Option<[u8; 3]> {
    if let Some(hex) = text.strip_prefix('#') {
        if hex.len() != 6 || !hex.is_ascii() {
            return None;
        }
        let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).ok();
        return Some([byte(0)?, byte(2)?, byte(4)?]);
    }
    let mut parts = text.split(',').map(|p| p.trim().parse::<u8>().ok());
    let rgb = [parts.next()??, parts.next()??, parts.next()??];
    parts.next().is_none().then_some(rgb)
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Float(v) => write!(f, "{v}"),
            ParamValue::Int(v) => write!(f, "{v}"),
            ParamValue::Bool(v) => write!(f, "{v}"),
            ParamValue::Choice(v) | ParamValue::Path(v) | ParamValue::Text(v) => f.write_str(v),
            ParamValue::Colour([r, g, b]) => write!(f, "#{r:02x}{g:02x}{b:02x}"),
        }
    }
}

/// The values of an effect's parameters, by name; always complete and checked once built by
/// [`Params::resolve`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Params(BTreeMap<String, ParamValue>);

impl Params {
    /// Parameters that were renamed, as (effect, old name, new name): saved view states and
    /// command lines may still carry the old names, which [`Params::resolve`] and
    /// [`crate::EffectInfo::param`] accept. (Each name had named two things: the environment
    /// effect and its choice of scene; the effect and normal-usm's fill light.)
    pub const RENAMED: &[(&str, &str, &str)] =
        &[("environment", "environment", "scene"), ("normal-usm", "environment", "fill")];

    /// The current name of parameter `name` of `effect` (itself unless it was renamed).
    pub fn current_name<'a>(effect: &str, name: &'a str) -> &'a str {
        Self::RENAMED.iter().find(|(e, old, _)| *e == effect && *old == name).map_or(name, |(_, _, new)| new)
    }

    /// Every parameter at its default.
    pub fn defaults(descs: &[ParamDesc]) -> Self {
        Self(descs.iter().map(|d| (d.name.clone(), d.default.clone())).collect())
    }

    /// Completes `given` with defaults and checks every value against its descriptor; names
    /// that the effect does not have are an error.
    pub fn resolve(effect: &str, descs: &[ParamDesc], given: &Params) -> Result<Self, EffectError> {
        let renamed = given.0.keys().any(|k| Self::current_name(effect, k) != k.as_str());
        let given = &if renamed {
            Self(given.0.iter().map(|(k, v)| (Self::current_name(effect, k).to_owned(), v.clone())).collect())
        } else {
            given.clone()
        };
        if let Some(unknown) = given.0.keys().find(|k| !descs.iter().any(|d| &d.name == *k)) {
            return Err(EffectError::UnknownParam {
                effect: effect.to_owned(),
                name: unknown.clone(),
                known: descs.iter().map(|d| d.name.clone()).collect(),
            });
        }
        let mut out = Self::defaults(descs);
        for d in descs {
            if let Some(v) = given.0.get(&d.name) {
                d.check(effect, v)?;
                out.0.insert(d.name.clone(), v.clone());
            }
        }
        Ok(out)
    }

    /// Sets one value (unchecked until [`Params::resolve`]).
    pub fn set(&mut self, name: impl Into<String>, value: ParamValue) {
        self.0.insert(name.into(), value);
    }

    /// The value of `name`, if set.
    pub fn get(&self, name: &str) -> Option<&ParamValue> {
        self.0.get(name)
    }

    /// All values by name.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &ParamValue)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// A float value; 0 when absent or of another kind (resolved params always match).
    pub fn float(&self, name: &str) -> f32 {
        match self.0.get(name) {
            Some(ParamValue::Float(v)) => *v,
            Some(ParamValue::Int(v)) => *v as f32,
            _ => 0.0,
        }
    }

    /// An integer value; 0 when absent.
    pub fn int(&self, name: &str) -> i64 {
        match self.0.get(name) {
            Some(ParamValue::Int(v)) => *v,
            _ => 0,
        }
    }

    /// A boolean value; false when absent.
    pub fn bool(&self, name: &str) -> bool {
        matches!(self.0.get(name), Some(ParamValue::Bool(true)))
    }

    /// A choice, path or text value; empty when absent.
    pub fn text(&self, name: &str) -> &str {
        match self.0.get(name) {
            Some(ParamValue::Choice(v) | ParamValue::Path(v) | ParamValue::Text(v)) => v,
            _ => "",
        }
    }

    /// A colour value; white when absent.
    pub fn colour(&self, name: &str) -> [u8; 3] {
        match self.0.get(name) {
            Some(ParamValue::Colour(c)) => *c,
            _ => [255; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn descs() -> Vec<ParamDesc> {
        vec![
            ParamDesc::float("gain", "Gain", "How much.", 1.0, 10.0, 0.1, 2.0),
            ParamDesc::choice("map", "Map", "Which.", &["sky", "studio"], 1),
            ParamDesc::colour("tint", "Tint", "Colour.", [255, 0, 0]),
        ]
    }

    #[test]
    fn resolve_fills_defaults_and_rejects_unknown_names() {
        let p = Params::resolve("e", &descs(), &Params::default()).unwrap();
        assert_eq!(p.float("gain"), 2.0);
        assert_eq!(p.text("map"), "studio");
        let mut bad = Params::default();
        bad.set("gian", ParamValue::Float(1.0));
        let err = Params::resolve("e", &descs(), &bad).unwrap_err();
        assert!(err.to_string().contains("gian") && err.to_string().contains("gain"), "{err}");
    }

    #[test]
    fn parse_checks_range_and_kind() {
        let d = &descs();
        assert_eq!(d[0].parse("e", "3.5").unwrap(), ParamValue::Float(3.5));
        assert!(matches!(d[0].parse("e", "11"), Err(EffectError::ParamOutOfRange { .. })));
        assert!(matches!(d[0].parse("e", "x"), Err(EffectError::BadParamValue { .. })));
        assert!(matches!(d[0].parse("e", "NaN"), Err(EffectError::ParamOutOfRange { .. })));
        assert!(matches!(d[1].parse("e", "cave"), Err(EffectError::ParamOutOfRange { .. })));
        assert_eq!(d[2].parse("e", "#0080ff").unwrap(), ParamValue::Colour([0, 128, 255]));
        assert_eq!(d[2].parse("e", "1, 2,3").unwrap(), ParamValue::Colour([1, 2, 3]));
        assert!(d[2].parse("e", "1,2").is_err());
        // A text is taken as is: spaces, '=' and ',' kept.
        let label = ParamDesc::text("label", "Label", "Shown.", "");
        assert_eq!(label.parse("e", " a = b, c ").unwrap(), ParamValue::Text(" a = b, c ".into()));
        assert!(matches!(label.check("e", &ParamValue::Path("x".into())), Err(EffectError::ParamKindMismatch { .. })));
        let p = Params::resolve("e", &[label], &Params::default()).unwrap();
        assert_eq!(p.text("label"), "");
    }
}
