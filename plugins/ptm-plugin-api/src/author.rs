//! The safe side a plugin author writes against: [`PluginEffect`], [`EffectSpec`],
//! [`ParamSpec`] and the read-only [`RenderInput`] of one render call.

use std::ops::Range;

use crate::abi;

/// One effect of a plugin. Implement this and list the effect in [`crate::export_plugin!`];
/// no `unsafe` is needed, and a panic inside [`PluginEffect::render`] becomes an error the
/// host shows instead of a crash.
pub trait PluginEffect: Send + Sync + 'static {
    /// What the effect is called, its controls and its capabilities; read once at load.
    fn spec(&self) -> EffectSpec;

    /// Renders output rows `input.rows()` of `input.region()` into `out`: RGBA8, one row of
    /// `input.region().output_width()` pixels after another. The error message is shown to
    /// the user. Effects declared [`EffectSpec::scalar`] implement [`Self::render_scalar`]
    /// instead.
    fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
        let _ = (input, out);
        Err(format!(
            "effect '{}' has no colour output (it implements neither render nor render_scalar)",
            self.spec().name
        ))
    }

    /// (ABI 1.1) For effects declared [`EffectSpec::scalar`]: one value per output pixel of
    /// `input.rows()`, in the order of [`Self::render`]'s pixels; the host maps them through
    /// the colour map the user picked, over the range the user set (defaults from the spec),
    /// and counts values that are not finite (shown in magenta, reported once per frame).
    fn render_scalar(&self, input: &RenderInput<'_>, out: &mut [f32]) -> Result<(), String> {
        let _ = (input, out);
        Err(format!("effect '{}' declares scalar output but does not implement render_scalar", self.spec().name))
    }

    /// (ABI 1.1) Work that depends on the map and the parameter values but not on the light,
    /// done once per parameter change (a blurred copy, a lookup table, a file read from a
    /// path parameter). What it returns is given to every render of these values through
    /// [`RenderInput::state`]. The default prepares nothing.
    fn prepare(&self, input: &PrepareInput<'_>) -> Result<Option<State>, String> {
        let _ = input;
        Ok(None)
    }
}

/// What [`PluginEffect::prepare`] makes: any value that can be shared between threads.
pub type State = Box<dyn std::any::Any + Send + Sync>;

/// (ABI 1.1) A colour map the host applies to scalar output. The host's maps of the same
/// names (ptm-transforms `colour_map`) draw the legend.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ColourMap {
    /// Dark blue, green, yellow: for values of one sign (slope, change).
    #[default]
    Viridis,
    /// Blue, grey, red: for signed values around zero (curvature).
    CoolWarm,
    /// Black to white.
    Grey,
}

impl ColourMap {
    pub(crate) fn code(self) -> u32 {
        match self {
            ColourMap::Viridis => abi::COLOUR_MAP_VIRIDIS,
            ColourMap::CoolWarm => abi::COLOUR_MAP_COOL_WARM,
            ColourMap::Grey => abi::COLOUR_MAP_GREY,
        }
    }
}

/// What an effect outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Output {
    /// RGBA8 colours ([`PluginEffect::render`]).
    Rgba,
    /// (ABI 1.1) One number per pixel ([`PluginEffect::render_scalar`]), coloured by the host.
    Scalar {
        /// The value at the low end of the colour map by default.
        min: f32,
        /// The value at the high end by default.
        max: f32,
        /// The colour map offered first.
        colour_map: ColourMap,
    },
}

/// Whether an effect's output at a pixel depends only on the same map pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Locality {
    /// Only the same pixel: the host may split the rows into bands (on threads, if the effect
    /// is thread-safe).
    Pointwise,
    /// Neighbouring pixels too: the host renders the whole region in one call.
    Neighbourhood,
}

/// The description of an effect, built with [`EffectSpec::new`] and the methods after it.
#[derive(Clone, Debug, PartialEq)]
pub struct EffectSpec {
    /// Stable identifier (`--effect NAME`): lower-case ASCII letters, digits, `-` and `_`;
    /// must differ from every built-in and every other plugin effect.
    pub name: String,
    /// Short label for menus.
    pub label: String,
    /// A sentence or two on what it shows.
    pub description: String,
    /// The controls, in display order.
    pub params: Vec<ParamSpec>,
    /// Whether the host may split rows.
    pub locality: Locality,
    /// Whether `render` may run on several threads at once.
    pub thread_safe: bool,
    /// Whether the output changes when the light moves.
    pub follows_light: bool,
    /// Whether [`PrepareInput::normal`] is needed (the host computes normals only then).
    pub needs_normals: bool,
    /// Colours, or one number per pixel.
    pub output: Output,
    /// (ABI 1.1) Whether the host adds its `ambient` parameter and passes the value
    /// ([`RenderInput::ambient`]).
    pub ambient: bool,
    /// (ABI 1.1) Whether the host adds its `height` parameter and passes the point light's
    /// position ([`RenderInput::point_light`]).
    pub point_light: bool,
}

impl EffectSpec {
    /// A pointwise, thread-safe effect that follows the light and has no parameters yet.
    pub fn new(name: &str, label: &str, description: &str) -> Self {
        Self {
            name: name.to_owned(),
            label: label.to_owned(),
            description: description.to_owned(),
            params: Vec::new(),
            locality: Locality::Pointwise,
            thread_safe: true,
            follows_light: true,
            needs_normals: false,
            output: Output::Rgba,
            ambient: false,
            point_light: false,
        }
    }

    /// (ABI 1.1) Makes the effect a scalar one: it computes one number per pixel
    /// ([`PluginEffect::render_scalar`]) and the host colours it through `colour_map` from
    /// `min` to `max` (the user can change both; the viewer draws the legend). Also adds the
    /// host's parameters `colour-map`, `range-min` and `range-max`, so those names are taken.
    pub fn scalar(mut self, min: f32, max: f32, colour_map: ColourMap) -> Self {
        self.output = Output::Scalar { min, max, colour_map };
        self
    }

    /// Adds a control.
    pub fn param(mut self, param: ParamSpec) -> Self {
        self.params.push(param);
        self
    }

    /// Marks the effect as reading neighbouring pixels.
    pub fn neighbourhood(mut self) -> Self {
        self.locality = Locality::Neighbourhood;
        self
    }

    /// Marks `render` as unsafe to run on several threads at once (the host then serialises
    /// calls).
    pub fn single_threaded(mut self) -> Self {
        self.thread_safe = false;
        self
    }

    /// Marks the output as independent of the light.
    pub fn ignores_light(mut self) -> Self {
        self.follows_light = false;
        self
    }

    /// Asks the host for the surface normals.
    pub fn with_normals(mut self) -> Self {
        self.needs_normals = true;
        self
    }

    /// (ABI 1.1) Asks the host for the ambient term: it adds its `ambient` control (the one
    /// every built-in lighting effect has, 0..1, default 0), so that name is taken, and
    /// passes the value to every render ([`RenderInput::ambient`],
    /// [`RenderInput::weights_with_ambient`]).
    pub fn with_ambient(mut self) -> Self {
        self.ambient = true;
        self
    }

    /// (ABI 1.1) Asks the host for a point light: it adds its `height` control (the built-in
    /// point light's: the light's height in units of the map's longer side, 0.02..5, default
    /// 0.5), so that name is taken, and passes the light's position for each frame
    /// ([`RenderInput::point_light`], [`RenderInput::point_light_direction`]).
    pub fn with_point_light(mut self) -> Self {
        self.point_light = true;
        self
    }

    pub(crate) fn flags(&self) -> u32 {
        let mut flags = 0;
        if self.locality == Locality::Pointwise {
            flags |= abi::FLAG_POINTWISE;
        }
        if self.thread_safe {
            flags |= abi::FLAG_THREAD_SAFE;
        }
        if self.follows_light {
            flags |= abi::FLAG_FOLLOWS_LIGHT;
        }
        if self.needs_normals {
            flags |= abi::FLAG_NEEDS_NORMALS;
        }
        if self.ambient {
            flags |= abi::FLAG_AMBIENT;
        }
        if self.point_light {
            flags |= abi::FLAG_POINT_LIGHT;
        }
        flags
    }
}

/// One control of an effect.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    /// The stable key (`--param name=value`): lower-case ASCII letters, digits, `-` and `_`.
    pub name: String,
    /// A short label for controls.
    pub label: String,
    /// One sentence on what it does.
    pub description: String,
    /// The kind, limits and default.
    pub kind: ParamSpecKind,
}

/// The kind of a control, with its limits and default.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamSpecKind {
    /// A real number.
    Float {
        /// Smallest value.
        min: f32,
        /// Largest value.
        max: f32,
        /// Slider step (> 0).
        step: f32,
        /// Starting value.
        default: f32,
    },
    /// A whole number.
    Int {
        /// Smallest value.
        min: i32,
        /// Largest value.
        max: i32,
        /// Starting value.
        default: i32,
    },
    /// On or off.
    Bool {
        /// Starting value.
        default: bool,
    },
    /// One of named options.
    Choice {
        /// The option names (same rules as parameter names).
        options: Vec<String>,
        /// Index of the starting option.
        default: usize,
    },
    /// An sRGB colour.
    Colour {
        /// Starting colour.
        default: [u8; 3],
    },
    /// (ABI 1.1) A file path (UTF-8; empty means none), e.g. a calibration table or an image.
    Path {
        /// Starting path.
        default: String,
    },
    /// (ABI 1.1) A line of text (UTF-8): a label, a formula, a list of values. The host
    /// passes it as is and, unlike a path, never treats it as a file.
    Text {
        /// Starting text.
        default: String,
    },
}

impl ParamSpec {
    fn new(name: &str, label: &str, description: &str, kind: ParamSpecKind) -> Self {
        Self { name: name.to_owned(), label: label.to_owned(), description: description.to_owned(), kind }
    }

    /// A real number in `min..=max`.
    pub fn float(name: &str, label: &str, description: &str, min: f32, max: f32, step: f32, default: f32) -> Self {
        Self::new(name, label, description, ParamSpecKind::Float { min, max, step, default })
    }

    /// A whole number in `min..=max`.
    pub fn int(name: &str, label: &str, description: &str, min: i32, max: i32, default: i32) -> Self {
        Self::new(name, label, description, ParamSpecKind::Int { min, max, default })
    }

    /// On or off.
    pub fn bool(name: &str, label: &str, description: &str, default: bool) -> Self {
        Self::new(name, label, description, ParamSpecKind::Bool { default })
    }

    /// One of `options`, starting at `options[default]`.
    pub fn choice(name: &str, label: &str, description: &str, options: &[&str], default: usize) -> Self {
        let options = options.iter().map(|o| (*o).to_owned()).collect();
        Self::new(name, label, description, ParamSpecKind::Choice { options, default })
    }

    /// An sRGB colour.
    pub fn colour(name: &str, label: &str, description: &str, default: [u8; 3]) -> Self {
        Self::new(name, label, description, ParamSpecKind::Colour { default })
    }

    /// (ABI 1.1) A file path, read with [`PrepareInput::path`] (best in
    /// [`PluginEffect::prepare`], once per change, not per frame).
    pub fn path(name: &str, label: &str, description: &str, default: &str) -> Self {
        Self::new(name, label, description, ParamSpecKind::Path { default: default.to_owned() })
    }

    /// (ABI 1.1) A line of text, read with [`PrepareInput::text`].
    pub fn text(name: &str, label: &str, description: &str, default: &str) -> Self {
        Self::new(name, label, description, ParamSpecKind::Text { default: default.to_owned() })
    }
}

/// The function family of the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// HP's biquadratic, 6 terms: lu², lv², lu·lv, lu, lv, 1.
    Ptm,
    /// Hemispherical harmonics of this order (order² terms).
    Hsh {
        /// 1 to 4.
        order: u8,
    },
}

/// How the colour of a pixel is represented.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// One luminance function plus RGB colour planes.
    Lrgb,
    /// One function per colour channel.
    Rgb,
    /// One luminance function, grey.
    Lum,
}

impl Layout {
    /// Coefficient sets per pixel: 3 for RGB, else 1.
    pub fn channels(self) -> usize {
        if self == Layout::Rgb { 3 } else { 1 }
    }
}

/// The part of the map being rendered: output pixel (i, j) shows map pixel
/// (x + i·step, y + j·step).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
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

impl Region {
    /// Output columns: ⌈width / step⌉.
    pub fn output_width(&self) -> u32 {
        self.width.div_ceil(self.step)
    }

    /// Output rows: ⌈height / step⌉.
    pub fn output_height(&self) -> u32 {
        self.height.div_ceil(self.step)
    }

    /// The map row shown by output row `j`.
    #[inline]
    pub fn source_row(&self, j: u32) -> u32 {
        self.y + j * self.step
    }

    /// The map column shown by output column `i`.
    #[inline]
    pub fn source_column(&self, i: u32) -> u32 {
        self.x + i * self.step
    }
}

/// Light weights with the map's scale and bias folded in: a coefficient set's value is
/// Σ byte_k · factor_k + constant, on the 0..255 intensity scale. The host's ptm-core has the
/// same concept under the same name; its `Weights` are the unfolded basis values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FoldedWeights(pub(crate) abi::FoldedWeights);

/// The 1.0 name of [`FoldedWeights`], kept so that plugins written for 1.0 build unchanged.
#[deprecated(since = "0.1.0", note = "renamed FoldedWeights: the folded weights (ptm-core's `Weights` are unfolded)")]
pub type Weights = FoldedWeights;

impl FoldedWeights {
    /// One factor per term.
    #[inline]
    pub fn factors(&self) -> &[f32] {
        &self.0.factors[..self.0.terms as usize]
    }

    /// The constant part.
    #[inline]
    pub fn constant(&self) -> f32 {
        self.0.constant
    }

    /// The value of one coefficient set given its stored bytes, one per term.
    #[inline]
    pub fn evaluate(&self, bytes: impl IntoIterator<Item = u8>) -> f32 {
        self.0.constant + bytes.into_iter().zip(self.factors()).map(|(b, f)| f32::from(b) * f).sum::<f32>()
    }

    /// `self − other`, term by term: the weights of the difference of two lights' values
    /// (both linear in the coefficients).
    pub fn minus(&self, other: &FoldedWeights) -> FoldedWeights {
        let mut out = self.0;
        for (o, b) in out.factors.iter_mut().zip(other.0.factors) {
            *o -= b;
        }
        out.constant -= other.0.constant;
        FoldedWeights(out)
    }

    /// `self + other`, term by term: the weights of the sum of two lights' values.
    pub fn plus(&self, other: &FoldedWeights) -> FoldedWeights {
        self.minus(&other.scaled(-1.0))
    }

    /// `self · factor`.
    pub fn scaled(&self, factor: f32) -> FoldedWeights {
        let mut out = self.0;
        for o in &mut out.factors {
            *o *= factor;
        }
        out.constant *= factor;
        FoldedWeights(out)
    }
}

/// How a map's stored bytes become coefficient values ([`PrepareInput::coefficients`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantisation {
    /// HP PTM: value = (byte − bias) · scale.
    Ptm,
    /// RTI / HSH: value = (byte / 255 · scale + bias) · 255.
    Unit,
}

/// One pixel's coefficient values for one channel ([`PrepareInput::coefficients`]); derefs to
/// a slice of `terms` values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    values: [f32; abi::MAX_TERMS],
    terms: usize,
}

impl std::ops::Deref for Coefficients {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.values[..self.terms]
    }
}

/// The most coefficient planes a map has: three channels of sixteen terms.
pub(crate) const MAX_PLANES: usize = 3 * abi::MAX_TERMS;

/// The map's data, read-only, as one render call sees it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ModelData<'a> {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) basis: Basis,
    pub(crate) layout: Layout,
    pub(crate) terms: usize,
    pub(crate) quantisation: Quantisation,
    pub(crate) scale: &'a [f32; abi::MAX_TERMS],
    pub(crate) bias: &'a [f32; abi::MAX_TERMS],
    pub(crate) planes: [&'a [u8]; MAX_PLANES],
    pub(crate) rgb: Option<[&'a [u8]; 3]>,
    pub(crate) normals: Option<[&'a [i16]; 3]>,
    pub(crate) normal_one: f32,
}

/// The map and the parameter values, as the prepare step sees them (and, through
/// [`RenderInput`]'s `Deref`, every render call).
pub struct PrepareInput<'a> {
    pub(crate) model: ModelData<'a>,
    pub(crate) spec: &'a EffectSpec,
    pub(crate) params: &'a [f64],
    /// Per parameter: the text of path and text parameters, empty for the others.
    pub(crate) texts: Vec<&'a str>,
}

/// Everything one render call receives: the map and parameter values (every method of
/// [`PrepareInput`], through `Deref`), the light, the region and rows to render, and what the
/// effect's [`PluginEffect::prepare`] made.
pub struct RenderInput<'a> {
    pub(crate) base: PrepareInput<'a>,
    pub(crate) light: [f32; 3],
    pub(crate) weights: FoldedWeights,
    pub(crate) region: Region,
    pub(crate) rows: Range<u32>,
    pub(crate) host: Option<&'a abi::HostServices>,
    pub(crate) state: Option<&'a (dyn std::any::Any + Send + Sync)>,
    pub(crate) ambient: f32,
    pub(crate) point_light: [f32; 3],
    pub(crate) light_height: f32,
    /// Output pixels of this call whose colour was not finite ([`Pixel`]).
    pub(crate) non_finite: std::sync::atomic::AtomicUsize,
}

impl<'a> std::ops::Deref for RenderInput<'a> {
    type Target = PrepareInput<'a>;
    // Inlined into the author's crate, where the pixel loops are instantiated: a call per
    // field access there keeps the loops from vectorising (the template ran 7× slower).
    #[inline(always)]
    fn deref(&self) -> &PrepareInput<'a> {
        &self.base
    }
}

impl<'a> PrepareInput<'a> {
    /// Map pixels per row.
    pub fn width(&self) -> u32 {
        self.model.width
    }

    /// Map rows.
    pub fn height(&self) -> u32 {
        self.model.height
    }

    /// The function family.
    pub fn basis(&self) -> Basis {
        self.model.basis
    }

    /// The colour representation.
    pub fn layout(&self) -> Layout {
        self.model.layout
    }

    /// Coefficients per colour channel.
    pub fn terms(&self) -> usize {
        self.model.terms
    }

    /// The row-major index of map pixel (x, y) in every plane.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.model.width as usize + x as usize
    }

    /// The stored bytes of term `term` of coefficient channel `channel` (width·height, rows
    /// top-down).
    #[inline]
    pub fn plane(&self, channel: usize, term: usize) -> &'a [u8] {
        self.model.planes[channel * self.model.terms + term]
    }

    /// How the stored bytes become coefficient values.
    pub fn quantisation(&self) -> Quantisation {
        self.model.quantisation
    }

    /// The file's per-term scale (`terms()` values), as [`Self::quantisation`] applies it.
    pub fn scale(&self) -> &'a [f32] {
        &self.model.scale[..self.model.terms]
    }

    /// The file's per-term bias (`terms()` values), as [`Self::quantisation`] applies it.
    pub fn bias(&self) -> &'a [f32] {
        &self.model.bias[..self.model.terms]
    }

    /// The true coefficient values of channel `channel` at map pixel (x, y), scale and bias
    /// applied, on the 0..255 intensity scale: the pixel's brightness under a light is
    /// Σ_k value_k · basis_k(light). For fitting-quality checks, curvature from the PTM
    /// quadratic, and other analyses of the function itself; relighting is faster with
    /// [`FoldedWeights`], which fold scale and bias in once per frame.
    pub fn coefficients(&self, channel: usize, x: u32, y: u32) -> Coefficients {
        let index = self.index(x, y);
        let mut values = [0.0; abi::MAX_TERMS];
        for (k, v) in values.iter_mut().enumerate().take(self.model.terms) {
            let byte = f32::from(self.plane(channel, k)[index]);
            let (scale, bias) = (self.model.scale[k], self.model.bias[k]);
            *v = match self.model.quantisation {
                Quantisation::Ptm => (byte - bias) * scale,
                Quantisation::Unit => (byte / 255.0 * scale + bias) * 255.0,
            };
        }
        Coefficients { values, terms: self.model.terms }
    }

    /// The R, G, B colour planes of an LRGB map.
    pub fn rgb_planes(&self) -> Option<[&'a [u8]; 3]> {
        self.model.rgb
    }

    /// The value of coefficient channel `channel` at pixel `index` under `weights`.
    #[inline]
    pub fn channel_value(&self, channel: usize, index: usize, weights: &FoldedWeights) -> f32 {
        let mut value = weights.constant();
        for (k, f) in weights.factors().iter().enumerate() {
            value += f32::from(self.plane(channel, k)[index]) * f;
        }
        value
    }

    /// The relit colour (0..255, not clamped) of pixel `index` under `weights`, as the
    /// built-in directional light computes it: LRGB colour × luminance / 255, RGB per
    /// channel, LUM grey.
    #[inline]
    pub fn relit_rgb(&self, index: usize, weights: &FoldedWeights) -> [f32; 3] {
        match (self.model.layout, self.model.rgb) {
            (Layout::Rgb, _) => [0, 1, 2].map(|c| self.channel_value(c, index, weights)),
            (Layout::Lrgb, Some(rgb)) => {
                let l = self.channel_value(0, index, weights) / 255.0;
                rgb.map(|p| f32::from(p[index]) * l)
            }
            _ => [self.channel_value(0, index, weights); 3],
        }
    }

    /// The brightness (0..255, not clamped) of pixel `index` under `weights`: the luminance
    /// function for LRGB and LUM, the mean of the three channels for RGB.
    #[inline]
    pub fn brightness(&self, index: usize, weights: &FoldedWeights) -> f32 {
        match self.model.layout {
            Layout::Rgb => (0..3).map(|c| self.channel_value(c, index, weights)).sum::<f32>() / 3.0,
            Layout::Lrgb | Layout::Lum => self.channel_value(0, index, weights),
        }
    }

    /// The unit surface normal (x right, y up, z out) at pixel `index`, if the effect asked
    /// for normals ([`EffectSpec::with_normals`]).
    #[inline]
    pub fn normal(&self, index: usize) -> Option<[f32; 3]> {
        let planes = self.model.normals?;
        Some(planes.map(|p| f32::from(p[index]) / self.model.normal_one))
    }

    fn param_value(&self, name: &str) -> (f64, &ParamSpecKind) {
        let position = self.spec.params.iter().position(|p| p.name == name);
        let Some(i) = position else {
            panic!("effect '{}' declares no parameter '{name}'", self.spec.name);
        };
        (self.params[i], &self.spec.params[i].kind)
    }

    /// The value of float (or int) parameter `name`. Panics (caught, reported as an error)
    /// if the effect declares no such parameter.
    pub fn float(&self, name: &str) -> f32 {
        self.param_value(name).0 as f32
    }

    /// The value of int parameter `name`.
    pub fn int(&self, name: &str) -> i64 {
        self.param_value(name).0 as i64
    }

    /// The value of bool parameter `name`.
    pub fn bool(&self, name: &str) -> bool {
        self.param_value(name).0 != 0.0
    }

    /// The index of the chosen option of choice parameter `name`.
    pub fn choice(&self, name: &str) -> usize {
        self.param_value(name).0 as usize
    }

    /// The name of the chosen option of choice parameter `name`.
    pub fn choice_name(&self, name: &str) -> &str {
        match self.param_value(name) {
            (v, ParamSpecKind::Choice { options, .. }) => options.get(v as usize).map_or("", String::as_str),
            _ => panic!("parameter '{name}' of effect '{}' is not a choice", self.spec.name),
        }
    }

    /// The value of colour parameter `name`.
    pub fn colour(&self, name: &str) -> [u8; 3] {
        let packed = self.param_value(name).0 as u32;
        [(packed >> 16) as u8, (packed >> 8) as u8, packed as u8]
    }

    /// The text of path parameter `name` (empty means none).
    pub fn path(&self, name: &str) -> &'a str {
        match self.param_value(name) {
            (_, ParamSpecKind::Path { .. }) => self.text_of(name),
            _ => panic!("parameter '{name}' of effect '{}' is not a path", self.spec.name),
        }
    }

    /// (ABI 1.1) The value of text parameter `name`.
    pub fn text(&self, name: &str) -> &'a str {
        match self.param_value(name) {
            (_, ParamSpecKind::Text { .. }) => self.text_of(name),
            _ => panic!("parameter '{name}' of effect '{}' is not a text", self.spec.name),
        }
    }

    fn text_of(&self, name: &str) -> &'a str {
        let i = self.spec.params.iter().position(|p| p.name == name).unwrap_or(0);
        self.texts.get(i).copied().unwrap_or("")
    }
}

impl<'a> RenderInput<'a> {
    /// The light direction (lu, lv, lw), unit length, lw ≥ 0; +lu right, +lv up.
    pub fn light(&self) -> [f32; 3] {
        self.light
    }

    /// The folded weights of the frame's light.
    pub fn weights(&self) -> &FoldedWeights {
        &self.weights
    }

    /// (ABI 1.1, [`EffectSpec::with_ambient`]) The ambient term, 0..1 (the host's `ambient`
    /// control): the fraction of the surface's response to an overhead light that reaches
    /// every pixel alike. 0 for effects that did not ask for it.
    pub fn ambient(&self) -> f32 {
        self.ambient
    }

    /// (ABI 1.1) The frame's weights plus [`Self::ambient`] × the overhead light's: the light
    /// the built-in effects relight with, since both are linear in the coefficients. The
    /// frame's own weights when the ambient is 0.
    pub fn weights_with_ambient(&self) -> Result<FoldedWeights, String> {
        if self.ambient == 0.0 {
            return Ok(self.weights);
        }
        Ok(self.weights.plus(&self.weights_for(0.0, 0.0)?.scaled(self.ambient)))
    }

    /// (ABI 1.1, [`EffectSpec::with_point_light`]) Where the light stands for this frame, as
    /// the built-in point light places it: x = W·(1 + lu)/2 and y = H·(1 + lv)/2 in map pixels
    /// from the left and *bottom* edges (y up, so the light control's disc maps onto the
    /// image), z = [`Self::light_height`] × the map's longer side, in pixels. Zero for effects
    /// that did not ask for it.
    pub fn point_light(&self) -> [f32; 3] {
        self.point_light
    }

    /// (ABI 1.1, [`EffectSpec::with_point_light`]) The light's height above the surface in
    /// units of the map's longer side (the host's `height` control).
    pub fn light_height(&self) -> f32 {
        self.light_height
    }

    /// (ABI 1.1, [`EffectSpec::with_point_light`]) The unit direction (lu, lv, lw) from the
    /// centre of map pixel (x, y) (rows top-down, as [`PrepareInput::index`]) to the point
    /// light, as the built-in point light computes it per pixel; pass it to
    /// [`Self::weights_for`] or use it with [`PrepareInput::normal`].
    pub fn point_light_direction(&self, x: u32, y: u32) -> [f32; 3] {
        let [lx, ly, lz] = self.point_light;
        let dx = lx - (x as f32 + 0.5);
        let dy = ly - (self.model.height as f32 - (y as f32 + 0.5));
        let length = (dx * dx + dy * dy + lz * lz).sqrt();
        if length > 0.0 { [dx / length, dy / length, lz / length] } else { [0.0, 0.0, 1.0] }
    }

    /// (ABI 1.1) Adds `pixels` to the count of output pixels whose colour was not finite, for
    /// an effect that converts its own floats to bytes (the fill helpers count the floats
    /// their closures return). The host warns once per frame with the total.
    pub fn count_non_finite(&self, pixels: usize) {
        self.non_finite.fetch_add(pixels, std::sync::atomic::Ordering::Relaxed);
    }

    /// The folded weights of another light (lu, lv), computed by the host for this map's
    /// basis and quantisation.
    pub fn weights_for(&self, lu: f32, lv: f32) -> Result<FoldedWeights, String> {
        let host = self.host.ok_or("the host offers no light weights")?;
        let function = host.light_weights.ok_or("the host offers no light weights")?;
        let mut out = abi::FoldedWeights::default();
        match function(host.context, lu, lv, &mut out) {
            abi::STATUS_OK if out.terms as usize == self.model.terms => Ok(FoldedWeights(out)),
            status => Err(format!("the host could not compute light weights (status {status})")),
        }
    }

    /// The region of the frame.
    pub fn region(&self) -> Region {
        self.region
    }

    /// The output rows of the region this call renders.
    pub fn rows(&self) -> Range<u32> {
        self.rows.clone()
    }

    /// Fills `out` for a pointwise effect that starts from the relit colour: calls
    /// `pixel(index, rgb)` for every output pixel of this call's rows, in output order, with
    /// the pixel's map index and its relit colour under `weights` (as [`PrepareInput::relit_rgb`]
    /// gives it), and stores the RGBA it returns.
    ///
    /// The relighting runs a span of pixels at a time in vectorised loops, and the whole loop,
    /// `pixel` included, is compiled for AVX2 where the processor has it, so an effect built on
    /// this costs what the same code built into the host costs (`cargo bench -p ptm-transforms
    /// --bench plugin_overhead`).
    ///
    /// `pixel` returns RGBA8 bytes, or floats on the 0..255 scale (see [`Pixel`]), which the
    /// loop rounds as [`to_byte`] does and of which it counts those that are not finite.
    pub fn fill_relit<P: Pixel>(
        &self,
        out: &mut [u8],
        weights: &FoldedWeights,
        pixel: impl FnMut(usize, [f32; 3]) -> P,
    ) {
        let pixel = OneLight(pixel);
        crate::simd::dispatch(FillRelit { input: self, out, weights: [weights], brightness: false, pixel });
    }

    /// [`Self::fill_relit`] under `N` lights at once: `pixel(index, [rgb_0, …, rgb_N−1])`
    /// receives the pixel's relit colour under each of `weights`, computed in the same
    /// vectorised span loops. For effects that compare lights (a raking pair, the change
    /// between two lights): much faster than calling [`PrepareInput::relit_rgb`] per pixel and light.
    pub fn fill_relit_lights<P: Pixel, const N: usize>(
        &self,
        out: &mut [u8],
        weights: [&FoldedWeights; N],
        pixel: impl FnMut(usize, [[f32; 3]; N]) -> P,
    ) {
        let pixel = Lights(pixel);
        crate::simd::dispatch(FillRelit { input: self, out, weights, brightness: false, pixel });
    }

    /// Like [`Self::fill_relit_lights`], with each pixel's brightness under each light (as
    /// [`PrepareInput::brightness`] gives it) instead of its colour: for analyses of how the surface
    /// responds to light, where colour does not matter.
    pub fn fill_brightness_lights<P: Pixel, const N: usize>(
        &self,
        out: &mut [u8],
        weights: [&FoldedWeights; N],
        pixel: impl FnMut(usize, [f32; N]) -> P,
    ) {
        let pixel = Brightness(pixel);
        crate::simd::dispatch(FillRelit { input: self, out, weights, brightness: true, pixel });
    }

    /// Fills `out` for a pointwise effect: calls `pixel(index)` with the map index of every
    /// output pixel of this call's rows, in output order, and stores the RGBA it returns
    /// (bytes, or floats on the 0..255 scale: see [`Pixel`]).
    pub fn fill_pointwise<P: Pixel>(&self, out: &mut [u8], mut pixel: impl FnMut(usize) -> P) {
        let width = self.region.output_width() as usize;
        let mut non_finite = 0;
        for (row, j) in out.chunks_exact_mut(width * 4).zip(self.rows()) {
            let y = self.region.source_row(j);
            for (i, px) in row.as_chunks_mut::<4>().0.iter_mut().enumerate() {
                non_finite += pixel(self.index(self.region.source_column(i as u32), y)).store(px);
            }
        }
        self.count_non_finite(non_finite);
    }

    /// (ABI 1.1) Fills `out` for a scalar effect: calls `value(index)` with the map index of
    /// every output pixel of this call's rows, in output order, and stores what it returns.
    pub fn fill_scalar(&self, out: &mut [f32], mut value: impl FnMut(usize) -> f32) {
        let width = self.region.output_width() as usize;
        for (row, j) in out.chunks_exact_mut(width).zip(self.rows()) {
            let y = self.region.source_row(j);
            for (i, v) in row.iter_mut().enumerate() {
                *v = value(self.index(self.region.source_column(i as u32), y));
            }
        }
    }

    /// What [`PluginEffect::prepare`] made for these parameter values, if it made a `T`.
    pub fn state<T: std::any::Any>(&self) -> Option<&'a T> {
        self.state.and_then(|s| s.downcast_ref::<T>())
    }
}

/// The loop of [`RenderInput::fill_relit_lights`] (and so of [`RenderInput::fill_relit`]).
struct FillRelit<'i, 'a, 'o, F, const N: usize> {
    input: &'i RenderInput<'a>,
    out: &'o mut [u8],
    weights: [&'i FoldedWeights; N],
    /// Brightness in the first of the three values instead of the colour.
    brightness: bool,
    pixel: F,
}

/// What the per-pixel closure of a fill helper ([`RenderInput::fill_relit`] and the others)
/// returns: RGBA8 bytes (`[u8; 4]`), or (ABI 1.1) a colour as floats on the 0..255 scale,
/// `[f32; 4]` RGBA or `[f32; 3]` RGB (opaque), which the helper rounds as [`to_byte`] does.
/// A float colour with a channel that is not finite (NaN, ±∞) is stored magenta and counted;
/// the host reports the count once per frame, so a formula that divides by zero shows instead
/// of giving a silent black image.
pub trait Pixel: Copy {
    /// Stores the colour in `px`; returns 1 if it was not finite, else 0.
    fn store(self, px: &mut [u8; 4]) -> usize;
}

impl Pixel for [u8; 4] {
    #[inline(always)]
    fn store(self, px: &mut [u8; 4]) -> usize {
        *px = self;
        0
    }
}

/// The colour a non-finite float colour is stored as: the host's for non-finite scalars.
const NON_FINITE: [u8; 4] = [255, 0, 255, 255];

impl Pixel for [f32; 4] {
    #[inline(always)]
    fn store(self, px: &mut [u8; 4]) -> usize {
        // One test for both kinds (NaN and ±∞); it compiles to a compare of |v| with ∞.
        let finite = self.iter().all(|v| v.is_finite());
        *px = if finite { self.map(to_byte) } else { NON_FINITE };
        usize::from(!finite)
    }
}

impl Pixel for [f32; 3] {
    #[inline(always)]
    fn store(self, px: &mut [u8; 4]) -> usize {
        let [r, g, b] = self;
        [r, g, b, 255.0].store(px)
    }
}

/// The author's per-pixel closure as [`FillRelit`] calls it, storing what it returns. The
/// adapters below own the closure: one reached through a `&mut` (a wrapping closure, or a
/// borrowed one) kept LLVM from vectorising the pixel loop across pixels, and the template
/// ran 3 to 7 times slower.
trait PixelFn<const N: usize> {
    /// Stores the pixel's colour in `px`; 1 if it was not finite.
    fn call(&mut self, index: usize, lights: [[f32; 3]; N], px: &mut [u8; 4]) -> usize;
}

/// `fill_relit`: one light, its colour.
struct OneLight<F>(F);
impl<P: Pixel, F: FnMut(usize, [f32; 3]) -> P> PixelFn<1> for OneLight<F> {
    #[inline(always)]
    fn call(&mut self, index: usize, [rgb]: [[f32; 3]; 1], px: &mut [u8; 4]) -> usize {
        (self.0)(index, rgb).store(px)
    }
}

/// `fill_relit_lights`: the colour under each light.
struct Lights<F>(F);
impl<P: Pixel, F: FnMut(usize, [[f32; 3]; N]) -> P, const N: usize> PixelFn<N> for Lights<F> {
    #[inline(always)]
    fn call(&mut self, index: usize, lights: [[f32; 3]; N], px: &mut [u8; 4]) -> usize {
        (self.0)(index, lights).store(px)
    }
}

/// `fill_brightness_lights`: the brightness under each light (the first of the three values).
struct Brightness<F>(F);
impl<P: Pixel, F: FnMut(usize, [f32; N]) -> P, const N: usize> PixelFn<N> for Brightness<F> {
    #[inline(always)]
    fn call(&mut self, index: usize, lights: [[f32; 3]; N], px: &mut [u8; 4]) -> usize {
        // A loop, not `array::map`: that is a call per pixel in the author's crate.
        let mut brightness = [0.0; N];
        for (b, [first, _, _]) in brightness.iter_mut().zip(lights) {
            *b = first;
        }
        (self.0)(index, brightness).store(px)
    }
}

/// Output pixels relit together: their values stay in L1 between the relighting and the
/// effect's own loop.
const SPAN: usize = 256;

impl<F: PixelFn<N>, const N: usize> crate::simd::PixelLoop for FillRelit<'_, '_, '_, F, N> {
    #[inline(always)]
    fn run(self) {
        let Self { input, out, weights, brightness, mut pixel } = self;
        let region = input.region;
        let width = region.output_width() as usize;
        let step = region.step as usize;
        let mut gather = [[0u8; SPAN]; abi::MAX_TERMS];
        let mut rgb = [[[0.0f32; SPAN]; 3]; N];
        let mut non_finite = 0;
        for (row, j) in out.chunks_exact_mut(width * 4).zip(input.rows()) {
            let y = region.source_row(j);
            for (c, span) in row.chunks_mut(SPAN * 4).enumerate() {
                let first = input.index(region.source_column((c * SPAN) as u32), y);
                let count = span.len() / 4;
                for (light, w) in rgb.iter_mut().zip(weights) {
                    input.relit_span(w, (first, step, count), brightness, &mut gather, light);
                }
                // Whole `[u8; 4]` stores: they compile to vector stores, a byte copy per pixel does not.
                let pixels = span.as_chunks_mut::<4>().0.iter_mut().enumerate();
                if let [[r, g, b]] = rgb.as_slice() {
                    // One light: this shape (three flat arrays) is the one LLVM vectorises across
                    // pixels; the general one below compiles to one pixel at a time.
                    for (i, px) in pixels {
                        let mut values = [[0.0; 3]; N];
                        values[0] = [r[i], g[i], b[i]];
                        non_finite += pixel.call(first + i * step, values, px);
                    }
                } else {
                    for (i, px) in pixels {
                        let mut values = [[0.0; 3]; N];
                        for (v, [r, g, b]) in values.iter_mut().zip(&rgb) {
                            *v = [r[i], g[i], b[i]];
                        }
                        non_finite += pixel.call(first + i * step, values, px);
                    }
                }
            }
        }
        input.count_non_finite(non_finite);
    }
}

impl RenderInput<'_> {
    /// The relit colour of `count` ≤ [`SPAN`] pixels `step` apart from map index `first` into
    /// `rgb[0..3][..count]`: the per-span form of [`PrepareInput::relit_rgb`], in plain loops over whole
    /// slices so that they vectorise (the same shape as the host's built-in kernels, which this
    /// dependency-free crate cannot call).
    #[inline(always)]
    fn relit_span(
        &self,
        weights: &FoldedWeights,
        (first, step, count): (usize, usize, usize),
        brightness: bool,
        gather: &mut [[u8; SPAN]; abi::MAX_TERMS],
        rgb: &mut [[f32; SPAN]; 3],
    ) {
        let terms = self.model.terms;
        let (factors, constant) = (weights.factors(), weights.constant());
        for (ch, out) in rgb.iter_mut().enumerate().take(self.model.layout.channels()) {
            let mut planes: [&[u8]; abi::MAX_TERMS] = [&[]; abi::MAX_TERMS];
            for ((p, buf), k) in planes.iter_mut().zip(gather.iter_mut()).zip(0..terms) {
                *p = span_values(self.plane(ch, k), (first, step, count), buf);
            }
            let out = &mut out[..count];
            match terms {
                1 => weighted_sum::<1>(&planes, factors, constant, out),
                4 => weighted_sum::<4>(&planes, factors, constant, out),
                6 => weighted_sum::<6>(&planes, factors, constant, out),
                9 => weighted_sum::<9>(&planes, factors, constant, out),
                _ => weighted_sum::<16>(&planes, factors, constant, out),
            }
        }
        let [r, g, b] = rgb;
        let (r, g, b) = (&mut r[..count], &mut g[..count], &mut b[..count]);
        match (self.model.layout, self.model.rgb) {
            (Layout::Rgb, _) if brightness => {
                for i in 0..count {
                    r[i] = (r[i] + g[i] + b[i]) * (1.0 / 3.0);
                }
            }
            // The luminance function's value is the brightness.
            _ if brightness => {}
            (Layout::Rgb, _) => {}
            (Layout::Lrgb, Some(colour)) => {
                let [g0, g1, g2, ..] = gather;
                let run = (first, step, count);
                let (cr, cg, cb) =
                    (span_values(colour[0], run, g0), span_values(colour[1], run, g1), span_values(colour[2], run, g2));
                for i in 0..count {
                    let l = r[i] * (1.0 / 255.0);
                    (r[i], g[i], b[i]) = (f32::from(cr[i]) * l, f32::from(cg[i]) * l, f32::from(cb[i]) * l);
                }
            }
            _ => {
                g.copy_from_slice(r);
                b.copy_from_slice(r);
            }
        }
    }
}

/// The values of `plane` at `count` pixels `step` apart from `first`: a slice of it when they
/// are adjacent, else gathered into `buf`.
#[inline(always)]
fn span_values<'a>(plane: &'a [u8], (first, step, count): (usize, usize, usize), buf: &'a mut [u8; SPAN]) -> &'a [u8] {
    if step == 1 {
        return &plane[first..first + count];
    }
    for (i, b) in buf[..count].iter_mut().enumerate() {
        *b = plane[first + i * step];
    }
    &buf[..count]
}

/// `out[i] = constant + Σ_k factors[k] · planes[k][i]` for `K` terms.
#[inline(always)]
fn weighted_sum<const K: usize>(planes: &[&[u8]], factors: &[f32], constant: f32, out: &mut [f32]) {
    let n = out.len();
    let planes: [&[u8]; K] = std::array::from_fn(|k| &planes[k][..n]);
    let factors: [f32; K] = std::array::from_fn(|k| factors[k]);
    for (i, o) in out.iter_mut().enumerate() {
        let mut acc = constant;
        for k in 0..K {
            acc += f32::from(planes[k][i]) * factors[k];
        }
        *o = acc;
    }
}

/// Rounds (to nearest, ties to even) and clamps a 0..255 intensity to a byte; NaN gives 0.
/// The same rounding as the host's built-in effects.
#[inline]
pub fn to_byte(v: f32) -> u8 {
    // A saturating float-to-integer `as` compiles to one scalar conversion per value even in
    // vectorised loops. Clamped first (the comparisons also send NaN to 0), v + 2^23 is a float
    // whose last place is worth 1, so its low mantissa byte is the rounded value.
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < 255.0 { v } else { 255.0 };
    (v + 8_388_608.0).to_bits() as u8
}
