//! `ptm bench [FILE] [--size N] [--layout L] [--basis B] [--threads T]`: times the normal
//! solver and every effect, and compares them with a streaming baseline measured in the same
//! run; and measures each effect's peak heap (preparation and frames) with a counting
//! allocator, in MB and as a multiple of the map's coefficient bytes plus the output buffer
//! (docs/safety.md states the targets).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use ptm_core::{Basis, Layout, NormalMap, ReflectanceMap};
use ptm_transforms::{EffectRegistry, Frame, LightPath, Params, Region, Renderer, baseline};

use crate::outln;

/// The heap of the `ptm` binary, counted: every allocation adds its size and every release
/// takes it off, so the peak between two resets is what a step of the bench held at most. A few
/// atomic operations per allocation; the pixel loops do not allocate. Both layers hand
/// `alloc_zeroed` and `realloc` to the system allocator as they are, so a zeroed buffer is the
/// kernel's fresh pages and a growing vector may grow in place: every command of the binary runs
/// under this allocator, and one that zeroed and copied itself cost `ptm fit` 5 % of its time.
#[global_allocator]
static HEAP: peakmem_alloc::PeakMemAlloc<&stats_alloc::StatsAlloc<std::alloc::System>> =
    peakmem_alloc::PeakMemAlloc::new(&LIVE);

/// The live bytes of the heap (the peak layer above only knows its peak since a reset).
static LIVE: stats_alloc::StatsAlloc<std::alloc::System> = stats_alloc::StatsAlloc::system();

/// The heap's live bytes when the peak was last reset.
static BASE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Heap bytes held at most since the last [`reset_peak`] (or since the start).
fn peak_usage() -> usize {
    use peakmem_alloc::PeakMemAllocTrait;
    BASE.load(std::sync::atomic::Ordering::Relaxed) + HEAP.get_peak_memory()
}

/// Starts a new peak from the bytes held now.
fn reset_peak() {
    use peakmem_alloc::PeakMemAllocTrait;
    let stats = LIVE.stats();
    BASE.store(stats.bytes_allocated - stats.bytes_deallocated, std::sync::atomic::Ordering::Relaxed);
    HEAP.reset_peak_memory();
}

/// Bytes per MB in the table (decimal, as the map sizes in the docs).
const MB: f64 = 1e6;

/// Arguments of `ptm bench`.
#[derive(clap::Args)]
pub struct Args {
    /// A file to time the effects on; without it, a generated N × N map of random bytes.
    file: Option<PathBuf>,
    /// The side of the generated map.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u32).range(16..=16384))]
    size: u32,
    /// The layout of the generated map.
    #[arg(long, default_value = "lrgb", value_parser = ["lrgb", "rgb", "lum"])]
    layout: String,
    /// The basis of the generated map: the PTM biquadratic or HSH of order 2 to 4.
    #[arg(long, default_value = "ptm", value_parser = ["ptm", "hsh2", "hsh3", "hsh4"])]
    basis: String,
    #[command(flatten)]
    threads: super::ThreadArgs,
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
    let map = match &args.file {
        Some(path) => super::open_map(path)?,
        None => {
            let layout = match args.layout.as_str() {
                "rgb" => Layout::Rgb,
                "lum" => Layout::Lum,
                _ => Layout::Lrgb,
            };
            let basis = match args.basis.as_str() {
                "hsh2" => Basis::Hsh { order: 2 },
                "hsh3" => Basis::Hsh { order: 3 },
                "hsh4" => Basis::Hsh { order: 4 },
                _ => Basis::Ptm,
            };
            ptm_core::synthetic::noise(args.size, args.size, basis, layout, 7)?
        }
    };
    let mut map = Arc::new(map);
    let min_time = Duration::from_secs_f64(args.seconds.clamp(0.01, 600.0));
    let registry = args.plugins.registry()?;
    args.threads.install(|| table(&registry, &mut map, min_time, args.only.as_deref(), rayon::current_num_threads()))
}

/// Frame times of one effect (or the baseline), each frame rendered into `out`: run at least
/// `min_time` and 3 frames.
fn time_frames(
    min_time: Duration,
    out: &mut [u8],
    frame: impl FnMut(usize, &mut [u8]) -> Result<()>,
) -> Result<Vec<f64>> {
    let (times, _) = time_frames_beside(min_time, out, frame, None::<fn(usize, &mut [u8]) -> Result<()>>)?;
    Ok(times)
}

/// [`time_frames`], with frames of `beside` (when given) between the frames, timed apart: both
/// sorted lists of times. The ratio of their medians then compares the two under the same load,
/// which on a shared machine drifts by more than the effects differ. They alternate in batches
/// of at least [`BATCH`] rather than frame by frame: alternating frames of half a millisecond
/// (a map in cache) measured the baseline at up to 2.7 times its time alone, presumably the
/// processor's clock settling after each switch between integer and floating-point vector code.
fn time_frames_beside(
    min_time: Duration,
    out: &mut [u8],
    mut frame: impl FnMut(usize, &mut [u8]) -> Result<()>,
    mut beside: Option<impl FnMut(usize, &mut [u8]) -> Result<()>>,
) -> Result<(Vec<f64>, Vec<f64>)> {
    frame(0, out)?; // warm caches and lazy data
    if let Some(b) = &mut beside {
        b(0, out)?;
    }
    let start = Instant::now();
    let (mut times, mut beside_times) = (Vec::new(), Vec::new());
    while times.len() < 3 || (start.elapsed() < min_time && times.len() < 1000) {
        let (batch, first) = (Instant::now(), times.len());
        while times.len() == first || (batch.elapsed() < BATCH && times.len() < first + 100) {
            let t = Instant::now();
            frame(times.len() + 1, out)?;
            times.push(t.elapsed().as_secs_f64());
        }
        if let Some(b) = &mut beside {
            for i in first..times.len() {
                let t = Instant::now();
                b(i + 1, out)?;
                beside_times.push(t.elapsed().as_secs_f64());
            }
        }
    }
    times.sort_by(f64::total_cmp);
    beside_times.sort_by(f64::total_cmp);
    Ok((times, beside_times))
}

/// One kind of frame timed beside another ([`time_frames_beside`]): frame index, output.
type FrameFn<'a> = Box<dyn FnMut(usize, &mut [u8]) -> Result<()> + 'a>;

/// The least time of a batch of one kind of frame in [`time_frames_beside`].
const BATCH: Duration = Duration::from_millis(50);

fn table(
    registry: &EffectRegistry,
    map: &mut Arc<ReflectanceMap>,
    min_time: Duration,
    only: Option<&str>,
    threads: usize,
) -> Result<()> {
    let pixels = map.pixel_count() as f64;
    let bytes = baseline::bytes_per_pixel(map);
    // The map's own pixel data (coefficients and colour), before any normals are cached.
    let coefficient_bytes: usize = map.planes().iter().chain(map.albedo()).map(Vec::len).sum();
    outln!(
        "{} × {} {} {} map, {} thread(s), {} loops; median frame of ≥ {:.1} s each; × directional: over the \
         median of directional frames run between the effect's, and directional's × baseline over baseline \
         frames run between its own",
        map.width(),
        map.height(),
        map.basis().label(),
        map.layout().name(),
        threads,
        ptm_core::simd::unit_name(),
        min_time.as_secs_f64()
    );
    let mut out = vec![0u8; map.pixel_count() * 4];
    let own = (coefficient_bytes + out.len()) as f64;
    outln!(
        "peak: heap during preparation and frames, map and output included; × (map + out) is over the map's {:.1} MB \
         of coefficients plus the {:.1} MB output (target ≤ {:.2}, i.e. 2 × map + out)",
        coefficient_bytes as f64 / MB,
        out.len() as f64 / MB,
        (2 * coefficient_bytes + out.len()) as f64 / own,
    );
    let mut run_peak = 0usize;
    // Starts the measurement of one row: the peak so far is kept for the run, then reset.
    let mut start_peak = || {
        run_peak = run_peak.max(peak_usage());
        reset_peak();
    };
    start_peak();
    let base = time_frames(min_time, &mut out, |_, out| {
        baseline::stream(map, out);
        Ok(())
    })?;
    let base_peak = peak_usage();
    let base_median = median(&base);
    outln!(
        "{:<22} {:>10} {:>10} {:>10} {:>13} {:>11} {:>9} {:>12}",
        "effect",
        "Mpixel/s",
        "ms/frame",
        "× baseline",
        "× directional",
        "prepare ms",
        "peak MB",
        "× (map + out)"
    );
    // `base`: the baseline's median frame to compare with (`base_median`, or that of baseline
    // frames run between the row's own).
    let row = |name: &str, times: &[f64], base: f64, directional: Option<f64>, prepare: Option<f64>, peak: usize| {
        let m = median(times);
        outln!(
            "{:<22} {:>10.1} {:>10.2} {:>10.2} {:>13} {:>11} {:>9.1} {:>12.2}",
            name,
            pixels / m / 1e6,
            m * 1e3,
            base / m,
            directional.map_or("".to_owned(), |d| format!("{:.2}", m / d)),
            prepare.map_or("".to_owned(), |p| format!("{:.0}", p * 1e3)),
            peak as f64 / MB,
            peak as f64 / own,
        );
    };
    row(&format!("baseline ({bytes} B/px)"), &base, base_median, None, None, base_peak);
    // The normals are computed once per map and cached on it: this is the preparation that
    // specular, environment, diffuse gain, normal-usm and the normals view share.
    if only.is_none_or(|o| "normals (prepare)".contains(o)) {
        start_peak();
        let times = time_frames(min_time, &mut out, |_, _| {
            std::hint::black_box(NormalMap::compute(map));
            Ok(())
        })?;
        row("normals (prepare)", &times, base_median, None, Some(median(&times)), peak_usage());
    }
    let path = LightPath::lissajous_seed();
    let region = Region::full(map);
    let directional = registry.get("directional");
    for effect in registry.iter() {
        let info = effect.info();
        if only.is_some_and(|o| !info.name.contains(o)) {
            continue;
        }
        if let Err(why) = effect.supports(map.basis(), map.layout()) {
            outln!("{:<22} (skipped: {why})", info.name);
            continue;
        }
        // Each effect starts from the map as opened: no preparation of an earlier effect kept
        // and no normals cached, so its prepare time and its peak are its own.
        Renderer::release_kept();
        if let Some(map) = Arc::get_mut(map) {
            map.forget_normals();
        }
        start_peak();
        let t = Instant::now();
        let renderer = Renderer::new(Arc::clone(effect), Arc::clone(map), &Params::default())?;
        let prepare = t.elapsed().as_secs_f64();
        // Directional frames between the effect's, and baseline frames between directional's
        // (directional prepares nothing and allocates nothing of its own, so the peak stays the
        // effect's).
        let is_directional = info.name == "directional";
        let plain = match &directional {
            Some(d) if !is_directional => Some(Renderer::new(Arc::clone(d), Arc::clone(map), &Params::default())?),
            _ => None,
        };
        let render = |renderer: &Renderer, i: usize, out: &mut [u8]| -> Result<()> {
            let frame = Frame { light: path.light_at(i as f32 * 10.0), region };
            renderer.render_into(&frame, out)?;
            Ok(())
        };
        let beside: Option<FrameFn<'_>> = match &plain {
            Some(p) => Some(Box::new(move |i, out| render(p, i, out))),
            None if is_directional => Some(Box::new(|_, out| {
                baseline::stream(map, out);
                Ok(())
            })),
            None => None,
        };
        let (times, beside) = time_frames_beside(min_time, &mut out, |i, out| render(&renderer, i, out), beside)?;
        let peak = peak_usage();
        drop((renderer, plain));
        let (base, directional) = if is_directional {
            (median(&beside), Some(median(&times)))
        } else {
            (base_median, (!beside.is_empty()).then(|| median(&beside)))
        };
        row(&info.name, &times, base, directional, Some(prepare), peak);
    }
    start_peak();
    outln!(
        "whole run: peak {:.1} MB = {:.2} × the map's coefficient bytes (target ≤ 2.5 ×)",
        run_peak as f64 / MB,
        run_peak as f64 / coefficient_bytes as f64
    );
    Ok(())
}

fn median(sorted: &[f64]) -> f64 {
    sorted[sorted.len() / 2]
}
