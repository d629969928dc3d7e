//! [`Scratch`]: the per-span working memory of an effect's loop, and the relighting of a span
//! under folded light weights through it (one pass where [`super::relight`] has a loop for the
//! map, the general sum-then-store path otherwise).

use ptm_core::{FoldedWeights, Layout, MAX_TERMS, ReflectanceMap};

use super::relight::{PerPixel, relight_lrgb, relight_rgb};
use super::span::{CHUNK, Span};
use super::sum::{store_modulated, store_rgb, weighted_sum};
use ptm_core::simd::compiled_term_count;

/// Per-span working memory: gather buffers and channel values, on the stack of the caller.
pub struct Scratch {
    /// Room for every plane of an RGB map of sixteen terms.
    gather: [[u8; CHUNK]; 3 * MAX_TERMS],
    colour: [[u8; CHUNK]; 3],
    /// One value row per coefficient channel (the lit intensities, 0..255 scale).
    pub lit: [[f32; CHUNK]; 3],
}

impl Default for Scratch {
    fn default() -> Self {
        Self { gather: [[0; CHUNK]; 3 * MAX_TERMS], colour: [[0; CHUNK]; 3], lit: [[0.0; CHUNK]; 3] }
    }
}

impl Scratch {
    /// The gather buffers of the coefficient planes, for kernels with their own one-pass loop.
    #[inline(always)]
    pub fn gather_mut(&mut self) -> &mut [[u8; CHUNK]; 3 * MAX_TERMS] {
        &mut self.gather
    }

    /// Evaluates every coefficient channel of `map` under `weights` over the span into
    /// `self.lit[channel][..span.len]`.
    #[inline(always)]
    pub fn light(&mut self, map: &ReflectanceMap, weights: &[FoldedWeights; 3], span: Span) {
        let terms = map.basis().term_count();
        for (ch, w) in weights.iter().enumerate().take(map.layout().coefficient_channels()) {
            let mut planes: [&[u8]; MAX_TERMS] = [&[]; MAX_TERMS];
            for ((p, buf), k) in planes.iter_mut().zip(self.gather.iter_mut()).zip(0..terms) {
                *p = span.read(map.plane(ch, k), buf);
            }
            weighted_sum(&planes[..terms], w.factors(), w.constant, &mut self.lit[ch][..span.len]);
        }
    }

    /// Relights the span under `weights` and writes it as colour: [`Self::light`] then
    /// [`Self::store_lit`], in one pass where the layout allows (LRGB and RGB with 1, 4, 6, 9
    /// or 16 terms: every PTM and HSH map).
    #[inline(always)]
    pub fn relight(&mut self, map: &ReflectanceMap, weights: &[FoldedWeights; 3], span: Span, out: &mut [u8]) {
        if !self.relight_lrgb(map, weights, PerPixel::Nothing, span, out) && !self.relight_rgb(map, weights, span, out)
        {
            self.light(map, weights, span);
            self.store_lit(map, span, out);
        }
    }

    /// The one-pass relighting of an RGB span, each channel under its own folded weights
    /// (`weights[c]`: the file's scale and bias may differ per channel); false (nothing written)
    /// for other layouts and term counts.
    #[inline(always)]
    pub fn relight_rgb(
        &mut self,
        map: &ReflectanceMap,
        weights: &[FoldedWeights; 3],
        span: Span,
        out: &mut [u8],
    ) -> bool {
        let terms = map.basis().term_count();
        if map.layout() != Layout::Rgb || !compiled_term_count(terms) {
            return false;
        }
        let ahead = beyond_cache(map);
        // A channel's planes at once rather than `map.plane(c, k)` per plane, whose division and
        // checks per plane and span cost 15 % of a frame of a 512² RGB PTM under `perf`.
        let mut planes: [&[u8]; 3 * MAX_TERMS] = [&[]; 3 * MAX_TERMS];
        let mut gather = self.gather.iter_mut();
        for (c, channel) in planes.chunks_exact_mut(terms).take(3).enumerate() {
            for ((p, plane), buf) in channel.iter_mut().zip(map.channel_planes(c)).zip(&mut gather) {
                if ahead {
                    span.prefetch_next(plane);
                }
                *p = span.read(plane, buf);
            }
        }
        let folded = weights.each_ref().map(|w| (w.factors(), w.constant));
        relight_rgb(&planes[..3 * terms], folded, span.vectors.fused(), &mut self.lit, out);
        true
    }

    /// The one-pass relighting of an LRGB span with 1, 4, 6, 9 or 16 terms, with `per_pixel` (values
    /// for each pixel of the span) mixed in; false (nothing written) for other maps, which take
    /// the general path.
    #[inline(always)]
    pub fn relight_lrgb(
        &mut self,
        map: &ReflectanceMap,
        weights: &[FoldedWeights; 3],
        per_pixel: PerPixel,
        span: Span,
        out: &mut [u8],
    ) -> bool {
        let terms = map.basis().term_count();
        if map.layout() != Layout::Lrgb || !compiled_term_count(terms) {
            return false;
        }
        let Self { gather, colour, .. } = self;
        let mut planes: [&[u8]; MAX_TERMS] = [&[]; MAX_TERMS];
        for ((p, buf), k) in planes.iter_mut().zip(gather.iter_mut()).zip(0..terms) {
            *p = span.read(map.plane(0, k), buf);
        }
        let colour = Self::colour(colour, map, span);
        // Factors go in as slices: passing `&FoldedWeights` into the loops measured 15 % slower.
        let lum = (&planes[..terms], weights[0].factors(), weights[0].constant);
        relight_lrgb(lum, per_pixel, colour, span.vectors.fused(), out);
        true
    }

    /// Evaluates the span's relit colour (0..255, not clamped) into `self.lit[0..3]`: LRGB
    /// colour × L / 255, RGB per channel, LUM grey.
    #[inline(always)]
    pub fn relit(&mut self, map: &ReflectanceMap, weights: &[FoldedWeights; 3], span: Span) {
        self.light(map, weights, span);
        let n = span.len;
        let [first, second, third] = &mut self.lit;
        let (first, second, third) = (&mut first[..n], &mut second[..n], &mut third[..n]);
        match map.layout() {
            Layout::Lrgb => {
                let [r, g, b] = Self::colour(&mut self.colour, map, span);
                for (i, ((l0, l1), l2)) in first.iter_mut().zip(second.iter_mut()).zip(third.iter_mut()).enumerate() {
                    let l = *l0 * (1.0 / 255.0);
                    (*l0, *l1, *l2) = (f32::from(r[i]) * l, f32::from(g[i]) * l, f32::from(b[i]) * l);
                }
            }
            Layout::Rgb => {}
            Layout::Lum => {
                second.copy_from_slice(first);
                third.copy_from_slice(first);
            }
        }
    }

    /// The span's colour bytes of an LRGB map (R, G, B).
    #[inline(always)]
    pub fn colour<'a>(colour: &'a mut [[u8; CHUNK]; 3], map: &'a ReflectanceMap, span: Span) -> [&'a [u8]; 3] {
        let albedo = map.albedo();
        let [r, g, b] = colour;
        [span.read(&albedo[0], r), span.read(&albedo[1], g), span.read(&albedo[2], b)]
    }

    /// Writes the lit values of the span (`self.lit`) as colour: LRGB colour × L / 255, RGB per
    /// channel, LUM grey.
    #[inline(always)]
    pub fn store_lit(&mut self, map: &ReflectanceMap, span: Span, out: &mut [u8]) {
        let n = span.len;
        match map.layout() {
            Layout::Lrgb => {
                let colour = Self::colour(&mut self.colour, map, span);
                store_modulated(out, &self.lit[0][..n], colour, 1.0 / 255.0);
            }
            Layout::Rgb => store_rgb(out, &self.lit[0][..n], &self.lit[1][..n], &self.lit[2][..n]),
            Layout::Lum => store_rgb(out, &self.lit[0][..n], &self.lit[0][..n], &self.lit[0][..n]),
        }
    }
}

/// Whether the map's bytes are too many for the processor's caches, so that the one-pass loops
/// ask for the next span's bytes ahead ([`Span::prefetch_next`]). They do not for smaller maps,
/// whose bytes come from the cache anyway: there the requests only cost (a 512² LRGB frame,
/// 2.4 MB, ran 25 % slower with them on an AMD EPYC), while from memory they made a 4096² RGB
/// frame about 15 % faster.
#[inline(always)]
fn beyond_cache(map: &ReflectanceMap) -> bool {
    /// More than the last-level cache a core has to itself on the processors measured.
    const CACHED: usize = 16 << 20;
    map.pixel_count() * (map.planes().len() + map.albedo().len()) > CACHED
}
