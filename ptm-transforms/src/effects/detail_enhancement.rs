//! Multi-light detail enhancement: the detail of the surface as the sharpest of many lights
//! shows it, laid over the shading of the current light (after Fattal, Agrawala and
//! Rusinkiewicz, "Multiscale Shape and Detail Enhancement from Multi-light Image
//! Collections", SIGGRAPH 2007, and RTIViewer's static and dynamic multi-light modes;
//! docs/annotations.md).
//!
//! The surface is seen under a set of sampled lights s (a ring at one elevation or a
//! hemisphere). Each image I_s = Σ_j W_j(s) P_j (the luminance, or the luma of RGB maps, as a
//! weighted sum of source planes P_j with the weights of the map's own basis, sampled bases
//! included: `Sources`) is split into a base B_s = GF(I_s), a guided filter of radius
//! `scale` whose guide G is the surface under an overhead light, and a detail D_s = I_s − B_s.
//! Per tile, each sampled light gets a score k1·S_s/max S + k2·Y_s/max Y, S a sharpness
//! (energy of the Laplacian or of the Sobel gradient) and Y the mean brightness, as in
//! RTIViewer; the lights scoring at least `threshold`·best are mixed, by score (static) or by
//! score times closeness to the current light (dynamic). The tile mixes are blended
//! bilinearly between tile centres, and the output is B_L + gain · Σ_s α_s D_s for the
//! current light L.
//!
//! Why it is cheap per frame: with a fixed guide the guided filter is linear in its input, so
//! D_s = Σ_j W_j(s) h_j with the high-pass planes h_j = P_j − GF(P_j), computed once per
//! parameter change. The sharpness of a tile is a quadratic form in the light's weights
//! (S = wᵀ Q w, Q summed over the tile's pixels) and its mean brightness is linear, so the
//! scores of every sampled light are known after one pass over the map. A frame is then the
//! directional light plus one weighted sum of the high-pass planes, whose per-pixel weights
//! (gain · Σ_s α_s W(s) − W(L)) are interpolated between tile centres: along a row, between two
//! tile-column centres, two sums with constant weights.
//!
//! Memory: the high-pass planes are kept at 8 bits with a step per row and plane, and built by
//! a guided filter streamed in bands of rows (running column sums over a ring of rows), so a
//! preparation holds the planes it keeps and a few rows per band, never a float plane of the
//! map; what it needs is computed from the dimensions first and refused past
//! [`crate::memory::limit`].

use std::ops::Range;
use std::sync::{Arc, Mutex};

use ptm_core::{Layout, Light, ReflectanceMap, zeroed_planes};

use super::shared::band_threads;
use super::usm::LUMA;
use crate::blur::ColumnMean;
use crate::kernels::{CHUNK, DetailMix, PerPixel, Scratch, Span, SpanKernel, render_spans};
use crate::{Effect, EffectError, EffectInfo, Frame, Locality, ParamDesc, Params, Prepared, blur, memory};

/// Parameter names.
const MODE: &str = "mode";
const SAMPLING: &str = "sampling";
const LIGHTS: &str = "lights";
const ELEVATION: &str = "elevation";
const SCALE: &str = "scale";
const GAIN: &str = "gain";
const TILE: &str = "tile";
const SHARPNESS: &str = "sharpness";
const K1: &str = "k1";
const K2: &str = "k2";
const THRESHOLD: &str = "threshold";
const SPREAD: &str = "spread";

/// The regularisation ε of the guided filter, on the guide's 0..1 scale: edges of the guide
/// with a local standard deviation well above √ε ≈ 0.1 (about 25 grey levels) are kept in the
/// base layer, so that their halo does not enter the detail.
const EPSILON: f32 = 0.01;

/// The effect.
pub struct DetailEnhancement {
    info: EffectInfo,
}

impl DetailEnhancement {
    pub(crate) fn new() -> Self {
        let params = vec![
            ParamDesc::choice(
                MODE,
                "Mode",
                "dynamic: the lights near the current one weigh more, so the detail follows the light; static: the \
                 sharpest lights of each tile, whatever the current light.",
                &["dynamic", "static"],
                0,
            ),
            ParamDesc::choice(
                SAMPLING,
                "Sampling",
                "Where the sampled lights are: a ring at one elevation, or spread over the hemisphere above it.",
                &["ring", "hemisphere"],
                0,
            ),
            ParamDesc::int(LIGHTS, "Lights", "How many lights are sampled.", 4, 64, 16),
            ParamDesc::float(
                ELEVATION,
                "Elevation",
                "Elevation of the ring above the surface in degrees (the lowest one for the hemisphere): low lights rake.",
                5.0,
                60.0,
                1.0,
                25.0,
            ),
            ParamDesc::int(
                SCALE,
                "Detail scale",
                "Radius in pixels of the guided filter that splits base from detail: larger keeps coarser detail.",
                1,
                32,
                4,
            ),
            ParamDesc::float(
                GAIN,
                "Detail gain",
                "How strongly the combined detail is laid over the base.",
                0.0,
                4.0,
                0.1,
                1.5,
            ),
            ParamDesc::int(
                TILE,
                "Tile size",
                "Side in pixels of the tiles that choose their lights (RTIViewer: 8 to 32).",
                8,
                64,
                16,
            ),
            ParamDesc::choice(
                SHARPNESS,
                "Sharpness",
                "The sharpness measure of a tile: energy of the Laplacian, or energy of the Sobel gradient.",
                &["laplacian", "gradient"],
                0,
            ),
            ParamDesc::float(
                K1,
                "Sharpness weight",
                "k1: how much a light's sharpness counts in its score.",
                0.0,
                1.0,
                0.05,
                0.7,
            ),
            ParamDesc::float(
                K2,
                "Brightness weight",
                "k2: how much a light's mean brightness counts in its score.",
                0.0,
                1.0,
                0.05,
                0.3,
            ),
            ParamDesc::float(
                THRESHOLD,
                "Threshold",
                "Lights scoring at least this fraction of a tile's best are mixed into it (1: the best only).",
                0.5,
                1.0,
                0.01,
                0.8,
            ),
            ParamDesc::float(
                SPREAD,
                "Spread",
                "Dynamic mode: angle in degrees over which a sampled light's weight falls by e as it moves away from the \
                 current light.",
                5.0,
                90.0,
                1.0,
                30.0,
            ),
        ];
        Self {
            info: EffectInfo {
                name: "detail-enhancement".into(),
                label: "Multi-light detail enhancement".into(),
                description:
                    "Lays the detail of the surface, as the sharpest of many sampled lights shows it tile by tile, \
                              over the shading of the current light (RTIViewer's static and dynamic multi-light modes)."
                        .into(),
                params,
                follows_light: true,
                needs_normals: false,
                // Each output pixel depends on its own map pixel and on data prepared once per
                // parameter change (the high-pass planes, the tile scores): the neighbourhood
                // work is all in `prepare`, so the host may split the frame's rows.
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for DetailEnhancement {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        Ok(Box::new(PreparedDetail::new(map, params)?))
    }
}

/// The sampled lights: a ring of `count` lights at `elevation`, or `count` lights spread evenly
/// (a Fibonacci spiral, equal areas) over the cap of the hemisphere above `elevation`.
fn sampled_lights(count: usize, elevation_deg: f32, hemisphere: bool) -> Vec<Light> {
    let elevation = elevation_deg.to_radians();
    if !hemisphere {
        return (0..count)
            .map(|i| Light::from_angles(std::f32::consts::TAU * i as f32 / count as f32, elevation))
            .collect();
    }
    let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
    let z0 = elevation.sin();
    (0..count)
        .map(|i| {
            let z = z0 + (1.0 - z0) * (i as f32 + 0.5) / count as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let azimuth = golden * i as f32;
            Light::new(r * azimuth.cos(), r * azimuth.sin())
        })
        .collect()
}

/// One plane of the source: its value is Σ factor · (the value of term `term` in `channel`) over
/// `values`, and its weight under a light is Σ factor · w_{channel, term}(light) over `weights`.
#[derive(Clone, Debug)]
struct SourcePlane {
    term: usize,
    values: Vec<(usize, f32)>,
    weights: Vec<(usize, f32)>,
}

/// The planes whose weighted sum is the source image (the luminance; the luma of RGB maps) under
/// any light: Y(L) = Σ_j W_j(L) · P_j, the weights W_j taken from the map's own weights (the
/// function every renderer uses, [`ReflectanceMap::weights`]). With a formula basis (PTM, HSH,
/// SH) every channel has the same weights, so the luma of each term is one plane. A sampled
/// basis (Relight's RBF or bilinear PCA) weights each colour channel differently: its planes are
/// the channels' own, each weighted by its luma factor times that channel's weight, and one set
/// serves when the three channels share their planes and quantisation.
struct Sources {
    planes: Vec<SourcePlane>,
    /// Per term, the byte → value table of each colour channel (each plane has its own scale
    /// and bias; LRGB and LUM maps repeat their one channel).
    tables: Vec<[[f32; 256]; 3]>,
}

impl Sources {
    fn new(map: &ReflectanceMap) -> Self {
        let terms = map.basis().term_count();
        let q = map.quantisation();
        let channels = map.layout().coefficient_channels();
        let tables = (0..terms)
            .map(|k| {
                [0, 1, 2].map(|c| {
                    let a = q.affine(c.min(channels - 1), k);
                    std::array::from_fn(|b| a.apply(b as u8))
                })
            })
            .collect();
        let one = vec![(0, 1.0)];
        let luma: Vec<(usize, f32)> = LUMA.iter().copied().enumerate().collect();
        let each = |values: &[(usize, f32)], weights: &[(usize, f32)]| {
            (0..terms).map(|term| SourcePlane { term, values: values.to_vec(), weights: weights.to_vec() }).collect()
        };
        let planes = if map.layout() != Layout::Rgb {
            each(&one, &one)
        } else if map.basis().is_formula() {
            each(&luma, &one)
        } else if map.planes().len() == terms && q.is_shared() {
            each(&one, &luma)
        } else {
            (0..3)
                .flat_map(|c| {
                    (0..terms).map(move |term| SourcePlane {
                        term,
                        values: vec![(c, 1.0)],
                        weights: vec![(c, LUMA[c])],
                    })
                })
                .collect()
        };
        Self { planes, tables }
    }

    fn len(&self) -> usize {
        self.planes.len()
    }

    /// The weight of every source plane under `light`.
    fn weights(&self, map: &ReflectanceMap, light: Light) -> Vec<f32> {
        let w = map.weights(light);
        self.planes.iter().map(|p| p.weights.iter().map(|&(c, f)| f * w[c].as_slice()[p.term]).sum()).collect()
    }

    /// Values of source plane `j` for pixels `pixels` of the map, into `out`.
    fn values(&self, map: &ReflectanceMap, j: usize, pixels: Range<usize>, out: &mut [f32]) {
        let p = &self.planes[j];
        let t = &self.tables[p.term];
        out.fill(0.0);
        for &(c, f) in &p.values {
            let table = &t[c];
            for (o, &b) in out.iter_mut().zip(&map.plane(c, p.term)[pixels.clone()]) {
                *o += f * table[usize::from(b)];
            }
        }
    }
}

/// Runs `f` for 0..n, in parallel when the crate may, and collects the results in order.
fn map_indices<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..n).into_par_iter().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    (0..n).map(f).collect()
}

/// The high-pass planes h_j = P_j − GF(P_j) of the source planes, 8 bits a value with a scale
/// per row and plane (value = q · `scale[y · terms + j]`).
///
/// Why 8 bits: a light move reads every plane on top of the map; at 16 bits they were the
/// larger part of a frame's memory traffic, and 8 bits is what the file's own coefficients
/// have. Each row's own step keeps small detail precise (the integration tests bound the
/// output against the float formula).
struct DetailPlanes {
    planes: Vec<Vec<i8>>,
    scale: Vec<f32>,
    terms: usize,
}

/// Below a thousandth of a grey level the "detail" of a row is rounding in the box sums of a
/// flat row: it is kept as none, so flat surfaces stay flat.
const FLAT: f32 = 1e-3;

impl DetailPlanes {
    /// Bytes kept for `terms` planes over a `width × height` map.
    fn bytes_for(width: usize, height: usize, terms: usize) -> usize {
        terms * width * height + height * terms * 4
    }

    /// Bytes one band in flight holds while it streams (the two box stages' rings and rows).
    fn band_bytes(width: usize, radius: usize, terms: usize) -> usize {
        let (first, second) = (2 + 2 * terms, 2 * terms);
        let ring = 2 * radius + 4;
        ((first + second) * ring + 2 + terms) * width * 4
    }

    /// Rows per band: enough bands for every thread, each long enough that the 2·radius rows
    /// above and below it that it reads again stay a small part of its work.
    fn band_rows(height: usize, radius: usize) -> usize {
        let wanted = height.div_ceil(4 * band_threads()).max(16 * radius).max(32);
        wanted.min(height.max(1))
    }

    /// Guided filter of every source plane, with the overhead-lit source as the guide (He, Sun
    /// and Tang, "Guided Image Filtering", 2010: q = mean(a)·G + mean(b) with
    /// a = cov(G, p) / (var(G) + ε) and b = mean(p) − a·mean(G), box means of radius r, edges
    /// repeated). Streamed in bands of rows (in parallel): each band runs two box stages with
    /// running column sums over a ring of rows and quantises its rows as they come out, so no
    /// float plane of the map is ever held.
    fn build(map: &ReflectanceMap, sources: &Sources, radius: usize) -> Self {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let terms = sources.len();
        let mut planes = zeroed_planes::<i8>(terms, w * h);
        let mut scale = vec![0.0f32; h * terms];
        if w == 0 || h == 0 {
            return Self { planes, scale, terms };
        }
        let overhead = sources.weights(map, Light::OVERHEAD);
        let rows = Self::band_rows(h, radius);
        // Each band's slices of every plane and of the scales.
        let mut bands: Vec<BandSlices> =
            scale.chunks_mut(rows * terms).enumerate().map(|(b, s)| (b * rows, Vec::with_capacity(terms), s)).collect();
        for plane in &mut planes {
            for (band, chunk) in bands.iter_mut().zip(plane.chunks_mut(rows * w)) {
                band.1.push(chunk);
            }
        }
        let run = |(y0, mut values, scale): BandSlices| {
            let y1 = (y0 + rows).min(h);
            let mut band = GuidedBand::new(map, sources, &overhead, radius);
            let mut detail = vec![0.0f32; terms * w];
            for y in y0..y1 {
                band.detail_row(y, &mut detail);
                let r = y - y0;
                for (k, (row, out)) in detail.chunks_exact(w).zip(values.iter_mut()).enumerate() {
                    let largest = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                    if largest <= FLAT {
                        continue;
                    }
                    let step = largest / 127.0;
                    scale[r * terms + k] = step;
                    let inv = 1.0 / step;
                    for (q, v) in out[r * w..(r + 1) * w].iter_mut().zip(row) {
                        // Rounds half away from zero as `round` does, without its library call.
                        let v = (v * inv).clamp(-127.0, 127.0);
                        *q = (v + 0.5f32.copysign(v)) as i8;
                    }
                }
            }
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            bands.into_par_iter().for_each(run);
        }
        #[cfg(not(feature = "parallel"))]
        bands.into_iter().for_each(run);
        Self { planes, scale, terms }
    }

    fn bytes_in_memory(&self) -> usize {
        self.planes.iter().map(Vec::len).sum::<usize>() + self.scale.len() * 4
    }
}

/// One band's first row, its rows of every plane and its rows' steps.
type BandSlices<'a> = (usize, Vec<&'a mut [i8]>, &'a mut [f32]);

/// One band's guided filter in flight: the first box stage over the guide G, G², each source
/// plane P_k and G·P_k, the second over a_k and b_k.
struct GuidedBand<'a> {
    map: &'a ReflectanceMap,
    sources: &'a Sources,
    overhead: &'a [f32],
    radius: usize,
    first: ColumnMean,
    second: ColumnMean,
    /// Rows of the guide and the source planes: for the output row, and for the first stage.
    raw: Vec<f32>,
    first_raw: Vec<f32>,
    /// Working room of the row filter, one per stage.
    room: [Vec<f32>; 2],
}

impl<'a> GuidedBand<'a> {
    fn new(map: &'a ReflectanceMap, sources: &'a Sources, overhead: &'a [f32], radius: usize) -> Self {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let terms = sources.len();
        Self {
            map,
            sources,
            overhead,
            radius,
            first: ColumnMean::new((2 + 2 * terms) * w, radius, h),
            second: ColumnMean::new(2 * terms * w, radius, h),
            raw: vec![0.0; (1 + terms) * w],
            first_raw: vec![0.0; (1 + terms) * w],
            room: [vec![0.0; w], vec![0.0; w]],
        }
    }

    /// Row y of the guide (`out[..w]`) and of every source plane (`out[(1 + k)·w..]`).
    fn source_rows(map: &ReflectanceMap, sources: &Sources, overhead: &[f32], y: usize, out: &mut [f32]) {
        let w = map.width() as usize;
        let (guide, values) = out.split_at_mut(w);
        guide.fill(0.0);
        for (k, (row, &wk)) in values.chunks_exact_mut(w).zip(overhead).enumerate() {
            sources.values(map, k, y * w..(y + 1) * w, row);
            let wk = wk / 255.0;
            guide.iter_mut().zip(row.iter()).for_each(|(g, v)| *g += wk * v);
        }
    }

    /// The high-pass row y of every source plane, `terms × width` values.
    fn detail_row(&mut self, y: usize, out: &mut [f32]) {
        let Self { map, sources, overhead, radius, first, second, raw, first_raw, room } = self;
        let [first_room, second_room] = room;
        let (map, sources, overhead, radius) = (*map, *sources, *overhead, *radius);
        let w = map.width() as usize;
        let terms = sources.len();
        // First stage, input row j: [G, G², P_k…, G·P_k…], each filtered along the row.
        let mut first_input = |j: usize, row: &mut [f32]| {
            let (guide, rest) = row.split_at_mut(w);
            let (square, rest) = rest.split_at_mut(w);
            let (values, products) = rest.split_at_mut(terms * w);
            Self::source_rows(map, sources, overhead, j, first_raw);
            guide.copy_from_slice(&first_raw[..w]);
            values.copy_from_slice(&first_raw[w..]);
            square.iter_mut().zip(guide.iter()).for_each(|(s, g)| *s = g * g);
            for (p, v) in products.chunks_exact_mut(w).zip(values.chunks_exact(w)) {
                p.iter_mut().zip(v).zip(guide.iter()).for_each(|((p, v), g)| *p = v * g);
            }
            for channel in row.chunks_exact_mut(w) {
                blur::box_row(channel, first_room, radius);
            }
        };
        // Second stage, input row j: [a_k…, b_k…] from the first stage's means at row j.
        let mut second_input = |j: usize, row: &mut [f32]| {
            let means = first.row(j, &mut first_input);
            let (guide_mean, rest) = means.split_at(w);
            let (square_mean, rest) = rest.split_at(w);
            let (value_mean, product_mean) = rest.split_at(terms * w);
            let (a, b) = row.split_at_mut(terms * w);
            for k in 0..terms {
                let range = k * w..(k + 1) * w;
                let (a, b) = (&mut a[range.clone()], &mut b[range.clone()]);
                let (m, pm) = (&value_mean[range.clone()], &product_mean[range]);
                for i in 0..w {
                    let (gm, sm) = (guide_mean[i], square_mean[i]);
                    let inv = 1.0 / ((sm - gm * gm).max(0.0) + EPSILON);
                    a[i] = (pm[i] - gm * m[i]) * inv;
                    b[i] = m[i] - a[i] * gm;
                }
            }
            for channel in row.chunks_exact_mut(w) {
                blur::box_row(channel, second_room, radius);
            }
        };
        let means = second.row(y, &mut second_input);
        Self::source_rows(map, sources, overhead, y, raw);
        let (guide, values) = raw.split_at(w);
        let (a, b) = means.split_at(terms * w);
        for (k, out) in out.chunks_exact_mut(w).enumerate() {
            let range = k * w..(k + 1) * w;
            let (v, a, b) = (&values[range.clone()], &a[range.clone()], &b[range]);
            for i in 0..w {
                out[i] = v[i] - (a[i] * guide[i] + b[i]);
            }
        }
    }
}

/// The grid of tiles and the per-pixel blend between tile centres.
#[derive(Clone, Copy, Debug)]
struct Tiles {
    size: usize,
    columns: usize,
    rows: usize,
}

impl Tiles {
    fn new(map: &ReflectanceMap, size: usize) -> Self {
        Self { size, columns: (map.width() as usize).div_ceil(size), rows: (map.height() as usize).div_ceil(size) }
    }

    /// The tiles whose centres bracket map coordinate `at` along an axis of `count` tiles, and the
    /// weight of the second (0 at the first centre, 1 at the second; clamped outside).
    #[inline(always)]
    fn bracket(&self, at: u32, count: usize) -> (usize, usize, f32) {
        let t = (at as f32 + 0.5) / self.size as f32 - 0.5;
        let first = (t.max(0.0) as usize).min(count - 1);
        let second = (first + 1).min(count - 1);
        (first, second, (t - first as f32).clamp(0.0, 1.0))
    }
}

/// Per tile, the sums that score any light: the sharpness as a quadratic form in the light's
/// weights (upper triangle of Q, row by row) and the mean of each source plane's values.
///
/// Row by row: each term's Laplacian (or Sobel pair) of the row is one pass over contiguous
/// values, then every tile adds the dot products of its pieces of those rows, so that the
/// work vectorises instead of reading each pixel's neighbours through clamped indices.
fn tile_statistics(map: &ReflectanceMap, sources: &Sources, tiles: Tiles, gradient: bool) -> Vec<(Vec<f32>, Vec<f32>)> {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let terms = sources.len();
    let pairs = terms * (terms + 1) / 2;
    let derivatives = if gradient { 2 } else { 1 };
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let bands = map_indices(tiles.rows, |ty| {
        let (y0, y1) = (ty * tiles.size, ((ty + 1) * tiles.size).min(h));
        // Source rows y0 − 1 ..= y1 (clamped at the map's edges), term by term.
        let first = y0.saturating_sub(1);
        let last = (y1 + 1).min(h);
        let band_rows = last - first;
        let mut values = vec![0.0f32; terms * band_rows * w];
        for (k, plane) in values.chunks_exact_mut(band_rows * w).enumerate() {
            sources.values(map, k, first * w..last * w, plane);
        }
        let row = |k: usize, y: usize| &values[(k * band_rows + y - first) * w..][..w];
        let mut out = vec![(vec![0.0f32; pairs], vec![0.0f32; terms]); tiles.columns];
        // Per derivative and term, its values along the current row.
        let mut d = vec![0.0f32; derivatives * terms * w];
        let mut column = vec![0.0f32; w];
        for y in y0..y1 {
            let (up, down) = (y.saturating_sub(1), (y + 1).min(h - 1));
            for k in 0..terms {
                let (u, c, n) = (row(k, up), row(k, y), row(k, down));
                let x = |i: isize| i.clamp(0, w as isize - 1) as usize;
                if gradient {
                    // Sobel: x from the columns' [1 2 1] sums, y from the [1 2 1] of the rows' difference.
                    column.iter_mut().enumerate().for_each(|(i, s)| *s = u[i] + 2.0 * c[i] + n[i]);
                    let (dx, dy) = d.split_at_mut(terms * w);
                    for (i, o) in dx[k * w..(k + 1) * w].iter_mut().enumerate() {
                        let i = i as isize;
                        *o = column[x(i + 1)] - column[x(i - 1)];
                    }
                    column.iter_mut().enumerate().for_each(|(i, s)| *s = n[i] - u[i]);
                    for (i, o) in dy[k * w..(k + 1) * w].iter_mut().enumerate() {
                        let i = i as isize;
                        *o = column[x(i - 1)] + 2.0 * column[x(i)] + column[x(i + 1)];
                    }
                } else {
                    let out = &mut d[k * w..(k + 1) * w];
                    for (i, o) in out.iter_mut().enumerate().take(w.saturating_sub(1)).skip(1) {
                        *o = c[i - 1] + c[i + 1] + u[i] + n[i] - 4.0 * c[i];
                    }
                    for i in [0, w - 1] {
                        let i = i as isize;
                        let j = i as usize;
                        out[j] = c[x(i - 1)] + c[x(i + 1)] + u[j] + n[j] - 4.0 * c[j];
                    }
                }
            }
            for (tx, (q, m)) in out.iter_mut().enumerate() {
                let xs = tx * tiles.size..((tx + 1) * tiles.size).min(w);
                for (k, m) in m.iter_mut().enumerate() {
                    *m += row(k, y)[xs.clone()].iter().sum::<f32>();
                }
                let piece = |dv: usize, k: usize| &d[(dv * terms + k) * w..][xs.clone()];
                let mut e = 0;
                for i in 0..terms {
                    for j in i..terms {
                        for dv in 0..derivatives {
                            q[e] += piece(dv, i).iter().zip(piece(dv, j)).map(|(a, b)| a * b).sum::<f32>();
                        }
                        e += 1;
                    }
                }
            }
        }
        for (tx, (_, m)) in out.iter_mut().enumerate() {
            let count = ((y1 - y0) * (((tx + 1) * tiles.size).min(w) - tx * tiles.size)) as f32;
            m.iter_mut().for_each(|v| *v /= count);
        }
        out
    });
    bands.into_iter().flatten().collect()
}

/// The scores of every sampled light in every tile: k1·S/max S + k2·Y/max Y (RTIViewer's
/// value), `lights` entries per tile.
fn tile_scores(stats: &[(Vec<f32>, Vec<f32>)], weights: &[Vec<f32>], k1: f32, k2: f32) -> Vec<f32> {
    let terms = weights.first().map_or(0, Vec::len);
    let mut scores = Vec::with_capacity(stats.len() * weights.len());
    let mut sharp = vec![0.0f32; weights.len()];
    let mut bright = vec![0.0f32; weights.len()];
    for (q, m) in stats {
        for ((s, y), w) in sharp.iter_mut().zip(&mut bright).zip(weights) {
            let mut e = 0;
            let mut sum = 0.0;
            for i in 0..terms {
                for j in i..terms {
                    sum += if i == j { 1.0 } else { 2.0 } * q[e] * w[i] * w[j];
                    e += 1;
                }
            }
            *s = sum.max(0.0);
            *y = m.iter().zip(w).map(|(m, w)| m * w).sum();
        }
        let ratio = |v: f32, max: f32| if max > 0.0 { v / max } else { 0.0 };
        let max_s = sharp.iter().fold(0.0f32, |a, &b| a.max(b));
        let max_y = bright.iter().fold(0.0f32, |a, &b| a.max(b));
        scores.extend(sharp.iter().zip(&bright).map(|(&s, &y)| k1 * ratio(s, max_s) + k2 * ratio(y, max_y)));
    }
    scores
}

struct PreparedDetail {
    map: Arc<ReflectanceMap>,
    sources: Sources,
    detail: DetailPlanes,
    tiles: Tiles,
    /// The sampled lights' directions and basis weights.
    lights: Vec<([f32; 3], Vec<f32>)>,
    /// Per tile, row by row, the sampled lights it mixes and their scores ([`Self::choose`]).
    chosen: Vec<(u16, f32)>,
    chosen_start: Vec<u32>,
    /// Per map column, the first of the two tile columns whose centres bracket it, and the
    /// blend towards the second ([`Tiles::bracket`]): the same for every row and frame.
    x_column: Vec<u32>,
    x_blend: Vec<f32>,
    /// Per tile column c, the first map column whose bracket starts past c (the end of the
    /// run of pixels between the centres of c and c + 1).
    column_end: Vec<u32>,
    dynamic: bool,
    gain: f32,
    spread: f32,
    /// The tile weights of the last light rendered: the host renders a frame's row bands
    /// concurrently, and they share one computation.
    last: Mutex<Option<(Light, Arc<Vec<f32>>)>>,
}

impl PreparedDetail {
    /// Bytes a preparation on `map` allocates beyond it: the planes it keeps and, per thread,
    /// the rows of the band it streams (or of the tile row it scores, whichever is larger).
    fn bytes_needed((w, h): (usize, usize), terms: usize, tile: usize, radius: usize) -> u64 {
        let tiles = Tiles { size: tile, columns: w.div_ceil(tile), rows: h.div_ceil(tile) };
        let kept = DetailPlanes::bytes_for(w, h, terms) + tiles.columns * tiles.rows * 4 * (terms + 64) + w * 16;
        let pairs = terms * (terms + 1) / 2;
        let scoring = (terms * (tiles.size + 2) * w + tiles.columns * (pairs + terms)) * 4;
        let streaming = DetailPlanes::band_bytes(w, radius, terms).max(scoring);
        (kept + band_threads() * streaming) as u64
    }

    fn new(map: &Arc<ReflectanceMap>, params: &Params) -> Result<Self, EffectError> {
        let sources = Sources::new(map);
        let tiles = Tiles::new(map, params.int(TILE).max(1) as usize);
        let radius = params.int(SCALE).max(1) as usize;
        memory::check(
            "detail-enhancement",
            "high-pass planes",
            Self::bytes_needed((map.width() as usize, map.height() as usize), sources.len(), tiles.size, radius),
        )?;
        let lights = sampled_lights(
            params.int(LIGHTS).max(1) as usize,
            params.float(ELEVATION),
            params.text(SAMPLING) == "hemisphere",
        );
        let weights: Vec<Vec<f32>> = lights.iter().map(|&l| sources.weights(map, l)).collect();
        let stats = tile_statistics(map, &sources, tiles, params.text(SHARPNESS) == "gradient");
        let scores = tile_scores(&stats, &weights, params.float(K1), params.float(K2));
        drop(stats);
        let (chosen, chosen_start) = Self::choose(&scores, lights.len(), params.float(THRESHOLD));
        drop(scores);
        let x_column: Vec<u32> = (0..map.width()).map(|x| tiles.bracket(x, tiles.columns).0 as u32).collect();
        let mut column_end = vec![map.width(); tiles.columns];
        for (x, pair) in x_column.windows(2).enumerate() {
            for c in pair[0]..pair[1] {
                column_end[c as usize] = x as u32 + 1;
            }
        }
        Ok(Self {
            map: Arc::clone(map),
            detail: DetailPlanes::build(map, &sources, radius),
            sources,
            x_column,
            x_blend: (0..map.width()).map(|x| tiles.bracket(x, tiles.columns).2).collect(),
            column_end,
            tiles,
            lights: lights.iter().map(|l| l.direction()).zip(weights).collect(),
            chosen,
            chosen_start,
            dynamic: params.text(MODE) == "dynamic",
            gain: params.float(GAIN),
            spread: params.float(SPREAD).to_radians(),
            last: Mutex::new(None),
        })
    }

    /// Per tile, one weight per high-pass plane: gain · Σ_s α_s W(s) − W(light).
    fn tile_weights(&self, light: Light) -> Vec<f32> {
        let terms = self.detail.terms;
        let current = self.sources.weights(&self.map, light);
        let n = self.lights.len();
        // Closeness of each sampled light to the current one, relative to the closest, so that
        // the largest is 1 and a narrow spread cannot make them all vanish.
        let closeness: Vec<f32> = if self.dynamic {
            let l = light.direction();
            let angles: Vec<f32> = self
                .lights
                .iter()
                .map(|(d, _)| (d[0] * l[0] + d[1] * l[1] + d[2] * l[2]).clamp(-1.0, 1.0).acos())
                .collect();
            let nearest = angles.iter().fold(f32::INFINITY, |a, &b| a.min(b));
            angles.iter().map(|a| (-(a * a - nearest * nearest) / (self.spread * self.spread)).exp()).collect()
        } else {
            vec![1.0; n]
        };
        let tiles = self.chosen_start.len().saturating_sub(1);
        let mut out = vec![0.0f32; tiles * terms];
        for (tile, mix) in out.chunks_exact_mut(terms.max(1)).enumerate() {
            let chosen = &self.chosen[self.chosen_start[tile] as usize..self.chosen_start[tile + 1] as usize];
            let mut total = 0.0;
            for &(light, score) in chosen {
                let alpha = closeness[usize::from(light)] * score;
                total += alpha;
                mix.iter_mut().zip(&self.lights[usize::from(light)].1).for_each(|(m, w)| *m += alpha * w);
            }
            let inv = if total > 0.0 { self.gain / total } else { 0.0 };
            mix.iter_mut().zip(&current).for_each(|(m, c)| *m = *m * inv - c);
        }
        out
    }

    /// Per tile, the sampled lights that score at least `threshold` · its best, with their
    /// scores (1 each where every score is 0: a tile with no detail and no light mixes all
    /// lights alike), in `chosen`; tile t's are `chosen[start[t]..start[t + 1]]`. They do not
    /// depend on the current light, so a frame only weighs them.
    fn choose(scores: &[f32], lights: usize, threshold: f32) -> (Vec<(u16, f32)>, Vec<u32>) {
        let mut chosen = Vec::new();
        let mut start = vec![0u32];
        for scores in scores.chunks_exact(lights.max(1)) {
            let best = scores.iter().fold(0.0f32, |a, &b| a.max(b));
            let floor = threshold * best;
            for (light, &score) in scores.iter().enumerate() {
                if score >= floor {
                    chosen.push((light as u16, if best > 0.0 { score } else { 1.0 }));
                }
            }
            start.push(chosen.len() as u32);
        }
        (chosen, start)
    }

    fn cached_tile_weights(&self, light: Light) -> Arc<Vec<f32>> {
        // A poisoned lock only means another band panicked; the cache is still consistent.
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        match &*last {
            Some((l, weights)) if *l == light => Arc::clone(weights),
            _ => {
                let weights = Arc::new(self.tile_weights(light));
                *last = Some((light, Arc::clone(&weights)));
                weights
            }
        }
    }
}

impl Prepared for PreparedDetail {
    fn render(&self, frame: &Frame, rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let map = &*self.map;
        let kernel = DetailKernel {
            map,
            weights: map.quantisation().fold_channels(&map.weights(frame.light)),
            prepared: self,
            tile_weights: self.cached_tile_weights(frame.light),
            band: None,
            top: Vec::new(),
            towards: Vec::new(),
            row: None,
            row_left: Vec::new(),
            row_across: Vec::new(),
            scratch: Scratch::default(),
            gather: vec![[0; CHUNK]; self.detail.terms],
            blend: [0.0; CHUNK],
            delta: [0.0; CHUNK],
        };
        render_spans(map.width(), &frame.region, rows, out, kernel);
        Ok(())
    }

    fn bytes_in_memory(&self) -> usize {
        self.detail.bytes_in_memory()
            + self.chosen.len() * 8
            + (self.chosen_start.len() + self.x_column.len() * 3 + self.column_end.len()) * 4
    }
}

struct DetailKernel<'a> {
    map: &'a ReflectanceMap,
    weights: [ptm_core::FoldedWeights; 3],
    prepared: &'a PreparedDetail,
    tile_weights: Arc<Vec<f32>>,
    /// The tile row whose centre is at or above the current output rows (the band between
    /// two tile-row centres), whose weights `top` and `towards` hold.
    band: Option<usize>,
    /// Per plane and tile column (`[k · columns + c]`), the weight at the band's upper
    /// tile-row centre.
    top: Vec<f32>,
    /// The same at the lower centre, minus `top`: the weight of a row a fraction f down the
    /// band is top + f · towards.
    towards: Vec<f32>,
    /// The map row whose weights `row_left` holds: per plane and tile column
    /// (`[k · columns + c]`), the weight on this row at the column's centre times the plane's
    /// step on this row. A row's spans share them.
    row: Option<u32>,
    row_left: Vec<f32>,
    /// Per tile column, the step of each plane's weight from its centre to the next's.
    row_across: Vec<f32>,
    scratch: Scratch,
    /// The span's values of each high-pass plane when the region is reduced.
    gather: Vec<[i8; CHUNK]>,
    /// The span's blend between tile-column centres when the region is reduced.
    blend: [f32; CHUNK],
    delta: [f32; CHUNK],
}

impl DetailKernel<'_> {
    /// The per-tile-column weights of the band between tile-row centres `first` and `second`.
    fn prepare_band(&mut self, first: usize, second: usize) {
        let p = self.prepared;
        let (terms, columns) = (p.detail.terms, p.tiles.columns);
        self.top.resize(terms * columns, 0.0);
        self.towards.resize(terms * columns, 0.0);
        let upper = &self.tile_weights[first * columns * terms..][..columns * terms];
        let lower = &self.tile_weights[second * columns * terms..][..columns * terms];
        for (c, (upper, lower)) in upper.chunks_exact(terms).zip(lower.chunks_exact(terms)).enumerate() {
            for (k, (&a, &b)) in upper.iter().zip(lower).enumerate() {
                self.top[k * columns + c] = a;
                self.towards[k * columns + c] = b - a;
            }
        }
        self.band = Some(first);
    }

    /// The weights of row `y`, a fraction `f` down its band, with the planes' steps folded in.
    fn prepare_row(&mut self, y: u32, f: f32) {
        let p = self.prepared;
        let (terms, columns) = (p.detail.terms, p.tiles.columns);
        let scale = &p.detail.scale[y as usize * terms..][..terms];
        self.row_left.resize(terms * columns, 0.0);
        self.row_across.resize(terms * columns, 0.0);
        let planes = self.row_left.chunks_exact_mut(columns).zip(self.row_across.chunks_exact_mut(columns));
        let band = self.top.chunks_exact(columns).zip(self.towards.chunks_exact(columns));
        for ((left, across), ((top, towards), &s)) in planes.zip(band.zip(scale)) {
            for ((l, t), d) in left.iter_mut().zip(top).zip(towards) {
                *l = (t + f * d) * s;
            }
            for (a, pair) in across.iter_mut().zip(left.windows(2)) {
                *a = pair[1] - pair[0];
            }
            across[columns - 1] = 0.0;
        }
        self.row = Some(y);
    }
}

/// Where a span's runs between tile-column centres are, and their weights.
#[derive(Clone, Copy)]
struct Runs<'a> {
    /// Per map column, its tile column, and per tile column the end of its run
    /// ([`PreparedDetail::x_column`], [`PreparedDetail::column_end`]).
    x_column: &'a [u32],
    column_end: &'a [u32],
    /// The span's blends between tile-column centres, one per output pixel.
    blend: &'a [f32],
    /// Per plane and tile column, the row's weight at the column's centre (`[k · columns + c]`),
    /// and the step to the next centre's.
    left: &'a [f32],
    across: &'a [f32],
    columns: usize,
}

impl Runs<'_> {
    /// The run of output pixels from `i` on: its end and its tile column.
    #[inline(always)]
    fn run(&self, span: Span, i: usize) -> (usize, usize) {
        let (x0, step) = (span.x as usize, span.step.max(1));
        let c = self.x_column[x0 + i * step] as usize;
        let past = self.column_end[c] as usize - x0;
        // Full resolution needs no division (a run is often only 16 pixels).
        let end = if step == 1 { past } else { past.div_ceil(step) };
        (end.min(span.len), c)
    }
}

/// The detail of a span: between two tile-column centres the weight of plane k is
/// `left_k + t · across_k` (t the pixel's blend), so a run's detail is
/// Σ_k q_k · left_k + t · Σ_k q_k · across_k, two sums whose weights stay in registers over the
/// run. `K` planes, known at compile time for the common counts.
#[inline(always)]
fn span_delta<const K: usize>(
    span: Span,
    (planes, gather): (&[Vec<i8>], &mut [[i8; CHUNK]]),
    runs: Runs,
    out: &mut [f32],
) {
    let n = span.len;
    // Arrays filled by loops, here and below: `array::from_fn` over these closures stayed an
    // outlined call per span and per run (7–10 % of a frame under `perf`).
    let mut h: [&[i8]; K] = [&[]; K];
    for ((h, plane), buf) in h.iter_mut().zip(planes).zip(gather.iter_mut()) {
        *h = &span.read(plane, buf)[..n];
    }
    let (blend, out) = (&runs.blend[..n], &mut out[..n]);
    #[cfg(target_arch = "x86_64")]
    let simd = span.vectors.avx2();
    let mut i = 0;
    while i < n {
        let (end, c) = runs.run(span, i);
        let (mut l, mut d) = ([0.0f32; K], [0.0f32; K]);
        for k in 0..K {
            (l[k], d[k]) = (runs.left[k * runs.columns + c], runs.across[k * runs.columns + c]);
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = simd {
            i = run_avx2(simd, &h, (i, end), (&l, &d), blend, out);
        }
        // Blocks of eight pixels as fixed-size arrays: a run is often only 8 to 32 pixels, too
        // short for the loop vectoriser (which then runs it scalar), while these become one
        // vector each.
        while i + 8 <= end {
            let (mut at, mut across) = ([0.0f32; 8], [0.0f32; 8]);
            for k in 0..K {
                let q: &[i8; 8] = h[k][i..i + 8].try_into().expect("eight pixels");
                for j in 0..8 {
                    let v = f32::from(q[j]);
                    at[j] += v * l[k];
                    across[j] += v * d[k];
                }
            }
            let t: &[f32; 8] = blend[i..i + 8].try_into().expect("eight pixels");
            let sum: [f32; 8] = std::array::from_fn(|j| at[j] + t[j] * across[j]);
            out[i..i + 8].copy_from_slice(&sum);
            i += 8;
        }
        while i < end {
            let (mut at, mut across) = (0.0, 0.0);
            for k in 0..K {
                let v = f32::from(h[k][i]);
                at += v * l[k];
                across += v * d[k];
            }
            out[i] = at + blend[i] * across;
            i += 1;
        }
    }
}

/// The blocks of eight pixels of a run (pixels `start..end`) with AVX2 and FMA: the plain
/// loop keeps the plane pointers and weights on the stack between blocks and stores the result
/// lane by lane. Returns the first pixel it left (the run's last few, fewer than 8). pulp's
/// wrappers keep this free of `unsafe`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn run_avx2<const K: usize>(
    simd: pulp::x86::V3,
    h: &[&[i8]; K],
    (start, end): (usize, usize),
    (left, across): (&[f32; K], &[f32; K]),
    blend: &[f32],
    out: &mut [f32],
) -> usize {
    use pulp::{f32x8, i8x16};
    let (mut l, mut d) = ([simd.splat_f32x8(0.0); K], [simd.splat_f32x8(0.0); K]);
    for k in 0..K {
        (l[k], d[k]) = (simd.splat_f32x8(left[k]), simd.splat_f32x8(across[k]));
    }
    let blocks = (end - start) / 8;
    // Cut to the run's blocks once, so that the loop needs no bounds checks.
    let mut cut: [&[i8]; K] = [&[]; K];
    for (cut, h) in cut.iter_mut().zip(h) {
        *cut = &h[start..][..blocks * 8];
    }
    let h = cut;
    let blend = &blend[start..][..blocks * 8];
    let out = &mut out[start..][..blocks * 8];
    for b in 0..blocks {
        let i = b * 8;
        let (mut at, mut step) = (simd.splat_f32x8(0.0), simd.splat_f32x8(0.0));
        for k in 0..K {
            let mut bytes = [0i8; 16];
            bytes[..8].copy_from_slice(&h[k][i..i + 8]);
            let v = simd.convert_i32x8_to_f32x8(simd.convert_i8x16_to_i32x8(pulp::cast::<_, i8x16>(bytes)));
            at = simd.mul_add_f32x8(v, l[k], at);
            step = simd.mul_add_f32x8(v, d[k], step);
        }
        let t: [f32; 8] = blend[i..i + 8].try_into().expect("eight pixels");
        let value = simd.mul_add_f32x8(pulp::cast::<[f32; 8], f32x8>(t), step, at);
        out[i..i + 8].copy_from_slice(&pulp::cast::<f32x8, [f32; 8]>(value));
    }
    start + blocks * 8
}

/// [`span_delta`] for any number of planes, plane by plane.
#[inline(always)]
fn span_delta_any(span: Span, (planes, gather): (&[Vec<i8>], &mut [[i8; CHUNK]]), runs: Runs, out: &mut [f32]) {
    let n = span.len;
    let out = &mut out[..n];
    out.fill(0.0);
    for (k, (plane, buf)) in planes.iter().zip(gather.iter_mut()).enumerate() {
        let h = span.read(plane, buf);
        let mut i = 0;
        while i < n {
            let (end, c) = runs.run(span, i);
            let (l, d) = (runs.left[k * runs.columns + c], runs.across[k * runs.columns + c]);
            for ((o, &h), &t) in out[i..end].iter_mut().zip(&h[i..end]).zip(&runs.blend[i..end]) {
                *o += f32::from(h) * (l + t * d);
            }
            i = end;
        }
    }
}

impl SpanKernel for DetailKernel<'_> {
    #[inline(always)]
    fn span(&mut self, span: Span, out: &mut [u8]) {
        let map = self.map;
        let n = span.len;
        let p = self.prepared;
        let (first, second, f) = p.tiles.bracket(span.y, p.tiles.rows);
        if self.band != Some(first) {
            self.prepare_band(first, second);
            self.row = None;
        }
        if self.row != Some(span.y) {
            self.prepare_row(span.y, f);
        }
        let (x0, step) = (span.x as usize, span.step.max(1));
        let blend: &[f32] = if step == 1 {
            &p.x_blend[x0..x0 + n]
        } else {
            for (i, b) in self.blend[..n].iter_mut().enumerate() {
                *b = p.x_blend[x0 + i * step];
            }
            &self.blend[..n]
        };
        let runs = Runs {
            x_column: &p.x_column,
            column_end: &p.column_end,
            blend,
            left: &self.row_left,
            across: &self.row_across,
            columns: p.tiles.columns,
        };
        let planes = (&p.detail.planes[..], &mut self.gather[..]);
        let delta = &mut self.delta;
        match p.detail.terms {
            4 => span_delta::<4>(span, planes, runs, delta),
            6 => span_delta::<6>(span, planes, runs, delta),
            9 => span_delta::<9>(span, planes, runs, delta),
            16 => span_delta::<16>(span, planes, runs, delta),
            _ => span_delta_any(span, planes, runs, delta),
        }
        let delta = &self.delta[..n];
        // LRGB: the detail goes into the luminance inside the one-pass relighting.
        let into_luminance = DetailMix { into_luminance: 1.0, added: 0.0 };
        if self.scratch.relight_lrgb(map, &self.weights, PerPixel::Detail(delta, into_luminance), span, out) {
            return;
        }
        self.scratch.light(map, &self.weights, span);
        let channels = if map.layout() == Layout::Rgb { 3 } else { 1 };
        for lit in self.scratch.lit.iter_mut().take(channels) {
            lit[..n].iter_mut().zip(delta).for_each(|(l, d)| *l += d);
        }
        self.scratch.store_lit(map, span, out);
    }
}

#[cfg(test)]
mod tests {
    use ptm_core::{Basis, synthetic};

    use super::*;

    /// The guided filter as it was computed before streaming: whole float planes, each box
    /// mean a [`blur::box_blur`] of one pass.
    fn whole_plane_detail(map: &ReflectanceMap, sources: &Sources, radius: usize) -> Vec<Vec<f32>> {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let n = w * h;
        let mean = |mut p: Vec<f32>| {
            blur::box_blur(&mut p, w, h, radius, 1);
            p
        };
        let overhead = sources.weights(map, Light::OVERHEAD);
        let mut guide = vec![0.0f32; n];
        let mut values = vec![vec![0.0f32; n]; sources.len()];
        for (k, v) in values.iter_mut().enumerate() {
            sources.values(map, k, 0..n, v);
            guide.iter_mut().zip(v.iter()).for_each(|(g, v)| *g += overhead[k] / 255.0 * v);
        }
        let guide_mean = mean(guide.clone());
        let square_mean = mean(guide.iter().map(|g| g * g).collect());
        values
            .iter()
            .map(|v| {
                let value_mean = mean(v.clone());
                let product_mean = mean(v.iter().zip(&guide).map(|(v, g)| v * g).collect());
                let (mut a, mut b) = (vec![0.0f32; n], vec![0.0f32; n]);
                for i in 0..n {
                    let inv = 1.0 / ((square_mean[i] - guide_mean[i] * guide_mean[i]).max(0.0) + EPSILON);
                    a[i] = (product_mean[i] - guide_mean[i] * value_mean[i]) * inv;
                    b[i] = value_mean[i] - a[i] * guide_mean[i];
                }
                let (a, b) = (mean(a), mean(b));
                (0..n).map(|i| v[i] - (a[i] * guide[i] + b[i])).collect()
            })
            .collect()
    }

    #[test]
    fn the_streamed_bands_give_the_whole_plane_guided_filter_within_half_a_step() {
        // 100 rows make several bands (at least 32 rows each), so their seams are covered.
        for (basis, layout, radius) in [(Basis::Ptm, Layout::Lrgb, 2), (Basis::Hsh { order: 3 }, Layout::Rgb, 5)] {
            let map = synthetic::noise(71, 100, basis, layout, 3).unwrap();
            let sources = Sources::new(&map);
            let built = DetailPlanes::build(&map, &sources, radius);
            let want = whole_plane_detail(&map, &sources, radius);
            let (w, terms) = (71usize, sources.len());
            assert!(DetailPlanes::band_rows(100, radius) < 100, "several bands");
            for (k, want) in want.iter().enumerate() {
                for (i, &v) in want.iter().enumerate() {
                    let step = built.scale[(i / w) * terms + k];
                    let got = f32::from(built.planes[k][i]) * step;
                    // Half a step of quantisation, plus the rounding of sums taken in another order.
                    let bound = step * 0.5 + 1e-3 * (1.0 + v.abs());
                    assert!((got - v).abs() <= bound, "{basis:?} plane {k} pixel {i}: {got} vs {v}");
                }
            }
        }
    }

    #[test]
    fn the_memory_needed_is_known_from_the_dimensions_and_refused_past_the_limit() {
        // 4096² PTM: 6 planes of one byte a pixel; the tiles' scores (for up to 64 lights) and
        // the rows in flight add under a third of that.
        let needed = PreparedDetail::bytes_needed((4096, 4096), 6, 16, 4);
        let planes = 6 * 4096 * 4096u64;
        assert!(needed >= planes && needed < planes + planes / 3, "{needed}");
        // Below twice the map's coefficient bytes (9 bytes a pixel for LRGB) by a margin.
        assert!(needed < 9 * 4096 * 4096u64, "{needed}");
        let err = memory::check_within("detail-enhancement", "high-pass planes", needed, 1 << 20).unwrap_err();
        assert!(matches!(err, EffectError::OutOfMemory { .. }), "{err}");
        assert!(err.to_string().contains("detail-enhancement"), "{err}");
    }
}
