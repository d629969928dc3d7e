//! `ptm bench [FILE] [--size N] [--threads T]`: times every effect and compares it with a
//! streaming baseline measured in the same run.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ptm_core::{Basis, Layout, ReflectanceMap};
use ptm_transforms::{EffectRegistry, Frame, LightPath, Params, Region, Renderer, baseline};

/// Arguments of `ptm bench`.
#[derive(clap::Args)]
pub struct Args {
    /// A file to time the effects on; without it, a generated N × N LRGB map.
    file: Option<PathBuf>,
    /// The side of the generated map.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u32).range(16..=16384))]
    size: u32,
    /// Worker threads (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: Option<u32>,
    /// Least time spent on each effect, in seconds.
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// Only the effects whose names contain this text.
    #[arg(long)]
    only: Option<String>,
    #[command(flatten)]
    plugins: super::plugins::PluginArgs,
}

/// Times the effects and prints the table.
pub fn run(args: Args) -> Result<()> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = args.threads {
        pool = pool.num_threads(t as usize);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let map = match &args.file {
        Some(path) => super::open_map(path)?,
        None => ptm_core::synthetic::noise(args.size, args.size, Basis::Ptm, Layout::Lrgb, 7)?,
    };
    let map = Arc::new(map);
    let min_time = Duration::from_secs_f64(args.seconds.clamp(0.01, 600.0));
    let registry = args.plugins.registry()?;
    pool.install(|| table(&registry, &map, min_time, args.only.as_deref(), pool.current_num_threads()))
}

/// Frame times of one effect (or the baseline): run at least `min_time` and 3 frames.
fn time_frames(min_time: Duration, mut frame: impl FnMut(usize) -> Result<()>) -> Result<Vec<f64>> {
    frame(0)?; // warm caches and lazy data
    let start = Instant::now();
    let mut times = Vec::new();
    while times.len() < 3 || (start.elapsed() < min_time && times.len() < 1000) {
        let t = Instant::now();
        frame(times.len() + 1)?;
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    Ok(times)
}

fn table(
    registry: &EffectRegistry,
    map: &Arc<ReflectanceMap>,
    min_time: Duration,
    only: Option<&str>,
    threads: usize,
) -> Result<()> {
    let pixels = map.pixel_count() as f64;
    let bytes = baseline::bytes_per_pixel(map);
    println!(
        "{} × {} {} {} map, {} thread(s); median frame of ≥ {:.1} s each",
        map.width(),
        map.height(),
        map.basis().label(),
        map.layout().name(),
        threads,
        min_time.as_secs_f64()
    );
    let mut out = vec![0u8; map.pixel_count() * 4];
    let base = time_frames(min_time, |_| {
        baseline::stream(map, &mut out);
        Ok(())
    })?;
    let base_median = median(&base);
    println!(
        "{:<22} {:>10} {:>10} {:>10} {:>13} {:>11}",
        "effect", "Mpixel/s", "ms/frame", "× baseline", "× directional", "prepare ms"
    );
    let row = |name: &str, times: &[f64], directional: Option<f64>, prepare: Option<f64>| {
        let m = median(times);
        println!(
            "{:<22} {:>10.1} {:>10.2} {:>10.2} {:>13} {:>11}",
            name,
            pixels / m / 1e6,
            m * 1e3,
            base_median / m,
            directional.map_or("".to_owned(), |d| format!("{:.2}", m / d)),
            prepare.map_or("".to_owned(), |p| format!("{:.0}", p * 1e3)),
        );
    };
    row(&format!("baseline ({bytes} B/px)"), &base, None, None);
    let path = LightPath::lissajous_seed();
    let region = Region::full(map);
    let mut directional = None;
    for effect in registry.iter() {
        let info = effect.info();
        if only.is_some_and(|o| !info.name.contains(o)) && info.name != "directional" {
            continue;
        }
        if let Err(why) = effect.supports(map.basis(), map.layout()) {
            println!("{:<22} (skipped: {why})", info.name);
            continue;
        }
        let t = Instant::now();
        let renderer = Renderer::new(Arc::clone(effect), Arc::clone(map), &Params::default())?;
        let prepare = t.elapsed().as_secs_f64();
        let times = time_frames(min_time, |i| {
            let frame = Frame { light: path.light_at(i as f32 * 10.0), region };
            renderer.render_into(&frame, &mut out)?;
            Ok(())
        })?;
        if info.name == "directional" {
            directional = Some(median(&times));
        }
        if only.is_none_or(|o| info.name.contains(o)) {
            row(&info.name, &times, directional, Some(prepare));
        }
    }
    Ok(())
}

fn median(sorted: &[f64]) -> f64 {
    sorted[sorted.len() / 2]
}
