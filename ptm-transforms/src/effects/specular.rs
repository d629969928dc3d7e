//! Specular highlights: the seed's eq. (1) with recovered normals, the diffuse term being the
//! PTM lighting (docs/formats.md §2.5 for RTIViewer's constants).

use std::ops::Range;
use std::sync::Arc;

use ptm_core::{FoldedWeights, ReflectanceMap, for_term_count};

use super::shared::{Phong, ambient_param, lit_weights, phong_params, unit_power};
use crate::kernels::relight::{Block, in_blocks, window};
use crate::kernels::{CHUNK, Scratch, Span, SpanKernel, normals_as_f32, render_spans, rgba, to_byte};
use crate::{Effect, EffectError, EffectInfo, Frame, Locality, Params, Prepared};

/// I = L · (k_d · colour / 255 + k_s · (N·H)^n), with L the PTM lighting (ambient included),
/// H the half vector between the light and the viewer and N the recovered normal. RGB maps use
/// each channel's L for the diffuse part and the mean of the three for the highlight.
pub struct Specular {
    info: EffectInfo,
}

impl Specular {
    pub(crate) fn new() -> Self {
        let mut params = vec![ambient_param()];
        params.extend(phong_params(0.4, 0.7, 75.0));
        Self {
            info: EffectInfo {
                name: "specular".into(),
                label: "Specular highlights".into(),
                description: "Adds Blinn–Phong highlights from the recovered normals to the PTM lighting.".into(),
                params,
                follows_light: true,
                needs_normals: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for Specular {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, map: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        map.normals();
        Ok(Box::new(PhongPrepared {
            map: Arc::clone(map),
            params: params.clone(),
            phong: Phong::new(params),
            env: None,
            own_normals: None,
        }))
    }
}

/// Specular lighting, optionally times a per-pixel environment colour (environment mapping).
pub(crate) struct PhongPrepared {
    pub(crate) map: Arc<ReflectanceMap>,
    pub(crate) params: Params,
    pub(crate) phong: Phong,
    /// Per-pixel environment factors (R, G, B planes, 255 = 1), precomputed in `prepare`.
    pub(crate) env: Option<[Vec<u8>; 3]>,
    /// The effect's own normals, x and y (Q15), where the map had none cached: z follows from
    /// them ([`z_of_unit`]), so they take 4 bytes a pixel instead of the cache's 6. `None`: the
    /// map's cached normals.
    pub(crate) own_normals: Option<[Vec<i16>; 2]>,
}

impl Prepared for PhongPrepared {
    fn render(&self, frame: &Frame, rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let map = &*self.map;
        let kernel = PhongKernel {
            map,
            phong: &self.phong,
            env: self.env.as_ref(),
            weights: lit_weights(map, frame.light, &self.params),
            h: Phong::half_vector(frame.light),
            normal_planes: match &self.own_normals {
                Some([x, y]) => NormalPlanes::XyOnly([x, y]),
                None => NormalPlanes::Cached(map.normals().planes()),
            },
            scratch: Scratch::default(),
            gather: [[0; CHUNK]; 3],
            normals: [[0.0; CHUNK]; 3],
            highlight: [0.0; CHUNK],
            colour: [[0; CHUNK]; 3],
            env_buf: [[0; CHUNK]; 3],
            passes: [[0.0; CHUNK]; 2],
        };
        render_spans(map.width(), &frame.region, rows, out, kernel);
        Ok(())
    }

    fn bytes_in_memory(&self) -> usize {
        let env = self.env.as_ref().map_or(0, |planes| planes.iter().map(Vec::len).sum());
        let normals = self.own_normals.as_ref().map_or(0, |planes| planes.iter().map(|p| size_of_val(&p[..])).sum());
        env + normals
    }
}

struct PhongKernel<'a> {
    map: &'a ReflectanceMap,
    phong: &'a Phong,
    env: Option<&'a [Vec<u8>; 3]>,
    weights: [FoldedWeights; 3],
    h: [f32; 3],
    normal_planes: NormalPlanes<'a>,
    scratch: Scratch,
    gather: [[i16; CHUNK]; 3],
    normals: [[f32; CHUNK]; 3],
    highlight: [f32; CHUNK],
    colour: [[u8; CHUNK]; 3],
    env_buf: [[u8; CHUNK]; 3],
    /// The LRGB loop's lighting sums and powers between its passes ([`phong_lrgb`]): here rather
    /// than on that function's stack, which zeroed them for every span.
    passes: [[f32; CHUNK]; 2],
}

const WHITE: [u8; CHUNK] = [255; CHUNK];

impl SpanKernel for PhongKernel<'_> {
    #[inline(always)]
    fn span(&mut self, span: Span, px: &mut [u8]) {
        let map = self.map;
        if self.span_lrgb(span, px) {
            return;
        }
        let n = span.len;
        let channels = map.layout().coefficient_channels();
        self.scratch.light(map, &self.weights, span);
        normals_as_f32(normal_slices(self.normal_planes, span, &mut self.gather), &mut self.normals);
        self.phong.highlights(&self.normals, self.h, &mut self.highlight[..n]);
        let rgb =
            if map.layout().has_albedo() { Scratch::colour(&mut self.colour, map, span) } else { [&WHITE[..]; 3] };
        let env = match self.env {
            Some(planes) => {
                let [r, g, b] = &mut self.env_buf;
                [span.read(&planes[0], r), span.read(&planes[1], g), span.read(&planes[2], b)]
            }
            None => [&WHITE[..]; 3],
        };
        let lit = &self.scratch.lit;
        let highlight = &self.highlight[..n];
        for (i, p) in px.chunks_exact_mut(4).enumerate() {
            let mean = if channels == 3 { (lit[0][i] + lit[1][i] + lit[2][i]) * (1.0 / 3.0) } else { lit[0][i] };
            let s = highlight[i];
            let mut o = [255u8; 4];
            for c in 0..3 {
                let l = lit[c.min(channels - 1)][i];
                let e = f32::from(env[c][i]) * (1.0 / 255.0);
                o[c] = to_byte(self.phong.shade(l, f32::from(rgb[c][i]), mean, s, e));
            }
            p.copy_from_slice(&o);
        }
    }
}

impl PhongKernel<'_> {
    /// The loop for LRGB maps of 1, 4, 6, 9 or 16 terms (every PTM and HSH map): lighting sum,
    /// normal, highlight, environment and store in three passes over the span ([`phong_lrgb`]).
    /// False (nothing done) for other maps.
    #[inline(always)]
    fn span_lrgb(&mut self, span: Span, px: &mut [u8]) -> bool {
        let map = self.map;
        let terms = map.basis().term_count();
        if map.layout() != ptm_core::Layout::Lrgb || !ptm_core::simd::compiled_term_count(terms) {
            return false;
        }
        let mut planes: [&[u8]; ptm_core::MAX_TERMS] = [&[]; ptm_core::MAX_TERMS];
        for ((p, buf), k) in planes.iter_mut().zip(self.scratch.gather_mut()).zip(0..terms) {
            *p = span.read(map.plane(0, k), buf);
        }
        let normals = normal_slices(self.normal_planes, span, &mut self.gather);
        let colour = Scratch::colour(&mut self.colour, map, span);
        let lum = (&planes[..terms], self.weights[0].factors(), self.weights[0].constant);
        let (phong, h) = (self.phong, self.h);
        match self.env {
            None => {
                let passes = &mut self.passes;
                for_term_count!(terms, phong_lrgb::<K, false>(lum, normals, h, phong, colour, [&[]; 3], passes, px))
            }
            Some(planes) => {
                let [r, g, b] = &mut self.env_buf;
                let env = [span.read(&planes[0], r), span.read(&planes[1], g), span.read(&planes[2], b)];
                let passes = &mut self.passes;
                for_term_count!(terms, phong_lrgb::<K, true>(lum, normals, h, phong, colour, env, passes, px))
            }
        }
        true
    }
}

/// Where the kernel's normals come from (Q15 planes of the whole map).
#[derive(Clone, Copy)]
enum NormalPlanes<'a> {
    /// The map's cached x, y and z.
    Cached([&'a [i16]; 3]),
    /// The effect's own x and y ([`PhongPrepared::own_normals`]); z is computed per span.
    XyOnly([&'a [i16]; 2]),
}

/// The span's x, y and z normal slices: read from the planes, z computed from x and y into
/// `gather[2]` when the planes have none.
#[inline(always)]
fn normal_slices<'s>(planes: NormalPlanes<'s>, span: Span, gather: &'s mut [[i16; CHUNK]; 3]) -> [&'s [i16]; 3] {
    let [gx, gy, gz] = gather;
    match planes {
        NormalPlanes::Cached([x, y, z]) => [span.read(x, gx), span.read(y, gy), span.read(z, gz)],
        NormalPlanes::XyOnly([x, y]) => {
            let (x, y) = (span.read(x, gx), span.read(y, gy));
            z_of_unit(x, y, &mut gz[..span.len]);
            [x, y, &gz[..span.len]]
        }
    }
}

/// z of unit normals (Q15) from their x and y: √(1 − x² − y²), never negative (the normals
/// face the viewer), rounded by [`ptm_core::round_to_i32`] (vector code). Within one Q15 unit of the solver's z wherever z > 0.03.
#[inline(always)]
pub(crate) fn z_of_unit(x: &[i16], y: &[i16], z: &mut [i16]) {
    const ONE: f32 = ptm_core::NORMAL_ONE * ptm_core::NORMAL_ONE;
    for ((z, &x), &y) in z.iter_mut().zip(x).zip(y) {
        let (x, y) = (f32::from(x), f32::from(y));
        *z = ptm_core::round_to_i32((ONE - x * x - y * y).max(0.0).sqrt()) as i16;
    }
}

/// [`Phong::shade`] for an LRGB span of `K` terms in one pass, times the environment planes
/// when `ENV`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn phong_lrgb<const K: usize, const ENV: bool>(
    (planes, factors, constant): (&[&[u8]], &[f32], f32),
    normals: [&[i16]; 3],
    h: [f32; 3],
    phong: &Phong,
    colour: [&[u8]; 3],
    env: [&[u8]; 3],
    [lit, power]: &mut [[f32; CHUNK]; 2],
    out: &mut [u8],
) {
    let n = out.len() / 4;
    let planes: [&[u8]; K] = std::array::from_fn(|k| &planes[k][..n]);
    let factors: [f32; K] = std::array::from_fn(|k| factors[k]);
    let [nx, ny, nz] = normals.map(|p| &p[..n]);
    let [r, g, b] = colour.map(|c| &c[..n]);
    let env = if ENV { env.map(|e| &e[..n]) } else { [&[][..]; 3] };
    // The Q15 scale of the normals folded into the half vector.
    let h = h.map(|c| c * (1.0 / ptm_core::NORMAL_ONE));
    let (kd, ks, exponent) = (phong.kd * (1.0 / 255.0), phong.ks, phong.exponent);
    // Three passes over the span (at most CHUNK pixels, so the two buffers stay in L1): the
    // power is one long chain of dependent operations per pixel, and in a loop of its own the
    // processor overlaps several pixels' chains, where inside the whole per-pixel loop it
    // could hold barely one and a half (the split and the shorter power together: 222–225 →
    // 318–343 Mpixel/s on a 4096² map, one thread).
    let (lit, power) = (&mut lit[..n], &mut power[..n]);
    for i in 0..n {
        let mut l = constant;
        for k in 0..K {
            l += f32::from(planes[k][i]) * factors[k];
        }
        lit[i] = l;
        power[i] = f32::from(nx[i]) * h[0] + f32::from(ny[i]) * h[1] + f32::from(nz[i]) * h[2];
    }
    for p in power.iter_mut() {
        *p = ks * unit_power(*p, exponent);
    }
    // The store pass a block of pixels of constant length at a time (`in_blocks`), which LLVM
    // vectorises: over the span's run-time length it ran a pixel at a time, most of a specular
    // frame under `perf` (2048² LRGB, one thread).
    in_blocks(&mut PhongStore::<ENV> { lit, power, kd, colour: [r, g, b], env }, out);
}

/// The store pass of [`phong_lrgb`]: colour, highlight and (when `ENV`) environment mixed per
/// pixel and stored. Without `ENV`, `env` is empty and never read.
struct PhongStore<'a, const ENV: bool> {
    lit: &'a [f32],
    power: &'a [f32],
    kd: f32,
    colour: [&'a [u8]; 3],
    env: [&'a [u8]; 3],
}

impl<const ENV: bool> Block for PhongStore<'_, ENV> {
    #[inline(always)]
    fn block<const N: usize>(&mut self, start: usize, out: &mut [[u8; 4]; N]) {
        let (lit, power): (&[f32; N], &[f32; N]) = (window(self.lit, start), window(self.power, start));
        // `from_fn` rather than `map`, as in the relighting loops: `map` went through an
        // outlined `try_map` per block.
        let [r, g, b]: [&[u8; N]; 3] = std::array::from_fn(|c| window(self.colour[c], start));
        let env: [&[u8; N]; 3] = if ENV { std::array::from_fn(|c| window(self.env[c], start)) } else { [r, g, b] };
        for (i, px) in out.iter_mut().enumerate() {
            *px =
                phong_pixel::<ENV>(lit[i], power[i], self.kd, [r[i], g[i], b[i]], || [env[0][i], env[1][i], env[2][i]]);
        }
    }
}

/// One pixel of [`phong_lrgb`]: its lighting sum `l`, its highlight's power (times k_s), k_d / 255,
/// its colour bytes and (when `ENV`) its environment bytes.
#[inline(always)]
fn phong_pixel<const ENV: bool>(l: f32, power: f32, kd: f32, colour: [u8; 3], env: impl Fn() -> [u8; 3]) -> [u8; 4] {
    // Written out per channel: closures mapped over the arrays were not inlined here.
    let highlight = power * l;
    let diffuse = kd * l;
    let red = diffuse * f32::from(colour[0]) + highlight;
    let green = diffuse * f32::from(colour[1]) + highlight;
    let blue = diffuse * f32::from(colour[2]) + highlight;
    if ENV {
        let [er, eg, eb] = env();
        let scale = 1.0 / 255.0;
        rgba(red * (f32::from(er) * scale), green * (f32::from(eg) * scale), blue * (f32::from(eb) * scale))
    } else {
        rgba(red, green, blue)
    }
}
