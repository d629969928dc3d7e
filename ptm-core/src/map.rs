//! The reflectance map: quantised, planar coefficient data for W × H pixels.

use std::sync::{Arc, OnceLock};

use serde::{Deserialize, Serialize};

use crate::{Basis, Light, ModelError, NormalMap, SampledBasis, Weights};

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

/// Scale and bias of every coefficient plane, as the file stores them.
///
/// Most formats (HP PTM, .rti, .hsh) give one scale and bias per term that every colour channel
/// shares; the Relight web format gives one per plane (colour channel × term). Both are kept as
/// they are, so that reading never quantises again and writers reproduce the numbers exactly.
/// `scale` and `bias` are channel-major: `channels() × terms()` values, with `channels() == 1`
/// when every channel shares them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantisation {
    /// Which formula the numbers belong to.
    pub convention: QuantConvention,
    scale: Vec<f32>,
    bias: Vec<f32>,
    channels: usize,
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
    /// PTM scale and bias, one per term shared by every channel: value = (byte − bias) · scale.
    pub fn ptm(scale: Vec<f32>, bias: Vec<f32>) -> Self {
        Self { convention: QuantConvention::PtmScaleBias, scale, bias, channels: 1 }
    }

    /// HSH scale and bias, one per term shared by every channel: value = (byte / 255 · scale +
    /// bias) on the 0..1 scale.
    pub fn unit(scale: Vec<f32>, bias: Vec<f32>) -> Self {
        Self { convention: QuantConvention::UnitScaleBias, scale, bias, channels: 1 }
    }

    /// One scale and bias per plane: `channels` runs of one value per term, channel-major.
    /// When every channel has the same numbers the result is the shared form, so equal
    /// quantisations compare equal however they were built. `channels` of 0 is taken as 1.
    pub fn per_plane(convention: QuantConvention, channels: usize, scale: Vec<f32>, bias: Vec<f32>) -> Self {
        let channels = channels.max(1);
        let terms = scale.len() / channels;
        let shared = scale.len().is_multiple_of(channels)
            && bias.len() == scale.len()
            && (1..channels)
                .all(|c| scale[c * terms..][..terms] == scale[..terms] && bias[c * terms..][..terms] == bias[..terms]);
        if shared {
            let (mut scale, mut bias) = (scale, bias);
            scale.truncate(terms);
            bias.truncate(terms);
            Self { convention, scale, bias, channels: 1 }
        } else {
            Self { convention, scale, bias, channels }
        }
    }

    /// The number of terms per channel.
    pub fn terms(&self) -> usize {
        self.scale.len() / self.channels
    }

    /// How many channels have numbers of their own: 1 when every channel shares them.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Whether every colour channel shares one scale and bias per term (what PTM, .rti and
    /// .hsh files can hold).
    pub fn is_shared(&self) -> bool {
        self.channels == 1
    }

    /// The first plane index of `channel`'s numbers (channel 0's for a shared quantisation).
    fn start(&self, channel: usize) -> usize {
        if self.channels == 1 { 0 } else { channel.min(self.channels - 1) * self.terms() }
    }

    /// The scales of `channel`, one per term (the shared ones when [`Self::is_shared`]).
    pub fn scale(&self, channel: usize) -> &[f32] {
        &self.scale[self.start(channel)..][..self.terms()]
    }

    /// The biases of `channel`, one per term (the shared ones when [`Self::is_shared`]).
    pub fn bias(&self, channel: usize) -> &[f32] {
        &self.bias[self.start(channel)..][..self.terms()]
    }

    /// Every scale, channel-major (`channels() × terms()` values).
    pub fn all_scales(&self) -> &[f32] {
        &self.scale
    }

    /// Every bias, channel-major (`channels() × terms()` values).
    pub fn all_biases(&self) -> &[f32] {
        &self.bias
    }

    /// The byte → value map of term `term` of coefficient channel `channel`, on the 0..255
    /// intensity scale.
    pub fn affine(&self, channel: usize, term: usize) -> Affine {
        let i = self.start(channel) + term;
        let (s, b) = (self.scale[i], self.bias[i]);
        match self.convention {
            QuantConvention::PtmScaleBias => Affine { mul: s, add: -b * s },
            QuantConvention::UnitScaleBias => Affine { mul: s, add: b * 255.0 },
        }
    }

    /// Folds the light weights into per-term byte factors and one constant for coefficient
    /// channel `channel`: value = Σ byte_k · factor_k + constant. This is what fast renderers use
    /// per frame, once per channel.
    pub fn fold(&self, channel: usize, weights: &Weights) -> FoldedWeights {
        let mut factors = [0.0; crate::MAX_TERMS];
        let mut constant = 0.0;
        for (k, &w) in weights.as_slice().iter().enumerate() {
            let a = self.affine(channel, k);
            factors[k] = a.mul * w;
            constant += a.add * w;
        }
        FoldedWeights { factors, len: weights.as_slice().len(), constant }
    }

    /// [`Self::fold`] for the three colour channels, each with its own weights (as
    /// [`ReflectanceMap::weights`] gives them; LRGB and LUM maps use the first only).
    pub fn fold_channels(&self, weights: &[Weights; 3]) -> [FoldedWeights; 3] {
        [0, 1, 2].map(|c| self.fold(c, &weights[c]))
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
    /// Scale and bias: one per term, or one per plane (see [`Quantisation`]).
    pub quantisation: Quantisation,
    /// `layout.coefficient_channels() × basis.term_count()` planes of width·height bytes, rows
    /// top-down; plane index = channel · terms + term.
    pub coefficients: Vec<Vec<u8>>,
    /// For LRGB: the R, G and B planes (width·height bytes each, top-down); else empty.
    pub albedo: Vec<Vec<u8>>,
    /// Where it came from.
    pub source: SourceInfo,
}

/// `count` planes of `len` zeros, each its own zeroed allocation. `vec![vec![0; len]; count]`
/// instead copies the first plane into every other on one thread, and reading that first plane
/// maps the system's shared zero page into it, so its first writes fault once more and make the
/// system flush the other cores' address caches.
pub fn zeroed_planes<T: Clone + Default>(count: usize, len: usize) -> Vec<Vec<T>> {
    (0..count).map(|_| vec![T::default(); len]).collect()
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
    /// The light weights of a [`Basis::Sampled`] map.
    sampled: Option<Arc<SampledBasis>>,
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
            sampled: self.sampled.clone(),
            normals: self.normals.get().cloned().map(OnceLock::from).unwrap_or_default(),
        }
    }
}

impl ReflectanceMap {
    /// Checks the parts and builds the map. A [`Basis::Sampled`] map needs its light weights:
    /// build it with [`Self::new_sampled`].
    pub fn new(parts: MapParts) -> Result<Self, ModelError> {
        if let Basis::Sampled { .. } = parts.basis {
            return Err(ModelError::Sampled(
                "a sampled basis needs its light weights (ReflectanceMap::new_sampled)".into(),
            ));
        }
        Self::checked(parts, None)
    }

    /// Builds a map of a [`Basis::Sampled`] basis with its light weights. The layout is RGB; the
    /// coefficient planes may be one set shared by the three channels (`terms` planes: the PCA
    /// planes of Relight's `mrgb`, whose channels differ only in their weights) or one set per
    /// channel.
    pub fn new_sampled(parts: MapParts, sampled: SampledBasis) -> Result<Self, ModelError> {
        let Basis::Sampled { terms } = parts.basis else {
            return Err(ModelError::Sampled(format!("{} is not a sampled basis", parts.basis.label())));
        };
        if usize::from(terms) != sampled.terms() || parts.layout != Layout::Rgb {
            return Err(ModelError::Sampled(format!(
                "{} terms in the map, {} in its light weights; layout {} (RGB needed)",
                terms,
                sampled.terms(),
                parts.layout.name()
            )));
        }
        Self::checked(parts, Some(Arc::new(sampled)))
    }

    fn checked(parts: MapParts, sampled: Option<Arc<SampledBasis>>) -> Result<Self, ModelError> {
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
        let channels = layout.coefficient_channels();
        let q = &quantisation;
        let planes_given = if q.channels == 1 { terms } else { channels * terms };
        if q.scale.len() != planes_given || q.bias.len() != planes_given || !(q.channels == 1 || q.channels == channels)
        {
            return Err(ModelError::QuantisationLength {
                expected: planes_given,
                scale: quantisation.scale.len(),
                bias: quantisation.bias.len(),
            });
        }
        if let Some(k) = (0..q.channels * terms).find(|&i| {
            let a = quantisation.affine(i / terms, i % terms);
            !a.mul.is_finite() || !a.add.is_finite()
        }) {
            return Err(ModelError::NonFiniteQuantisation { term: k % terms });
        }
        let expected_planes = layout.coefficient_channels() * terms;
        let shared_planes = sampled.is_some() && coefficients.len() == terms;
        if coefficients.len() != expected_planes && !shared_planes {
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
        Ok(Self {
            width,
            height,
            basis,
            layout,
            quantisation,
            coefficients,
            albedo,
            source,
            sampled,
            normals: OnceLock::new(),
        })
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

    /// Scale and bias of every plane (one per term when the channels share them).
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
    /// (The channels of a sampled map may share one set of planes.)
    // `#[inline]`: the render loops ask for planes once per span, from another crate, and the
    // call (not inlined without it) measured 3 % of a frame of a 512² LRGB map under `perf`.
    #[inline]
    pub fn plane(&self, channel: usize, term: usize) -> &[u8] {
        &self.channel_planes(channel)[term]
    }

    /// The planes of coefficient channel `channel`, one per term: its own, or the one set the
    /// channels of a sampled map share. Taking a channel's planes at once spares a per-plane
    /// lookup in loops that read every plane of a span.
    #[inline]
    pub fn channel_planes(&self, channel: usize) -> &[Vec<u8>] {
        let terms = self.basis.term_count();
        let channel = if self.coefficients.len() == terms { 0 } else { channel };
        &self.coefficients[channel * terms..(channel + 1) * terms]
    }

    /// The light weights of a [`Basis::Sampled`] map.
    pub fn sampled(&self) -> Option<&SampledBasis> {
        self.sampled.as_deref()
    }

    /// Replaces how a sampled map blends its sample lights (Relight's Gaussian or OpenLIME's
    /// adaptive RBF); other maps are unchanged.
    pub fn set_interpolation(&mut self, interpolation: crate::Interpolation) {
        if let Some(s) = &self.sampled {
            self.sampled = Some(Arc::new((**s).clone().with_interpolation(interpolation)));
        }
    }

    /// All coefficient planes, channel-major (index = channel · terms + term; a sampled map
    /// whose channels share their planes has `terms` of them).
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

    /// Decomposes the map into its parts (for writers and converters). The light weights of a
    /// sampled map are not among them: take [`Self::sampled`] first.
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

    /// This map with one scale and bias per term shared by every channel, as PTM, .rti and .hsh
    /// files need: the map itself when it already is, else a copy whose planes are quantised
    /// again over the union of the channels' ranges (at most half a step of error per term).
    pub fn with_shared_quantisation(&self) -> std::borrow::Cow<'_, ReflectanceMap> {
        if self.quantisation.is_shared() {
            return std::borrow::Cow::Borrowed(self);
        }
        let terms = self.basis.term_count();
        let channels = self.layout.coefficient_channels();
        let mut coefficients = self.coefficients.clone();
        let mut affines = Vec::with_capacity(terms);
        for term in 0..terms {
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for c in 0..channels {
                let a = self.quantisation.affine(c, term);
                let plane = &self.coefficients[c * terms + term];
                let (bmin, bmax) = plane.iter().fold((255u8, 0u8), |(l, h), &b| (l.min(b), h.max(b)));
                for v in [a.apply(bmin), a.apply(bmax)] {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            // A constant term keeps a nonzero step so that the PTM form (bias = −add / mul) exists.
            let target = Affine { mul: ((hi - lo) / 255.0).max(f32::MIN_POSITIVE.sqrt()), add: lo };
            for c in 0..channels {
                let from = self.quantisation.affine(c, term);
                let lut: [u8; 256] = std::array::from_fn(|b| {
                    ((from.apply(b as u8) - target.add) / target.mul).round().clamp(0.0, 255.0) as u8
                });
                for b in coefficients[c * terms + term].iter_mut() {
                    *b = lut[usize::from(*b)];
                }
            }
            affines.push(target);
        }
        let scale = affines.iter().map(|a| a.mul).collect();
        let quantisation = match self.quantisation.convention {
            QuantConvention::PtmScaleBias => Quantisation::ptm(scale, affines.iter().map(|a| -a.add / a.mul).collect()),
            QuantConvention::UnitScaleBias => {
                Quantisation::unit(scale, affines.iter().map(|a| a.add / 255.0).collect())
            }
        };
        std::borrow::Cow::Owned(Self {
            quantisation,
            coefficients,
            albedo: self.albedo.clone(),
            source: self.source.clone(),
            sampled: self.sampled.clone(),
            normals: OnceLock::new(),
            ..*self
        })
    }

    /// The coefficient values (0..255 intensity scale) of pixel (x, y), channel `channel`.
    /// `out` must hold `basis().term_count()` values. Panics if (x, y) is outside the map.
    pub fn coefficients_at(&self, channel: usize, x: u32, y: u32, out: &mut [f32]) {
        let i = self.index(x, y);
        let terms = self.basis.term_count();
        for (k, o) in out[..terms].iter_mut().enumerate() {
            // `plane`, not an index of its own: a sampled map's channels may share one set of planes.
            *o = self.quantisation.affine(channel, k).apply(self.plane(channel, k)[i]);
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

    /// The basis weights under `light` for each coefficient channel (R, G, B; LRGB and LUM maps
    /// use the first). Renderers take the weights from here rather than from the basis alone,
    /// so that a basis whose weights depend on data of the map works everywhere.
    pub fn weights(&self, light: Light) -> [Weights; 3] {
        match &self.sampled {
            Some(s) => s.weights(light),
            None => [self.basis.weights(light); 3],
        }
    }

    /// The reference (unoptimised) relit colour of pixel (x, y) under a directional light, in
    /// 0..255 floating point, not clamped: LRGB rgb·L/255, RGB per channel, LUM grey
    /// (docs/formats.md §2.2). Renderers must agree with this.
    pub fn evaluate(&self, x: u32, y: u32, light: Light) -> [f32; 3] {
        let weights = self.weights(light);
        let mut c = [0.0f32; crate::MAX_TERMS];
        let mut channel_value = |ch: usize| {
            self.coefficients_at(ch, x, y, &mut c);
            weights[ch].as_slice().iter().zip(&c).map(|(w, a)| w * a).sum::<f32>()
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

    /// [`ReflectanceMap::normals`] with progress and cancel ([`NormalMap::compute_with`]):
    /// `None`, and nothing cached, if `cancel` was set before the computation finished.
    /// Normals computed already are returned at once (with `progress(1.0)`).
    pub fn normals_with(
        &self,
        progress: &(dyn Fn(f32) + Sync),
        cancel: &std::sync::atomic::AtomicBool,
    ) -> Option<&NormalMap> {
        if let Some(normals) = self.normals.get() {
            progress(1.0);
            return Some(normals);
        }
        let computed = NormalMap::compute_with(self, progress, cancel)?;
        Some(self.normals.get_or_init(|| computed))
    }

    /// Whether the normals have been computed already.
    pub fn has_normals(&self) -> bool {
        self.normals.get().is_some()
    }

    /// Drops the cached normals (they are computed again on next use): a benchmark measuring
    /// each effect from a freshly opened map, or a host short of memory.
    pub fn forget_normals(&mut self) {
        self.normals.take();
    }

    /// Row-major index of (x, y).
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        assert!(x < self.width && y < self.height, "pixel ({x}, {y}) outside {}×{}", self.width, self.height);
        y as usize * self.width as usize + x as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 × 1 RGB map of one PTM term (the constant a5 only matters overhead) whose channels
    /// have their own scale and bias.
    fn per_plane_map() -> ReflectanceMap {
        let terms = 6;
        let scale: Vec<f32> = (0..3 * terms).map(|i| 0.5 + i as f32 * 0.1).collect();
        let bias: Vec<f32> = (0..3 * terms).map(|i| i as f32 * 3.0).collect();
        ReflectanceMap::new(MapParts {
            width: 2,
            height: 1,
            basis: Basis::Ptm,
            layout: Layout::Rgb,
            quantisation: Quantisation::per_plane(QuantConvention::PtmScaleBias, 3, scale, bias),
            coefficients: (0..3 * terms).map(|i| vec![(i * 13) as u8, 200 - i as u8]).collect(),
            albedo: Vec::new(),
            source: SourceInfo::default(),
        })
        .unwrap()
    }

    #[test]
    fn equal_channels_collapse_to_the_shared_form() {
        let q = Quantisation::per_plane(QuantConvention::UnitScaleBias, 3, [1.0, 2.0].repeat(3), [0.5, 0.0].repeat(3));
        assert_eq!(q, Quantisation::unit(vec![1.0, 2.0], vec![0.5, 0.0]));
        assert!(q.is_shared() && q.terms() == 2);
    }

    #[test]
    fn each_channel_folds_with_its_own_numbers() {
        let map = per_plane_map();
        let q = map.quantisation();
        assert!(!q.is_shared() && q.channels() == 3 && q.terms() == 6);
        let weights = Basis::Ptm.weights(Light::new(0.3, -0.4));
        for c in 0..3 {
            let fold = q.fold(c, &weights);
            for x in 0..2 {
                let i = x as usize;
                // The PTM formula written out: (byte − bias) · scale, per plane.
                let want: f32 = (0..6)
                    .map(|k| {
                        let p = c * 6 + k;
                        (f32::from(map.plane(c, k)[i]) - q.all_biases()[p]) * q.all_scales()[p] * weights.as_slice()[k]
                    })
                    .sum();
                let got = fold.evaluate((0..6).map(|k| map.plane(c, k)[i]));
                assert!((got - want).abs() < 1e-2, "channel {c}: {got} vs {want}");
                assert!((map.evaluate(x, 0, Light::new(0.3, -0.4))[c] - want).abs() < 1e-2);
            }
        }
    }

    #[test]
    fn shared_copy_is_within_half_a_step() {
        let map = per_plane_map();
        let shared = map.with_shared_quantisation();
        assert!(shared.quantisation().is_shared());
        let mut a = [0.0; crate::MAX_TERMS];
        let mut b = [0.0; crate::MAX_TERMS];
        for c in 0..3 {
            for x in 0..2 {
                map.coefficients_at(c, x, 0, &mut a);
                shared.coefficients_at(c, x, 0, &mut b);
                for k in 0..6 {
                    let step = shared.quantisation().affine(0, k).mul;
                    assert!((a[k] - b[k]).abs() <= step / 2.0 + 1e-3, "channel {c} term {k}: {} vs {}", a[k], b[k]);
                }
            }
        }
    }
}
