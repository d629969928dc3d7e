//! The render time of `ptm render`'s code path, for the binding-overhead comparison of
//! `benches/render_overhead.py`: opens FILE, then per run prepares the effect and renders one
//! full frame into a new buffer, as `ptm render` does, and prints the median and range in ms.
//!
//! `cargo run --release -p ptm-python --example render_time -- FILE [RUNS] [EFFECT]`

use std::sync::Arc;
use std::time::Instant;

use ptm_core::Light;
use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let file = args.next().ok_or("usage: render_time FILE [RUNS] [EFFECT]")?;
    let runs: usize = args.next().map(|r| r.parse()).transpose()?.unwrap_or(15);
    let effect = args.next().unwrap_or_else(|| "directional".to_owned());
    let map = Arc::new(ptm_io::open(&file)?.map);
    let registry = EffectRegistry::with_builtins();
    let effect = registry.lookup(&effect)?.clone();
    let frame = Frame { light: Light::new(0.3, 0.5), region: Region::full(&map) };
    let mut times = Vec::with_capacity(runs);
    for run in 0..=runs {
        let t = Instant::now();
        let renderer = Renderer::new(Arc::clone(&effect), Arc::clone(&map), &Params::default())?;
        let rgba = renderer.render(&frame)?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        std::hint::black_box(rgba);
        // The first run warms caches and lazy data (normals), as the Python side's first call does.
        if run > 0 {
            times.push(ms);
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "rust {} runs: median {:.2} ms, range {:.2}–{:.2} ms",
        times.len(),
        times[times.len() / 2],
        times[0],
        times[times.len() - 1]
    );
    Ok(())
}
