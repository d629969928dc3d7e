//! Errors of effects and rendering.

use thiserror::Error;

/// Why an effect could not be chosen, configured or rendered.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum EffectError {
    /// No effect of that name is registered.
    #[error("unknown effect '{name}'; the effects are: {}", known.join(", "))]
    UnknownEffect {
        /// The name asked for.
        name: String,
        /// The names that exist.
        known: Vec<String>,
    },
    /// Two effects with one name.
    #[error("an effect named '{0}' is registered already")]
    DuplicateEffect(String),
    /// A parameter name the effect does not have.
    #[error("effect '{effect}' has no parameter '{name}'; its parameters are: {}", if known.is_empty() { "none".to_owned() } else { known.join(", ") })]
    UnknownParam {
        /// The effect.
        effect: String,
        /// The name given.
        name: String,
        /// The names it has.
        known: Vec<String>,
    },
    /// A value outside the parameter's range or options.
    #[error("parameter '{name}' of effect '{effect}' must be {range}, not {value}")]
    ParamOutOfRange {
        /// The effect.
        effect: String,
        /// The parameter.
        name: String,
        /// The value given, as text.
        value: String,
        /// The allowed values, as text.
        range: String,
    },
    /// A value that does not parse as the parameter's kind.
    #[error("parameter '{name}' of effect '{effect}' takes {expected}, not '{value}'")]
    BadParamValue {
        /// The effect.
        effect: String,
        /// The parameter.
        name: String,
        /// The text given.
        value: String,
        /// What it takes.
        expected: &'static str,
    },
    /// A value of another kind than the parameter's.
    #[error("parameter '{name}' of effect '{effect}' takes {expected}")]
    ParamKindMismatch {
        /// The effect.
        effect: String,
        /// The parameter.
        name: String,
        /// What it takes.
        expected: &'static str,
    },
    /// The effect does not apply to this kind of map.
    #[error("effect '{effect}' does not apply to {what}: {reason}")]
    Unsupported {
        /// The effect.
        effect: String,
        /// The kind of map, e.g. "HSH order 3 RGB maps".
        what: String,
        /// Why not.
        reason: String,
    },
    /// The region asked for is empty or lies outside the map.
    #[error("region {x},{y} {width}×{height} (step {step}) is not inside the {map_width}×{map_height} map")]
    BadRegion {
        /// Left column.
        x: u32,
        /// Top row.
        y: u32,
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Sampling step.
        step: u32,
        /// The map's width.
        map_width: u32,
        /// The map's height.
        map_height: u32,
    },
    /// The output buffer does not have 4 bytes per output pixel.
    #[error("output buffer holds {found} bytes, the region needs {expected}")]
    BufferSize {
        /// Bytes needed.
        expected: usize,
        /// Bytes given.
        found: usize,
    },
    /// A resource the effect needs (e.g. an environment-map image) could not be used.
    #[error("effect '{effect}': {message}")]
    Resource {
        /// The effect.
        effect: String,
        /// What went wrong, naming the resource.
        message: String,
    },
    /// The preparation would need more memory than may be used (`crate::memory`): refused
    /// before allocating.
    #[error(
        "effect '{effect}' needs {needed} for its {what}, more than the {limit} that may be used; free memory, \
         use a smaller map or region, or set the limit with {}=BYTES",
        crate::memory::LIMIT_VARIABLE
    )]
    OutOfMemory {
        /// The effect.
        effect: String,
        /// What the memory is for.
        what: String,
        /// The bytes needed, as text.
        needed: String,
        /// The limit, as text.
        limit: String,
    },
    /// The effect reported a failure of its own (plugins use this).
    #[error("effect '{effect}' failed: {message}")]
    Failed {
        /// The effect.
        effect: String,
        /// Its message.
        message: String,
    },
}
