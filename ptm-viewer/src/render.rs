//! Rendering what the view shows: a request (map, effect, parameters, light, region) becomes
//! an image. [`RenderCore`] does the work and keeps the last few prepared effects, so a light
//! move costs one render, a parameter change one preparation, and a switch back none. The viewer runs it on a
//! worker thread on native targets ([`crate::platform::ThreadedRenderer`]) and inline on the
//! web ([`InlineRenderer`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
    /// The surface normals as colours: the registry's `normals` effect.
    Normals,
}

/// One thing to render.
#[derive(Clone)]
pub struct ViewRequest {
    /// The map.
    pub map: Arc<ReflectanceMap>,
    /// The effect.
    pub effect: Arc<dyn Effect>,
    /// Its parameters (resolved by the renderer).
    pub params: Params,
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

/// How many prepared effects [`RenderCore`] keeps: switching among a few effects (Specular,
/// Environment, back) costs no new preparation.
pub const PREPARED_CACHE: usize = 4;

/// Renders requests, keeping the last few prepared effects (per map, effect and parameters),
/// so a light move costs one render, and going back to an effect shown a moment ago costs no
/// preparation (normals, blur pyramids, environment planes).
#[derive(Default)]
pub struct RenderCore {
    /// Newest last.
    prepared: Vec<Renderer>,
    /// Set while a preparation runs, so the interface can say what it waits for.
    preparing: Arc<AtomicBool>,
}

impl RenderCore {
    /// A core that reports preparations through `preparing`.
    pub fn with_status(preparing: Arc<AtomicBool>) -> Self {
        Self { prepared: Vec::new(), preparing }
    }

    /// Renders one request.
    pub fn render(&mut self, request: &ViewRequest) -> RenderResult {
        let started = Instant::now();
        let fail = |message: String| RenderFailure { generation: request.generation, message };
        let region = request.frame.region;
        let (w, h) = (region.output_width() as usize, region.output_height() as usize);
        let mut pixels = vec![Color32::BLACK; w * h];
        let renderer = self.renderer_for(request).map_err(fail)?;
        // Effects write opaque RGBA8, for which premultiplied and plain alpha agree, so the
        // bytes go straight into the texture's pixels.
        renderer.render_into(&request.frame, bytemuck::cast_slice_mut(&mut pixels)).map_err(|e| fail(e.to_string()))?;
        Ok(RenderOutput {
            generation: request.generation,
            region,
            image: ColorImage::new([w, h], pixels),
            millis: started.elapsed().as_secs_f64() * 1000.0,
        })
    }

    /// How many prepared effects are kept now.
    pub fn cached(&self) -> usize {
        self.prepared.len()
    }

    fn renderer_for(&mut self, request: &ViewRequest) -> Result<&Renderer, String> {
        let info = request.effect.info();
        let params = Params::resolve(&info.name, &info.params, &request.params).map_err(|e| e.to_string())?;
        let found = self.prepared.iter().position(|r| {
            Arc::ptr_eq(r.map(), &request.map) && Arc::ptr_eq(r.effect(), &request.effect) && r.params() == &params
        });
        let renderer = match found {
            Some(i) => self.prepared.remove(i),
            None => {
                self.preparing.store(true, Ordering::Relaxed);
                let made = Renderer::new(request.effect.clone(), request.map.clone(), &params);
                self.preparing.store(false, Ordering::Relaxed);
                // Another map makes the old preparations useless; drop them at once.
                self.prepared.retain(|r| Arc::ptr_eq(r.map(), &request.map));
                made.map_err(|e| e.to_string())?
            }
        };
        if self.prepared.len() >= PREPARED_CACHE {
            self.prepared.remove(0);
        }
        self.prepared.push(renderer);
        self.prepared.last().ok_or_else(|| "no renderer".to_owned())
    }
}

/// Where requests go and results come from; the UI never waits on it.
pub trait RenderService {
    /// Queues a request; an older request not yet started is dropped.
    fn submit(&mut self, request: ViewRequest);
    /// The newest finished result, if any.
    fn poll(&mut self) -> Option<RenderResult>;
    /// Whether a request is queued or running.
    fn busy(&self) -> bool;
    /// Blocks until idle (tests and `--screenshot` use it; the UI never does).
    fn wait_idle(&mut self);
    /// Whether the running request is preparing its effect (not only rendering).
    fn preparing(&self) -> bool {
        false
    }
}

/// Renders on the calling thread at submit time: the web build and deterministic tests.
#[derive(Default)]
pub struct InlineRenderer {
    core: RenderCore,
    done: Option<RenderResult>,
}

impl RenderService for InlineRenderer {
    fn submit(&mut self, request: ViewRequest) {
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

    fn request(map: &Arc<ReflectanceMap>, light: Light, region: Region, effect: &str) -> ViewRequest {
        // One registry for all: the cache knows an effect by its `Arc`, as the viewer holds it.
        static REGISTRY: std::sync::LazyLock<EffectRegistry> = std::sync::LazyLock::new(EffectRegistry::with_builtins);
        let registry = &*REGISTRY;
        ViewRequest {
            map: map.clone(),
            effect: registry.get(effect).unwrap().clone(),
            params: Params::default(),
            frame: Frame { light, region },
            generation: 7,
        }
    }

    #[test]
    fn renders_the_region_at_its_step_and_matches_the_reference() {
        let map = Arc::new(synthetic::noise(40, 30, Basis::Ptm, Layout::Lrgb, 3).unwrap());
        let region = Region { x: 4, y: 2, width: 30, height: 20, step: 3 };
        let light = Light::new(0.3, -0.2);
        let out = RenderCore::default().render(&request(&map, light, region, "directional")).unwrap();
        assert_eq!(out.image.size, [10, 7]);
        assert_eq!(out.generation, 7);
        let px = out.image.pixels[7 + 2 * 10];
        let reference = map.evaluate(4 + 7 * 3, 2 + 2 * 3, light);
        for (got, want) in [px.r(), px.g(), px.b()].iter().zip(reference) {
            assert!((f32::from(*got) - want.clamp(0.0, 255.0)).abs() <= 1.0, "{px:?} vs {reference:?}");
        }
    }

    #[test]
    fn the_normals_effect_shows_an_upward_normal_as_blue_dominant() {
        let map = Arc::new(synthetic::from_normals(8, 8, |_, _| [0.0, 0.0, 1.0], |_, _| [200; 3]).unwrap());
        let out = RenderCore::default().render(&request(&map, Light::OVERHEAD, Region::full(&map), "normals")).unwrap();
        let px = out.image.pixels[27];
        assert!(px.b() > 240 && (i32::from(px.r()) - 128).abs() < 12, "{px:?}");
    }

    #[test]
    fn prepared_effects_are_kept_for_switching_back_and_dropped_for_another_map() {
        let map = Arc::new(synthetic::noise(16, 16, Basis::Ptm, Layout::Lrgb, 3).unwrap());
        let mut core = RenderCore::default();
        let full = Region::full(&map);
        for effect in ["directional", "specular", "directional", "specular"] {
            core.render(&request(&map, Light::OVERHEAD, full, effect)).unwrap();
        }
        assert_eq!(core.cached(), 2, "switching back reused the preparations");
        for effect in ["normals", "diffuse-gain", "point-light", "directional"] {
            core.render(&request(&map, Light::OVERHEAD, full, effect)).unwrap();
        }
        assert_eq!(core.cached(), PREPARED_CACHE);
        let other = Arc::new(synthetic::noise(16, 16, Basis::Ptm, Layout::Lrgb, 4).unwrap());
        core.render(&request(&other, Light::OVERHEAD, full, "directional")).unwrap();
        assert_eq!(core.cached(), 1);
    }

    #[test]
    fn a_bad_region_is_a_failure_not_a_panic() {
        let map = Arc::new(synthetic::noise(8, 8, Basis::Ptm, Layout::Lum, 1).unwrap());
        let bad = Region { x: 6, y: 0, width: 8, height: 8, step: 1 };
        let err = RenderCore::default().render(&request(&map, Light::OVERHEAD, bad, "directional")).unwrap_err();
        assert_eq!(err.generation, 7);
        assert!(!err.message.is_empty());
    }
}
