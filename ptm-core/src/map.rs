//! The reflectance map: quantised, planar coefficient data for W × H pixels.

use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use crate::{Basis, Light, ModelError, NormalMap, Weights};

/// How the colour of a pixel is represented.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Layout {
    /// One luminance function per pixel plus an unscaled RGB colour: out = rgb · L / 255.
    Lrgb,
    /// One function per colour channel (R, G, B), each with its own coefficients.
    Rgb,
    /// One luminance function and no colour: grey output.
    Lum,
}

impl Layout {
    /// How many coefficient sets each pixel has (1 for LRGB and LUM, 3 for RGB).
    pub const fn coefficient_channels(self) -> usize {
        match self {
            Layout::Rgb => 3,
            Layout::Lrgb | Layout::Lum => 1,
        }
    }

    /// Whether the map carries per-pixel RGB colour planes besides the coefficients.
    pub const fn has_albedo(self) -> bool {
        matches!(self, Layout::Lrgb)
    }

    /// "LRGB", "RGB" or "LUM".
    pub const fn name(self) -> &'static str {
        match self {
            Layout::Lrgb => "LRGB",
            Layout::Rgb => "RGB",
            Layout::Lum => "LUM",
        }
    }
}

/// How stored bytes map to coefficient values. The file's own numbers are kept, so that writers
/// reproduce them exactly; [`Quantisation::affine`] gives the value on the 0..255 intensity scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum QuantConvention {
    /// HP PTM: value = (byte − bias) · scale (docs/formats.md §1.3).
    PtmScaleBias,
    /// Universal RTI / HSH: value = (byte / 255 · scale + bias) · 255 (docs/formats.md §3.2).
    UnitScaleBias,
}

/// Per-term scale and bias, shared by all colour channels, as the file stores them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantisation {
    /// Which formula the numbers belong to.
    pub convention: QuantConvention,
    /// One scale per term.
    pub scale: Vec<f32>,
    /// One bias per term.
    pub bias: Vec<f32>,
}

/// value = byte · `mul` + `add`, on the 0..255 intensity scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    /// Factor on the stored byte.
    pub mul: f32,
    /// Offset after the factor.
    pub add: f32,
}

impl Affine {
    /// The coefficient value of a stored byte.
    #[inline]
    pub fn apply(self, byte: u8) -> f32 {
        f32::from(byte) * self.mul + self.add
    }
}

impl Quantisation {
    /// PTM scale and bias: value = (byte − bias) · scale.
    pub fn ptm(scale: Vec<f32>, bias: Vec<f32>) -> Self {
        Self { convention: QuantConvention::PtmScaleBias, scale, bias }
    }

    /// HSH scale and bias: value = (byte / 255 · scale + bias) on the 0..1 scale.
    pub fn unit(scale: Vec<f32>, bias: Vec<f32>) -> Self {
        Self { convention: QuantConvention::UnitScaleBias, scale, bias }
    }

    /// The number of terms described.
    pub fn len(&self) -> usize {
        self.scale.len()
    }

    /// Whether there are no terms.
    pub fn is_empty(&self) -> bool {
        self.scale.is_empty()
    }

    /// The byte → value map of term `k`, on the 0..255 intensity scale.
    pub fn affine(&self, k: usize) -> Affine {
        let (s, b) = (self.scale[k], self.bias[k]);
        match self.convention {
            QuantConvention::PtmScaleBias => Affine { mul: s, add: -b * s },
            QuantConvention::UnitScaleBias => Affine { mul: s, add: b * 255.0 },
        }
    }

    /// Folds the light weights into per-term byte factors and one constant:
    /// value = Σ byte_k · factor_k + constant. This is what fast renderers use per frame.
    pub fn fold(&self, weights: &Weights) -> FoldedWeights {
        let mut factors = [0.0; crate::MAX_TERMS];
        let mut constant = 0.0;
        for (k, &w) in weights.as_slice().iter().enumerate() {
            let a = self.affine(k);
            factors[k] = a.mul * w;
            constant += a.add * w;
        }
        FoldedWeights { factors, len: weights.as_slice().len(), constant }
    }
}

/// Light weights with scale and bias folded in: value = Σ byte_k · factor_k + constant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FoldedWeights {
    factors: [f32; crate::MAX_TERMS],
    len: usize,
    /// The constant part of the value.
    pub constant: f32,
}

impl FoldedWeights {
    /// One factor per term.
    #[inline]
    pub fn factors(&self) -> &[f32] {
        &self.factors[..self.len]
    }

    /// The value for one pixel's stored bytes (one per term).
    #[inline]
    pub fn evaluate(&self, bytes: impl IntoIterator<Item = u8>) -> f32 {
        self.constant + bytes.into_iter().zip(self.factors()).map(|(b, f)| f32::from(b) * f).sum::<f32>()
    }
}

/// Where a map came from: the format and the header facts worth showing (`ptm info`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    /// The format's name, e.g. `PTM_FORMAT_LRGB`.
    pub format: String,
    /// The version string, e.g. `PTM_1.2`.
    pub version: String,
    /// Further header facts as label/value pairs (compression parameters and the like).
    pub details: Vec<(String, String)>,
}

/// Everything needed to build a [`ReflectanceMap`]; checked by [`ReflectanceMap::new`].
#[derive(Clone, Debug)]
pub struct MapParts {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The function family.
    pub basis: Basis,
    /// The colour representation.
    pub layout: Layout,
    /// Scale and bias, one per term.
    pub quantisation: Quantisation,
    /// `layout.coefficient_channels() × basis.term_count()` planes of width·height bytes, rows
    /// top-down; plane index = channel · terms + term.
    pub coefficients: Vec<Vec<u8>>,
    /// For LRGB: the R, G and B planes (width·height bytes each, top-down); else empty.
    pub albedo: Vec<Vec<u8>>,
    /// Where it came from.
    pub source: SourceInfo,
}

/// A relightable image: per-pixel reflectance functions, kept quantised and planar.
///
/// Coefficients stay as the file's bytes with its scale and bias (9 bytes a pixel for an LRGB
/// PTM, 18 for RGB), one plane per coefficient, rows top-down. Surface normals are derived on
/// first use and cached.
#[derive(Debug)]
pub struct ReflectanceMap {
    width: u32,
    height: u32,
    basis: Basis,
    layout: Layout,
    quantisation: Quantisation,
    coefficients: Vec<Vec<u8>>,
    albedo: Vec<Vec<u8>>,
    source: SourceInfo,
    normals: OnceLock<NormalMap>,
}

impl Clone for ReflectanceMap {
    fn clone(&self) -> Self {
        Self {
            width: self.width,
            height: self.height,
            basis: self.basis,
            layout: self.layout,
            quantisation: self.quantisation.clone(),
            coefficients: self.coefficients.clone(),
            albedo: self.albedo.clone(),
            source: self.source.clone(),
            normals: self.normals.get().cloned().map(OnceLock::from).unwrap_or_default(),
        }
    }
}

impl ReflectanceMap {
    /// Checks the parts and builds the map.
    pub fn new(parts: MapParts) -> Result<Self, ModelError> {
        let MapParts { width, height, basis, layout, quantisation, coefficients, albedo, source } = parts;
        if width == 0 || height == 0 {
            return Err(ModelError::EmptySize { width, height });
        }
        if !basis.is_valid() {
            return Err(ModelError::InvalidBasis(basis));
        }
        let pixels = usize::try_from(u64::from(width) * u64::from(height))
            .map_err(|_| ModelError::TooLarge { width, height })?;
        let terms = basis.term_count();
        if quantisation.scale.len() != terms || quantisation.bias.len() != terms {
            return Err(ModelError::QuantisationLength {
                expected: terms,
                scale: quantisation.scale.len(),
                bias: quantisation.bias.len(),
            });
        }
        if let Some(k) = (0..terms).find(|&k| {
            let a = quantisation.affine(k);
            !a.mul.is_finite() || !a.add.is_finite()
        }) {
            return Err(ModelError::NonFiniteQuantisation { term: k });
        }
        let expected_planes = layout.coefficient_channels() * terms;
        if coefficients.len() != expected_planes {
            return Err(ModelError::PlaneCount {
                what: "coefficient",
                expected: expected_planes,
                found: coefficients.len(),
            });
        }
        let expected_albedo = if layout.has_albedo() { 3 } else { 0 };
        if albedo.len() != expected_albedo {
            return Err(ModelError::PlaneCount { what: "colour", expected: expected_albedo, found: albedo.len() });
        }
        if let Some((index, p)) = coefficients.iter().chain(&albedo).enumerate().find(|(_, p)| p.len() != pixels) {
            return Err(ModelError::PlaneSize { index, expected: pixels, found: p.len() });
        }
        Ok(Self { width, height, basis, layout, quantisation, coefficients, albedo, source, normals: OnceLock::new() })
    }

    /// Pixels per row.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// width · height.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The function family.
    pub fn basis(&self) -> Basis {
        self.basis
    }

    /// The colour representation.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Scale and bias, one per term.
    pub fn quantisation(&self) -> &Quantisation {
        &self.quantisation
    }

    /// Where the map came from.
    pub fn source(&self) -> &SourceInfo {
        &self.source
    }

    /// Replaces the source description (readers and converters use it).
    pub fn set_source(&mut self, source: SourceInfo) {
        self.source = source;
    }

    /// The plane of term `term` of coefficient channel `channel`: width·height bytes, top-down.
    pub fn plane(&self, channel: usize, term: usize) -> &[u8] {
        &self.coefficients[channel * self.basis.term_count() + term]
    }

    /// All coefficient planes, channel-major (index = channel · terms + term).
    pub fn planes(&self) -> &[Vec<u8>] {
        &self.coefficients
    }

    /// The R, G, B colour planes of an LRGB map (empty for the other layouts).
    pub fn albedo(&self) -> &[Vec<u8>] {
        &self.albedo
    }

    /// Bytes held for the pixel data (coefficients, colour and, once computed, normals).
    pub fn bytes_in_memory(&self) -> usize {
        let planes: usize = self.coefficients.iter().chain(&self.albedo).map(Vec::len).sum();
        planes + self.normals.get().map_or(0, NormalMap::bytes_in_memory)
    }

    /// Decomposes the map into its parts (for writers and converters).
    pub fn into_parts(self) -> MapParts {
        MapParts {
            width: self.width,
            height: self.height,
            basis: self.basis,
            layout: self.layout,
            quantisation: self.quantisation,
            coefficients: self.coefficients,
            albedo: self.albedo,
            source: self.source,
        }
    }

    /// The coefficient values (0..255 intensity scale) of pixel (x, y), channel `channel`.
    /// `out` must hold `basis().term_count()` values. Panics if (x, y) is outside the map.
    pub fn coefficients_at(&self, channel: usize, x: u32, y: u32, out: &mut [f32]) {
        let i = self.index(x, y);
        let terms = self.basis.term_count();
        for (k, o) in out[..terms].iter_mut().enumerate() {
            *o = self.quantisation.affine(k).apply(self.coefficients[channel * terms + k][i]);
        }
    }

    /// The R, G, B colour of an LRGB pixel, or white for the other layouts.
    pub fn albedo_at(&self, x: u32, y: u32) -> [u8; 3] {
        if self.albedo.is_empty() {
            return [255; 3];
        }
        let i = self.index(x, y);
        [self.albedo[0][i], self.albedo[1][i], self.albedo[2][i]]
    }

    /// The reference (unoptimised) relit colour of pixel (x, y) under a directional light, in
    /// 0..255 floating point, not clamped: LRGB rgb·L/255, RGB per channel, LUM grey
    /// (docs/formats.md §2.2). Renderers must agree with this.
    pub fn evaluate(&self, x: u32, y: u32, light: Light) -> [f32; 3] {
        let weights = self.basis.weights(light);
        let mut c = [0.0f32; crate::MAX_TERMS];
        let mut channel_value = |ch: usize| {
            self.coefficients_at(ch, x, y, &mut c);
            weights.as_slice().iter().zip(&c).map(|(w, a)| w * a).sum::<f32>()
        };
        match self.layout {
            Layout::Rgb => [channel_value(0), channel_value(1), channel_value(2)],
            Layout::Lum => [channel_value(0); 3],
            Layout::Lrgb => {
                let l = channel_value(0);
                self.albedo_at(x, y).map(|c| f32::from(c) * l / 255.0)
            }
        }
    }

    /// The surface normals, computed on first use (docs/formats.md §2.3 and §3.3) and cached.
    pub fn normals(&self) -> &NormalMap {
        self.normals.get_or_init(|| NormalMap::compute(self))
    }

    /// Whether the normals have been computed already.
    pub fn has_normals(&self) -> bool {
        self.normals.get().is_some()
    }

    /// Row-major index of (x, y).
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        assert!(x < self.width && y < self.height, "pixel ({x}, {y}) outside {}×{}", self.width, self.height);
        y as usize * self.width as usize + x as usize
    }
}
