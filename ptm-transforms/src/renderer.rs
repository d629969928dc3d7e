//! The host side of rendering: binds an effect to a map and parameters and renders frames,
//! splitting rows across threads for pointwise effects.

use std::sync::Arc;

use ptm_core::ReflectanceMap;

use crate::{Effect, EffectError, Frame, Locality, Params, Prepared};

/// Output pixels per band when a pointwise effect's rows are split across threads: large
/// enough to amortise scheduling, small enough to balance two to sixteen cores.
pub(crate) const PIXELS_PER_BAND: usize = 1 << 15;

/// An effect prepared for one map and one set of parameters.
pub struct Renderer {
    effect: Arc<dyn Effect>,
    map: Arc<ReflectanceMap>,
    params: Params,
    prepared: Box<dyn Prepared>,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer").field("effect", &self.effect.info().name).field("params", &self.params).finish()
    }
}

impl Renderer {
    /// Checks that the effect supports the map, completes and checks the parameters, and runs
    /// the effect's preparation.
    pub fn new(effect: Arc<dyn Effect>, map: Arc<ReflectanceMap>, params: &Params) -> Result<Self, EffectError> {
        let info = effect.info();
        effect.supports(map.basis(), map.layout()).map_err(|reason| EffectError::Unsupported {
            effect: info.name.clone(),
            what: format!("{} {} maps", map.basis().label(), map.layout().name()),
            reason,
        })?;
        let params = Params::resolve(&info.name, &info.params, params)?;
        let prepared = effect.prepare(&map, &params)?;
        Ok(Self { effect, map, params, prepared })
    }

    /// The effect.
    pub fn effect(&self) -> &Arc<dyn Effect> {
        &self.effect
    }

    /// The map.
    pub fn map(&self) -> &Arc<ReflectanceMap> {
        &self.map
    }

    /// The resolved parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Renders a frame into `out` (RGBA8, `frame.region.output_len()` bytes).
    pub fn render_into(&self, frame: &Frame, out: &mut [u8]) -> Result<(), EffectError> {
        frame.region.check(&self.map)?;
        let expected = frame.region.output_len();
        if out.len() != expected {
            return Err(EffectError::BufferSize { expected, found: out.len() });
        }
        let rows = frame.region.output_height();
        match self.effect.info().locality {
            Locality::Neighbourhood => self.prepared.render(frame, 0..rows, out),
            Locality::Pointwise => self.render_bands(frame, out),
        }
    }

    /// A warning about the frames rendered since the last call, if the effect has one (a
    /// plugin's values that were not numbers): ask after each frame, show it once.
    pub fn take_warning(&self) -> Option<String> {
        self.prepared.take_warning()
    }

    /// Renders a frame into a new buffer.
    pub fn render(&self, frame: &Frame) -> Result<Vec<u8>, EffectError> {
        let mut out = vec![0; frame.region.output_len()];
        self.render_into(frame, &mut out)?;
        Ok(out)
    }

    fn render_bands(&self, frame: &Frame, out: &mut [u8]) -> Result<(), EffectError> {
        let width = frame.region.output_width() as usize;
        let band_rows = (PIXELS_PER_BAND / width.max(1)).max(1);
        let render_band = |(band, chunk): (usize, &mut [u8])| {
            let first = (band * band_rows) as u32;
            let rows = (chunk.len() / (width * 4)) as u32;
            self.prepared.render(frame, first..first + rows, chunk)
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            out.par_chunks_mut(band_rows * width * 4).enumerate().try_for_each(render_band)
        }
        #[cfg(not(feature = "parallel"))]
        out.chunks_mut(band_rows * width * 4).enumerate().try_for_each(render_band)
    }
}
