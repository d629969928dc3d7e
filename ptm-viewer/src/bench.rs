//! The viewer's own benchmark (`ptm-viewer --bench`): one light move on a large map, as the
//! render worker does it (render of the visible region at the resolution shown, plus the image
//! for the texture), for a fitted view and a 1:1 view. It prints every figure: the region, the
//! median, the range and the frames per second.

use std::sync::Arc;

use egui::{Rect, pos2, vec2};
use ptm_core::{Basis, Layout, Light, synthetic};
use ptm_transforms::{EffectRegistry, Frame, Params};
use web_time::Instant;

use crate::render::{RenderCore, ViewRequest};
use crate::view::ViewTransform;

/// The largest texture side egui-wgpu asks for (docs/rust-notes.md §1.2).
const MAX_TEXTURE_SIDE: u32 = 8192;

/// One measured case.
#[derive(Clone, Debug)]
pub struct BenchCase {
    /// "fit" or "1:1".
    pub view: &'static str,
    /// Output pixels rendered per light move.
    pub output: [u32; 2],
    /// Map pixels per output pixel.
    pub step: u32,
    /// Milliseconds per light move, sorted.
    pub millis: Vec<f64>,
}

impl BenchCase {
    /// The median time.
    pub fn median(&self) -> f64 {
        self.millis[self.millis.len() / 2]
    }
}

/// Light moves on a `side` × `side` LRGB map of noise in a `view` × … view, `moves` times per
/// case.
pub fn light_moves(side: u32, view: [f32; 2], moves: usize) -> Result<Vec<BenchCase>, String> {
    let map = Arc::new(synthetic::noise(side, side, Basis::Ptm, Layout::Lrgb, 11).map_err(|e| e.to_string())?);
    let viewport = Rect::from_min_size(pos2(0.0, 0.0), vec2(view[0], view[1]));
    let effect = EffectRegistry::with_builtins().default_effect().ok_or("no effect")?.clone();
    let views = [
        ("fit", ViewTransform::fitted([side, side], viewport)),
        ("1:1", ViewTransform { zoom: 1.0, centre: [side as f32 / 2.0; 2], fit: false }),
    ];
    let mut cases = Vec::new();
    for (name, transform) in views {
        let region = transform.visible_region(viewport, [side, side], 1.0, MAX_TEXTURE_SIDE).ok_or("not visible")?;
        let mut core = RenderCore::default();
        let mut millis = Vec::with_capacity(moves);
        // The first render prepares the effect (once per parameter change, not per move).
        for k in 0..=moves {
            let request = ViewRequest {
                map: map.clone(),
                effect: effect.clone(),
                params: Params::default(),
                frame: Frame { light: Light::from_angles(k as f32 * 0.1, 0.6), region },
                generation: k as u64,
            };
            let started = Instant::now();
            let out = core.render(&request).map_err(|f| f.message)?;
            let elapsed = started.elapsed().as_secs_f64() * 1000.0;
            std::hint::black_box(out);
            if k > 0 {
                millis.push(elapsed);
            }
        }
        millis.sort_by(f64::total_cmp);
        cases.push(BenchCase {
            view: name,
            output: [region.output_width(), region.output_height()],
            step: region.step,
            millis,
        });
    }
    Ok(cases)
}

/// The first view of one effect on a freshly read map: how long until its image shows
/// (preparation, normals included, plus the render of the fitted view), and a switch back to
/// it after another effect (the prepared effect is kept, so a render only).
#[derive(Clone, Debug)]
pub struct FirstView {
    /// The effect's name.
    pub effect: String,
    /// Milliseconds from choosing the effect to its image, the first time on this map.
    pub first_ms: f64,
    /// Milliseconds for the same after another effect was shown in between.
    pub back_ms: f64,
}

/// Times [`FirstView`] for each of `effects`, in order, on one fresh `side` × `side` LRGB map
/// of noise in a fitted `view`.
pub fn first_views(side: u32, view: [f32; 2], effects: &[&str]) -> Result<Vec<FirstView>, String> {
    let map = Arc::new(synthetic::noise(side, side, Basis::Ptm, Layout::Lrgb, 11).map_err(|e| e.to_string())?);
    let viewport = Rect::from_min_size(pos2(0.0, 0.0), vec2(view[0], view[1]));
    let region = ViewTransform::fitted([side, side], viewport)
        .visible_region(viewport, [side, side], 1.0, MAX_TEXTURE_SIDE)
        .ok_or("not visible")?;
    let registry = EffectRegistry::with_builtins();
    let mut core = RenderCore::default();
    let mut time = |name: &str, k: u64| -> Result<f64, String> {
        let effect = registry.lookup(name).map_err(|e| e.to_string())?.clone();
        let request = ViewRequest {
            map: map.clone(),
            effect,
            params: Params::default(),
            frame: Frame { light: Light::from_angles(k as f32 * 0.3, 0.6), region },
            generation: k,
        };
        let started = Instant::now();
        std::hint::black_box(core.render(&request).map_err(|f| f.message)?);
        Ok(started.elapsed().as_secs_f64() * 1000.0)
    };
    let mut out = Vec::new();
    for (k, name) in effects.iter().enumerate() {
        let first_ms = time(name, k as u64 * 3)?;
        time("directional", k as u64 * 3 + 1)?;
        let back_ms = time(name, k as u64 * 3 + 2)?;
        out.push(FirstView { effect: (*name).to_owned(), first_ms, back_ms });
    }
    Ok(out)
}

/// One run of [`first_effect_by_command`].
#[derive(Clone, Debug)]
pub struct CommandRun {
    /// Milliseconds from the command to the frame that shows the effect's image.
    pub total_ms: f64,
    /// Of which the normals job (0 if the effect needs none).
    pub normals_ms: f64,
}

/// The first view of `effect` chosen as the user chooses it, on a map just shown: the whole
/// viewer ([`ViewerApp`](crate::ViewerApp)) runs headless in a `view`-sized window with its
/// own render worker and jobs, shows a fresh `side` × `side` LRGB map of noise under the
/// default effect, then gets [`Command::SetEffect`](crate::Command::SetEffect); the time runs
/// until the frame whose texture holds the new effect's image. A fresh map per run, so that
/// every run computes the normals.
pub fn first_effect_by_command(
    side: u32,
    view: [f32; 2],
    effect: &str,
    runs: usize,
) -> Result<Vec<CommandRun>, String> {
    let ctx = egui::Context::default();
    let input = || egui::RawInput {
        screen_rect: Some(Rect::from_min_size(pos2(0.0, 0.0), vec2(view[0], view[1]))),
        max_texture_side: Some(MAX_TEXTURE_SIDE as usize),
        ..egui::RawInput::default()
    };
    let mut out = Vec::with_capacity(runs);
    for run in 0..runs {
        let map = synthetic::noise(side, side, Basis::Ptm, Layout::Lrgb, 11 + run as u64).map_err(|e| e.to_string())?;
        let options =
            crate::ViewerOptions { sample_size: Some(16), no_restore: true, ..crate::ViewerOptions::default() };
        let mut app = crate::ViewerApp::new(&ctx, options);
        app.show_generated(map, "bench");
        let frame = |app: &mut crate::ViewerApp| {
            let _ = ctx.run_ui(input(), |ui| app.show(ui));
        };
        // The default effect on screen first.
        let deadline = Instant::now() + std::time::Duration::from_secs(600);
        frame(&mut app);
        while !app.view_is_current() || app.is_busy() {
            if Instant::now() > deadline {
                return Err("the first view never showed".into());
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
            frame(&mut app);
        }
        let started = Instant::now();
        app.handle(crate::Command::SetEffect(effect.to_owned()));
        let mut normals_ms = 0.0;
        frame(&mut app);
        while !app.view_is_current() {
            if let Some(message) = app.render_error.clone() {
                return Err(message);
            }
            if Instant::now() > deadline {
                return Err(format!("{effect} never showed"));
            }
            let had_normals_job = app.is_computing_normals();
            std::thread::sleep(std::time::Duration::from_millis(1));
            frame(&mut app);
            if had_normals_job && !app.is_computing_normals() {
                normals_ms = started.elapsed().as_secs_f64() * 1000.0;
            }
        }
        if app.effect_name() != effect {
            return Err(format!("{effect} was not shown"));
        }
        out.push(CommandRun { total_ms: started.elapsed().as_secs_f64() * 1000.0, normals_ms });
    }
    Ok(out)
}
