//! The raw C ABI between the host (ptm) and a plugin library: `#[repr(C)]` types, constants
//! and the two exported symbol names. Plugin authors do not use these directly: the safe
//! [`crate::PluginEffect`] trait and [`crate::export_plugin!`] build them.
//!
//! # Rules (ABI 1.x)
//!
//! * The host calls [`ABI_VERSION_SYMBOL`] first, before it reads any structure, and refuses a
//!   library whose major differs from its own or whose minor is newer than its own.
//! * Every structure that may grow starts with `struct_size`, set by whoever fills it. A later
//!   minor version only appends fields; a reader uses only the fields that fit inside
//!   `struct_size` and requires at least the 1.0 size.
//! * Arrays of structures that may grow are arrays of pointers, so that each element carries
//!   its own size.
//! * Strings are NUL-terminated UTF-8 that stay valid for the life of the process.
//! * The host owns every buffer passed to a render call; nothing is freed across the boundary.
//! * Functions return a [`Status`]; none may unwind (the export macro catches panics).
//!
//! # What 1.1 adds
//!
//! Fields appended to [`EffectDescriptor`] (scalar output, a prepare step), to
//! [`ParamDescriptor`] (a default text) and to [`RenderRequest`] (texts, prepared state, the
//! scalar output buffer, and last the host-provided inputs: ambient, point light, the count of
//! non-finite colours); the [`PARAM_PATH`] and [`PARAM_TEXT`] kinds; the [`FLAG_AMBIENT`] and
//! [`FLAG_POINT_LIGHT`] flags; the [`PrepareRequest`] call. A 1.1 host
//! reads a 1.0 plugin's shorter structures and gives it the 1.0 request, whose fields are the
//! first ones of the 1.1 request; a 1.0 host refuses a 1.1 plugin by its version.

use std::ffi::{c_char, c_void};

/// The major version: a change here means an incompatible ABI.
pub const ABI_MAJOR: u16 = 1;
/// The minor version: later minors only append fields and flags.
pub const ABI_MINOR: u16 = 1;
/// `(ABI_MAJOR << 16) | ABI_MINOR`, as returned by [`AbiVersionFn`].
pub const ABI_VERSION: u32 = pack_version(ABI_MAJOR, ABI_MINOR);

/// The symbol of the [`AbiVersionFn`] every plugin exports.
pub const ABI_VERSION_SYMBOL: &std::ffi::CStr = c"ptm_plugin_abi_version";
/// The symbol of the [`EntryFn`] every plugin exports.
pub const ENTRY_SYMBOL: &std::ffi::CStr = c"ptm_plugin_entry";

/// Packs a major and minor version as [`AbiVersionFn`] returns them.
pub const fn pack_version(major: u16, minor: u16) -> u32 {
    ((major as u32) << 16) | minor as u32
}

/// Splits a packed version into (major, minor).
pub const fn unpack_version(version: u32) -> (u16, u16) {
    ((version >> 16) as u16, (version & 0xFFFF) as u16)
}

/// `ptm_plugin_abi_version`: the ABI version the library was built against.
pub type AbiVersionFn = extern "C" fn() -> u32;

/// `ptm_plugin_entry`: given the host's ABI version, returns the library's descriptor (static,
/// valid for the life of the process), or null to refuse.
pub type EntryFn = extern "C" fn(host_abi: u32) -> *const PluginDescriptor;

/// Result codes of plugin calls.
pub type Status = i32;
/// Success.
pub const STATUS_OK: Status = 0;
/// The plugin reports a failure; the error buffer holds its message.
pub const STATUS_ERROR: Status = -1;
/// The plugin panicked (caught inside the plugin); the error buffer holds the panic message.
pub const STATUS_PANICKED: Status = -2;
/// The request did not make sense to the plugin (null pointers, sizes that disagree).
pub const STATUS_BAD_REQUEST: Status = -3;

/// Effect flag: each output pixel depends only on the same map pixel, so the host may split
/// the output rows into bands.
pub const FLAG_POINTWISE: u32 = 1 << 0;
/// Effect flag: `render` may run on several threads at once.
pub const FLAG_THREAD_SAFE: u32 = 1 << 1;
/// Effect flag: the output changes when the light moves.
pub const FLAG_FOLLOWS_LIGHT: u32 = 1 << 2;
/// Effect flag: the effect reads the surface normals, so the host must pass them.
pub const FLAG_NEEDS_NORMALS: u32 = 1 << 3;
/// 1.1 effect flag: the host adds its `ambient` parameter (as its built-in lighting effects
/// have it) and passes the value in [`RenderRequest::ambient`].
pub const FLAG_AMBIENT: u32 = 1 << 4;
/// 1.1 effect flag: the host adds its `height` parameter (as its built-in point light has it)
/// and passes the light's position in [`RenderRequest::point_light`] and the height in
/// [`RenderRequest::light_height`].
pub const FLAG_POINT_LIGHT: u32 = 1 << 5;
/// Every flag ABI 1.x defines; the host refuses others (a newer plugin would be refused by
/// version first).
pub const KNOWN_FLAGS: u32 =
    FLAG_POINTWISE | FLAG_THREAD_SAFE | FLAG_FOLLOWS_LIGHT | FLAG_NEEDS_NORMALS | FLAG_AMBIENT | FLAG_POINT_LIGHT;

/// Most effects one library may declare.
pub const MAX_EFFECTS: usize = 64;
/// Most parameters one effect may declare.
pub const MAX_PARAMS: usize = 64;
/// Most options one choice parameter may declare.
pub const MAX_OPTIONS: usize = 64;
/// Longest name (effect, parameter, option) in bytes.
pub const MAX_NAME_LEN: usize = 64;
/// Longest label in bytes.
pub const MAX_LABEL_LEN: usize = 128;
/// Longest description in bytes.
pub const MAX_DESCRIPTION_LEN: usize = 4096;
/// The most basis terms a model view has (HSH order 4).
pub const MAX_TERMS: usize = 16;

/// What a library provides.
#[repr(C)]
#[derive(Debug)]
pub struct PluginDescriptor {
    /// `size_of::<PluginDescriptor>()` as the plugin was built.
    pub struct_size: usize,
    /// The ABI version the descriptor follows ([`ABI_VERSION`]).
    pub abi_version: u32,
    /// The plugin's name, for messages.
    pub name: *const c_char,
    /// The plugin's own version, for messages.
    pub version: *const c_char,
    /// `effect_count` pointers to effect descriptors.
    pub effects: *const *const EffectDescriptor,
    /// The number of effects (1..=[`MAX_EFFECTS`]).
    pub effect_count: usize,
}

/// The render entry of one effect.
///
/// `instance` is the effect's own [`EffectDescriptor::instance`]; `request` is valid for the
/// duration of the call. Returns a [`Status`]; on failure a message is written to the
/// request's error buffer.
pub type RenderFn = extern "C" fn(instance: *const c_void, request: *const RenderRequest) -> Status;

/// One effect of a library.
#[repr(C)]
#[derive(Debug)]
pub struct EffectDescriptor {
    /// `size_of::<EffectDescriptor>()` as the plugin was built.
    pub struct_size: usize,
    /// Stable identifier: lower-case ASCII letters, digits, `-` and `_`.
    pub name: *const c_char,
    /// Short label for menus.
    pub label: *const c_char,
    /// A sentence or two on what it shows.
    pub description: *const c_char,
    /// `param_count` pointers to parameter descriptors.
    pub params: *const *const ParamDescriptor,
    /// The number of parameters (0..=[`MAX_PARAMS`]).
    pub param_count: usize,
    /// `FLAG_*` bits.
    pub flags: u32,
    /// Opaque to the host: passed back to `render`.
    pub instance: *const c_void,
    /// The render entry.
    pub render: Option<RenderFn>,
    /// 1.1: [`OUTPUT_RGBA`] (the plugin writes colours) or [`OUTPUT_SCALAR`] (the plugin writes
    /// one `f32` per pixel into [`RenderRequest::scalar_out`] and the host colours them).
    pub output: u32,
    /// 1.1, scalar output: the value shown at the low end of the colour map by default.
    pub scalar_min: f32,
    /// 1.1, scalar output: the value shown at the high end by default (> `scalar_min`).
    pub scalar_max: f32,
    /// 1.1, scalar output: the default colour map, one of `COLOUR_MAP_*`.
    pub colour_map: u32,
    /// 1.1: called once per set of parameter values, before the renders that use them; what it
    /// stores in `*state` is passed to each of those renders. Null: no preparation.
    pub prepare: Option<PrepareFn>,
    /// 1.1: frees a state `prepare` made, when the host no longer renders with it.
    pub release: Option<ReleaseFn>,
}

/// The size of an [`EffectDescriptor`] of ABI 1.0 (up to `render`).
pub const EFFECT_DESCRIPTOR_1_0_SIZE: usize = std::mem::offset_of!(EffectDescriptor, output);

/// 1.1: the effect writes RGBA8 colours (as in 1.0).
pub const OUTPUT_RGBA: u32 = 0;
/// 1.1: the effect writes one `f32` per pixel, coloured by the host through a colour map.
pub const OUTPUT_SCALAR: u32 = 1;

/// 1.1 colour map: viridis (dark blue, green, yellow), for values of one sign.
pub const COLOUR_MAP_VIRIDIS: u32 = 0;
/// 1.1 colour map: cool-warm (blue, grey, red), for signed values around zero.
pub const COLOUR_MAP_COOL_WARM: u32 = 1;
/// 1.1 colour map: black to white.
pub const COLOUR_MAP_GREY: u32 = 2;

/// 1.1 `prepare`: reads `request` (valid for the call), stores an opaque state in `*state`
/// (or leaves it null) and returns a [`Status`], with a message in the request's error buffer
/// on failure.
pub type PrepareFn =
    extern "C" fn(instance: *const c_void, request: *const PrepareRequest, state: *mut *const c_void) -> Status;

/// 1.1 `release`: frees a state made by `prepare`. Never called with null.
pub type ReleaseFn = extern "C" fn(instance: *const c_void, state: *const c_void);

/// 1.1: the input of `prepare`: the map and the parameter values (no light, no region).
#[repr(C)]
#[derive(Debug)]
pub struct PrepareRequest {
    /// `size_of::<PrepareRequest>()` as the host was built.
    pub struct_size: usize,
    /// The map.
    pub model: *const ModelView,
    /// Parameter values as in [`RenderRequest::params`].
    pub params: *const f64,
    /// The number of values.
    pub param_count: usize,
    /// As [`RenderRequest::texts`].
    pub texts: *const *const c_char,
    /// A buffer for a NUL-terminated UTF-8 error message.
    pub error: *mut u8,
    /// Bytes in `error`.
    pub error_capacity: usize,
}

/// A real number; the value is passed as is.
pub const PARAM_FLOAT: u32 = 0;
/// A whole number; `min`, `max` and `default` are integral, the value is passed as f64.
pub const PARAM_INT: u32 = 1;
/// On or off; passed as 0 or 1.
pub const PARAM_BOOL: u32 = 2;
/// One of `options`; passed as the option's index.
pub const PARAM_CHOICE: u32 = 3;
/// An sRGB colour; passed (and its default given) as 0xRRGGBB.
pub const PARAM_COLOUR: u32 = 4;
/// 1.1: a file path (UTF-8; empty means none), default in [`ParamDescriptor::default_text`];
/// passed in [`RenderRequest::texts`] (the f64 value is 0).
pub const PARAM_PATH: u32 = 5;
/// 1.1: a line of text (UTF-8, for a label, a formula, a list of values), passed as a
/// [`PARAM_PATH`] is; the host does not treat it as a file.
pub const PARAM_TEXT: u32 = 6;

/// One control of an effect.
#[repr(C)]
#[derive(Debug)]
pub struct ParamDescriptor {
    /// `size_of::<ParamDescriptor>()` as the plugin was built.
    pub struct_size: usize,
    /// The stable key (`--param name=value`): lower-case ASCII letters, digits, `-` and `_`.
    pub name: *const c_char,
    /// A short label for controls.
    pub label: *const c_char,
    /// One sentence on what it does.
    pub description: *const c_char,
    /// One of the `PARAM_*` kinds.
    pub kind: u32,
    /// Smallest value (float and int).
    pub min: f64,
    /// Largest value (float and int).
    pub max: f64,
    /// Slider step (float; > 0).
    pub step: f64,
    /// The starting value, encoded as the value is (see the kinds).
    pub default: f64,
    /// For choices: `option_count` option names.
    pub options: *const *const c_char,
    /// For choices: the number of options (1..=[`MAX_OPTIONS`]).
    pub option_count: usize,
    /// 1.1: for path and text parameters, the default text (null means empty).
    pub default_text: *const c_char,
}

/// The size of a [`ParamDescriptor`] of ABI 1.0 (up to `option_count`).
pub const PARAM_DESCRIPTOR_1_0_SIZE: usize = std::mem::offset_of!(ParamDescriptor, default_text);

/// The basis: HP's PTM biquadratic.
pub const BASIS_PTM: u32 = 0;
/// The basis: hemispherical harmonics (`terms` = order²).
pub const BASIS_HSH: u32 = 1;

/// Layout: one luminance function plus RGB colour planes.
pub const LAYOUT_LRGB: u32 = 0;
/// Layout: one function per colour channel.
pub const LAYOUT_RGB: u32 = 1;
/// Layout: one luminance function, grey.
pub const LAYOUT_LUM: u32 = 2;

/// Stored bytes to coefficient values: value = (byte − bias) · scale (HP PTM).
pub const QUANT_PTM: u32 = 0;
/// Stored bytes to coefficient values: value = (byte / 255 · scale + bias) · 255 (RTI / HSH).
pub const QUANT_UNIT: u32 = 1;

/// Light weights with scale and bias folded in: value = Σ byte_k · `factors[k]` + `constant`,
/// on the 0..255 intensity scale.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FoldedWeights {
    /// One factor per term (`terms` used).
    pub factors: [f32; MAX_TERMS],
    /// The constant part.
    pub constant: f32,
    /// Terms used.
    pub terms: u32,
}

/// Host services a plugin may call during a render.
#[repr(C)]
#[derive(Debug)]
pub struct HostServices {
    /// `size_of::<HostServices>()` as the host was built.
    pub struct_size: usize,
    /// Opaque to the plugin: passed back to the functions below.
    pub context: *const c_void,
    /// Fills `out` with the map's folded weights for the light (lu, lv) (pulled onto the unit
    /// disc if outside). Returns [`STATUS_OK`].
    pub light_weights:
        Option<extern "C" fn(context: *const c_void, lu: f32, lv: f32, out: *mut FoldedWeights) -> Status>,
}

/// Read-only views of the map, valid during the render call.
#[repr(C)]
#[derive(Debug)]
pub struct ModelView {
    /// `size_of::<ModelView>()` as the host was built.
    pub struct_size: usize,
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `BASIS_*`.
    pub basis: u32,
    /// Coefficients per colour channel (6 for PTM, order² for HSH).
    pub terms: u32,
    /// `LAYOUT_*`.
    pub layout: u32,
    /// `QUANT_*`: how `scale` and `bias` apply.
    pub quantisation: u32,
    /// The file's per-term scale (`terms` used).
    pub scale: [f32; MAX_TERMS],
    /// The file's per-term bias (`terms` used).
    pub bias: [f32; MAX_TERMS],
    /// `channels × terms` pointers to planes of width·height bytes, rows top-down, index
    /// channel · terms + term.
    pub coefficient_planes: *const *const u8,
    /// The number of coefficient planes.
    pub coefficient_plane_count: usize,
    /// For LRGB: the R, G, B colour planes (width·height bytes each); null otherwise.
    pub rgb_planes: *const *const u8,
    /// 3 for LRGB, else 0.
    pub rgb_plane_count: usize,
    /// When the effect has [`FLAG_NEEDS_NORMALS`]: the x, y, z normal planes (width·height
    /// `i16` each, value / `normal_one`); null otherwise.
    pub normal_planes: *const *const i16,
    /// 3 when normals are given, else 0.
    pub normal_plane_count: usize,
    /// The `i16` value that means 1.0 in a normal plane.
    pub normal_one: f32,
}

/// The part of the map to render: output pixel (i, j) shows map pixel (x + i·step, y + j·step).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RegionC {
    /// Left column in map pixels.
    pub x: u32,
    /// Top row in map pixels.
    pub y: u32,
    /// Columns covered, in map pixels.
    pub width: u32,
    /// Rows covered, in map pixels.
    pub height: u32,
    /// Map pixels per output pixel (≥ 1).
    pub step: u32,
}

/// One render call.
#[repr(C)]
#[derive(Debug)]
pub struct RenderRequest {
    /// `size_of::<RenderRequest>()` as the host was built.
    pub struct_size: usize,
    /// The map.
    pub model: *const ModelView,
    /// The light direction (lu, lv, lw), unit length, lw ≥ 0.
    pub light: [f32; 3],
    /// The map's folded weights for `light`.
    pub weights: FoldedWeights,
    /// The region of the frame.
    pub region: RegionC,
    /// The first output row of the region to render.
    pub first_row: u32,
    /// Output rows to render.
    pub row_count: u32,
    /// Parameter values in descriptor order, encoded by kind, checked against the ranges.
    pub params: *const f64,
    /// The number of values (the effect's `param_count`).
    pub param_count: usize,
    /// RGBA8 output: `row_count` rows of ⌈region.width / step⌉ pixels.
    pub out: *mut u8,
    /// Bytes in `out`.
    pub out_len: usize,
    /// A buffer for a NUL-terminated UTF-8 error message.
    pub error: *mut u8,
    /// Bytes in `error`.
    pub error_capacity: usize,
    /// Services of the host.
    pub host: *const HostServices,
    /// 1.1: per parameter, its text (path and text parameters) or null (other kinds); null if
    /// the effect has none.
    pub texts: *const *const c_char,
    /// 1.1: what the effect's `prepare` stored for these parameter values, or null.
    pub state: *const c_void,
    /// 1.1, scalar output: `row_count` rows of ⌈region.width / step⌉ values; null for RGBA
    /// effects (whose output goes to `out`).
    pub scalar_out: *mut f32,
    /// 1.1: values in `scalar_out`.
    pub scalar_len: usize,
    // The host-provided inputs below were appended within 1.1: a plugin reads them only when
    // `struct_size` covers them (a host built before them passes the shorter request, and
    // refuses the flags that ask for them).
    /// 1.1, [`FLAG_AMBIENT`]: the ambient term, 0..1: the fraction of the surface's response to
    /// an overhead light (lu = lv = 0) added to every pixel, as the built-in effects add it.
    /// 0 for effects without the flag.
    pub ambient: f32,
    /// 1.1, [`FLAG_POINT_LIGHT`]: where the light stands for this frame, as the built-in point
    /// light places it: x = W·(1 + lu)/2 and y = H·(1 + lv)/2 in map pixels from the left and
    /// bottom edges (y up, so the light disc maps onto the image), z = `light_height` × the
    /// map's longer side. Zero for effects without the flag.
    pub point_light: [f32; 3],
    /// 1.1, [`FLAG_POINT_LIGHT`]: the light's height above the surface in units of the map's
    /// longer side (the `height` parameter). 0 for effects without the flag.
    pub light_height: f32,
    /// 1.1: where the plugin stores the number of output pixels whose colour was not finite
    /// (NaN or infinite before the conversion to bytes); the host reports them once per frame.
    /// Null from a host that does not count.
    pub non_finite: *mut usize,
}

/// The size of the first [`RenderRequest`] of ABI 1.1 (up to `scalar_len`): a plugin needs at
/// least this, and reads the fields after it only when `struct_size` covers them.
pub const RENDER_REQUEST_1_1_SIZE: usize = std::mem::offset_of!(RenderRequest, ambient);

/// The size of a [`RenderRequest`] of ABI 1.0 (up to `host`): what a 1.0 plugin checks for.
pub const RENDER_REQUEST_1_0_SIZE: usize = std::mem::offset_of!(RenderRequest, texts);
