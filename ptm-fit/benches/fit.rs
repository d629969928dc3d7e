//! The fitter's benchmark: fits N photographs of S × S (default 50 of 2048 × 2048, generated
//! here, not read from disk) and prints the throughput in Mpixel·images/s and the peak memory
//! (VmHWM of /proc/self/status) against the decoded photographs' size.
//!
//! `cargo bench -p ptm-fit --bench fit` runs it; `PTM_FIT_BENCH_IMAGES`, `PTM_FIT_BENCH_SIZE` and
//! `PTM_FIT_BENCH_REPEAT` change the capture and the number of timed runs, `RAYON_NUM_THREADS`
//! the threads. Throughput counts the fitted pixels times the photographs, from decoded bytes to
//! the quantised map (both passes); decoding files is not included.

use std::time::Instant;

use ptm_core::{Basis, Layout};
use ptm_fit::synthetic::spread_lights;
use ptm_fit::{Capture, FitOptions, Photo, assess, fit};
use rayon::prelude::*;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A kibibyte figure of /proc/self/status, e.g. VmHWM (peak resident memory).
fn status_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// CPU seconds (user + system) this process has used, from /proc/self/stat (100 ticks a second).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after_name = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    // Fields 14 and 15 of the file (utime, stime) are the 12th and 13th after the name.
    let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (ticks(11) + ticks(12)) / 100.0
}

/// Resets VmHWM to the current resident size (Linux: writing 5 to clear_refs).
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// A bumpy, coloured, partly glossy surface photographed under `lights`: each photograph is
/// computed straight into its bytes, so nothing but the photographs stays in memory.
fn capture(size: u32, images: usize) -> Capture {
    let lights = spread_lights(images, 0.2);
    let photos = lights
        .iter()
        .enumerate()
        .map(|(k, &light)| {
            let [lx, ly, lz] = light.direction();
            let mut pixels = vec![0u8; size as usize * size as usize * 3];
            pixels.par_chunks_mut(size as usize * 3).enumerate().for_each(|(y, row)| {
                for (x, px) in row.chunks_exact_mut(3).enumerate() {
                    let (u, v) = (x as f32 / size as f32, y as f32 / size as f32);
                    let (nx, ny) = (0.4 * (u * 40.0).sin() * (v * 7.0).cos(), 0.4 * (v * 33.0).sin());
                    let nz = (1.0 - nx * nx - ny * ny).max(0.0).sqrt();
                    let diffuse = (nx * lx + ny * ly + nz * lz).max(0.0);
                    let half = [lx, ly, lz + 1.0];
                    let h = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt();
                    let gloss = ((nx * half[0] + ny * half[1] + nz * half[2]) / h).max(0.0).powi(20);
                    let albedo = [0.55 + 0.4 * (u * 9.0).sin(), 0.5 + 0.3 * (v * 5.0).cos(), 0.35];
                    for (o, a) in px.iter_mut().zip(albedo) {
                        *o = (255.0 * (0.05 + 0.8 * a * diffuse + 0.2 * gloss)).round().clamp(0.0, 255.0) as u8;
                    }
                }
            });
            Photo { name: format!("bench_{k:03}"), light, pixels }
        })
        .collect();
    Capture::new(size, size, photos).expect("generated photographs of the capture's size")
}

fn main() {
    let images = env("PTM_FIT_BENCH_IMAGES", 50);
    let size = env("PTM_FIT_BENCH_SIZE", 2048) as u32;
    let repeat = env("PTM_FIT_BENCH_REPEAT", 3).max(1);
    let capture = capture(size, images);
    let decoded = capture.decoded_bytes() as f64;
    let work = capture.pixel_count() as f64 * images as f64 / 1e6;
    println!(
        "capture: {images} photographs of {size} × {size}, decoded {:.1} MiB; {} rayon threads, {} loops; RSS after generating {:.1} MiB",
        decoded / 1048576.0,
        rayon::current_num_threads(),
        ptm_core::simd::unit_name(),
        status_kib("VmRSS:").unwrap_or(0) as f64 / 1024.0
    );
    for (layout, basis) in
        [(Layout::Lrgb, Basis::Ptm), (Layout::Rgb, Basis::Ptm), (Layout::Rgb, Basis::Hsh { order: 3 })]
    {
        let options = FitOptions { basis, layout, ..FitOptions::default() };
        let peak_reset = reset_peak();
        let mut rates = Vec::new();
        let mut per_cpu_second = Vec::new();
        let mut kept = false;
        for _ in 0..repeat {
            let (started, cpu) = (Instant::now(), cpu_seconds());
            let fitted = fit(&capture, &options, None).expect("the generated capture fits");
            rates.push(work / started.elapsed().as_secs_f64());
            per_cpu_second.push(work / (cpu_seconds() - cpu));
            kept = fitted.kept_floats;
        }
        per_cpu_second.sort_by(f64::total_cmp);
        let peak = status_kib("VmHWM:").unwrap_or(0) as f64 * 1024.0;
        rates.sort_by(f64::total_cmp);
        println!(
            "fit {:<16} {:<4}: {:7.1} Mpixel·images/s wall clock (min {:.1}, max {:.1} over {repeat} runs); {:.1} per CPU-second (min {:.1}, max {:.1}); floats kept: {kept}; peak memory {:.1} MiB = {:.3} × the decoded photographs{}",
            basis.label(),
            layout.name(),
            rates[rates.len() / 2],
            rates[0],
            rates[rates.len() - 1],
            per_cpu_second[per_cpu_second.len() / 2],
            per_cpu_second[0],
            per_cpu_second[per_cpu_second.len() - 1],
            peak / 1048576.0,
            peak / decoded,
            if peak_reset { "" } else { " (peak not reset: includes earlier runs)" }
        );
    }
    let fitted = fit(&capture, &FitOptions::default(), None).expect("the generated capture fits");
    let started = Instant::now();
    let report = assess(&capture, &fitted.map, &[]);
    println!(
        "quality report (LRGB): {:.1} Mpixel·images/s; PSNR over all photographs {:.2} dB",
        work / started.elapsed().as_secs_f64(),
        report.fitted.map_or(f64::NAN, |s| s.psnr)
    );
}
