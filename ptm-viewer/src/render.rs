//! Rendering what the view shows: a request (map, effect, parameters, light, region) becomes
//! an image. [`RenderCore`] does the work and keeps the prepared effect between requests, so a
//! light move costs one render and a parameter change one preparation. The viewer runs it on a
//! worker thread on native targets ([`crate::platform::ThreadedRenderer`]) and inline on the
//! web ([`InlineRenderer`]).

use std::sync::Arc;

use egui::{Color32, ColorImage};
use ptm_core::ReflectanceMap;
use ptm_transforms::{Effect, Frame, Params, Region, Renderer};

use web_time::Instant;

/// What the image area shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum DisplayMode {
    /// The chosen effect under the light.
    #[default]
    Relit,
    /// The surface normals as colours: (x, y, z) · ½ + ½ → (R, G, B).
    Normals,
}

/// One thing to render.
#[derive(Clone)]
pub struct RenderRequest {
    /// The map.
    pub map: Arc<ReflectanceMap>,
    /// The effect.
    pub effect: Arc<dyn Effect>,
    /// Its parameters (resolved by the renderer).
    pub params: Params,
    /// Relit or normals.
    pub mode: DisplayMode,
    /// Light and region.
    pub frame: Frame,
    /// Increases with every request; results carry it back.
    pub generation: u64,
}

/// A rendered view.
#[derive(Debug)]
pub struct RenderOutput {
    /// The request's generation.
    pub generation: u64,
    /// The region the image shows.
    pub region: Region,
    /// The pixels, `region.output_width()` × `region.output_height()`.
    pub image: ColorImage,
    /// How long the render took, in milliseconds.
    pub millis: f64,
}

/// A finished request: the image, or what went wrong.
pub type RenderResult = Result<RenderOutput, RenderFailure>;

/// Why a request produced no image.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderFailure {
    /// The request's generation.
    pub generation: u64,
    /// The message to show.
    pub message: String,
}

/// Renders requests, keeping the prepared effect while map, effect and parameters stay the same.
#[derive(Default)]
pub struct RenderCore {
    prepared: Option<Renderer>,
}

impl RenderCore {
    /// Renders one request.
    pub fn render(&mut self, request: &RenderRequest) -> RenderResult {
        let started = Instant::now();
        let fail = |message: String| RenderFailure { generation: request.generation, message };
        let region = request.frame.region;
        let (w, h) = (region.output_width() as usize, region.output_height() as usize);
        let mut pixels = vec![Color32::BLACK; w * h];
        match request.mode {
            DisplayMode::Relit => {
                let renderer = self.renderer_for(request).map_err(fail)?;
                // Effects write opaque RGBA8, for which premultiplied and plain alpha agree, so
                // the bytes go straight into the texture's pixels.
                renderer
                    .render_into(&request.frame, bytemuck::cast_slice_mut(&mut pixels))
                    .map_err(|e| fail(e.to_string()))?;
            }
            DisplayMode::Normals => {
                region.check(&request.map).map_err(|e| fail(e.to_string()))?;
                render_normals(&request.map, &region, &mut pixels);
            }
        }
        Ok(RenderOutput {
            generation: request.generation,
            region,
            image: ColorImage::new([w, h], pixels),
            millis: started.elapsed().as_secs_f64() * 1000.0,
        })
    }

    fn renderer_for(&mut self, request: &RenderRequest) -> Result<&Renderer, String> {
        let reusable = self.prepared.as_ref().is_some_and(|r| {
            Arc::ptr_eq(r.map(), &request.map)
                && Arc::ptr_eq(r.effect(), &request.effect)
                && Params::resolve(&request.effect.info().name, &request.effect.info().params, &request.params)
                    .is_ok_and(|p| &p == r.params())
        });
        if !reusable {
            self.prepared = None;
            let renderer = Renderer::new(request.effect.clone(), request.map.clone(), &request.params)
                .map_err(|e| e.to_string())?;
            self.prepared = Some(renderer);
        }
        self.prepared.as_ref().ok_or_else(|| "no renderer".to_owned())
    }
}

/// The normals of the region as colours (docs/formats.md §2.3 for how they are recovered).
fn render_normals(map: &ReflectanceMap, region: &Region, out: &mut [Color32]) {
    let normals = map.normals();
    let w = region.output_width() as usize;
    for (j, row) in out.chunks_exact_mut(w).enumerate() {
        let y = region.source_row(j as u32);
        for (i, px) in row.iter_mut().enumerate() {
            let n = normals.at(region.source_column(i as u32), y);
            let [r, g, b] = n.map(|c| ((c * 0.5 + 0.5) * 255.0 + 0.5).clamp(0.0, 255.0) as u8);
            *px = Color32::from_rgb(r, g, b);
        }
    }
}

/// Where requests go and results come from; the UI never waits on it.
pub trait RenderService {
    /// Queues a request; an older request not yet started is dropped.
    fn submit(&mut self, request: RenderRequest);
    /// The newest finished result, if any.
    fn poll(&mut self) -> Option<RenderResult>;
    /// Whether a request is queued or running.
    fn busy(&self) -> bool;
    /// Blocks until idle (tests and `--screenshot` use it; the UI never does).
    fn wait_idle(&mut self);
}

/// Renders on the calling thread at submit time: the web build and deterministic tests.
#[derive(Default)]
pub struct InlineRenderer {
    core: RenderCore,
    done: Option<RenderResult>,
}

impl RenderService for InlineRenderer {
    fn submit(&mut self, request: RenderRequest) {
        self.done = Some(self.core.render(&request));
    }

    fn poll(&mut self) -> Option<RenderResult> {
        self.done.take()
    }

    fn busy(&self) -> bool {
        false
    }

    fn wait_idle(&mut self) {}
}

#[cfg(test)]
mod tests {
    use ptm_core::{Basis, Layout, Light, synthetic};
    use ptm_transforms::EffectRegistry;

    use super::*;

    fn request(map: &Arc<ReflectanceMap>, light: Light, region: Region, mode: DisplayMode) -> RenderRequest {
        let registry = EffectRegistry::with_builtins();
        RenderRequest {
            map: map.clone(),
            effect: registry.default_effect().unwrap().clone(),
            params: Params::default(),
            mode,
            frame: Frame { light, region },
            generation: 7,
        }
    }

    #[test]
    fn renders_the_region_at_its_step_and_matches_the_reference() {
        let map = Arc::new(synthetic::noise(40, 30, Basis::Ptm, Layout::Lrgb, 3).unwrap());
        let region = Region { x: 4, y: 2, width: 30, height: 20, step: 3 };
        let light = Light::new(0.3, -0.2);
        let out = RenderCore::default().render(&request(&map, light, region, DisplayMode::Relit)).unwrap();
        assert_eq!(out.image.size, [10, 7]);
        assert_eq!(out.generation, 7);
        let px = out.image.pixels[7 + 2 * 10];
        let reference = map.evaluate(4 + 7 * 3, 2 + 2 * 3, light);
        for (got, want) in [px.r(), px.g(), px.b()].iter().zip(reference) {
            assert!((f32::from(*got) - want.clamp(0.0, 255.0)).abs() <= 1.0, "{px:?} vs {reference:?}");
        }
    }

    #[test]
    fn normals_mode_shows_an_upward_normal_as_blue_dominant() {
        let map = Arc::new(synthetic::from_normals(8, 8, |_, _| [0.0, 0.0, 1.0], |_, _| [200; 3]).unwrap());
        let out = RenderCore::default()
            .render(&request(&map, Light::OVERHEAD, Region::full(&map), DisplayMode::Normals))
            .unwrap();
        let px = out.image.pixels[27];
        assert!(px.b() > 240 && (i32::from(px.r()) - 128).abs() < 12, "{px:?}");
    }

    #[test]
    fn a_bad_region_is_a_failure_not_a_panic() {
        let map = Arc::new(synthetic::noise(8, 8, Basis::Ptm, Layout::Lum, 1).unwrap());
        let bad = Region { x: 6, y: 0, width: 8, height: 8, step: 1 };
        let err = RenderCore::default().render(&request(&map, Light::OVERHEAD, bad, DisplayMode::Relit)).unwrap_err();
        assert_eq!(err.generation, 7);
        assert!(!err.message.is_empty());
    }
}
