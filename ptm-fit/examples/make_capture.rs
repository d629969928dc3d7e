//! Writes a generated capture for timing `ptm fit` as a user runs it: N JPEG photographs of
//! W × H (quality 90) of a bumpy, coloured, partly glossy surface with a little sensor noise, lit
//! from N directions spread over the hemisphere, and the light file `lights.lp` naming them.
//!
//! `cargo run --release -p ptm-fit --example make_capture -- DIR N W H` (default 50 of
//! 1024 × 1024). The photographs are made and encoded one per thread, so memory stays at a few
//! photographs whatever N is. Used by scripts/fit-bench.sh.

use std::io::Write;
use std::path::PathBuf;

use image::codecs::jpeg::JpegEncoder;
use ptm_core::synthetic::SeededRng;
use ptm_fit::synthetic::spread_lights;
use rayon::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        return Err("usage: make_capture DIR [N [W [H]]]".into());
    };
    let number = |i: usize, default: u32| args.get(i).map_or(Ok(default), |s| s.parse::<u32>());
    let (count, width) = (number(1, 50)? as usize, number(2, 1024)?);
    let height = number(3, width)?;
    std::fs::create_dir_all(&dir)?;
    let lights = spread_lights(count, 0.2);
    lights.par_iter().enumerate().try_for_each(|(k, &light)| -> Result<(), String> {
        let [lx, ly, lz] = light.direction();
        let (w, h) = (width as usize, height as usize);
        let mut pixels = vec![0u8; w * h * 3];
        let mut noise = vec![0u8; w * 3];
        let mut rng = SeededRng::new(k as u64 + 1);
        for (y, row) in pixels.chunks_exact_mut(w * 3).enumerate() {
            rng.fill(&mut noise);
            for (x, (px, n)) in row.chunks_exact_mut(3).zip(noise.chunks_exact(3)).enumerate() {
                let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
                let (nx, ny) = (0.4 * (u * 40.0).sin() * (v * 7.0).cos(), 0.4 * (v * 33.0).sin());
                let nz = (1.0 - nx * nx - ny * ny).max(0.0).sqrt();
                let diffuse = (nx * lx + ny * ly + nz * lz).max(0.0);
                let half = [lx, ly, lz + 1.0];
                let norm = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt();
                let gloss = ((nx * half[0] + ny * half[1] + nz * half[2]) / norm).max(0.0).powi(20);
                let albedo = [0.55 + 0.4 * (u * 9.0).sin(), 0.5 + 0.3 * (v * 5.0).cos(), 0.35];
                for ((o, a), &r) in px.iter_mut().zip(albedo).zip(n) {
                    let value = 255.0 * (0.05 + 0.8 * a * diffuse + 0.2 * gloss) + (f32::from(r) / 255.0 - 0.5) * 6.0;
                    *o = value.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        let path = dir.join(format!("photo_{k:03}.jpg"));
        let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut out = std::io::BufWriter::new(file);
        JpegEncoder::new_with_quality(&mut out, 90)
            .encode(&pixels, width, height, image::ExtendedColorType::Rgb8)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        out.flush().map_err(|e| format!("{}: {e}", path.display()))
    })?;
    let mut lp = format!("{count}\n");
    for (k, light) in lights.iter().enumerate() {
        let [x, y, z] = light.direction();
        lp += &format!("photo_{k:03}.jpg {x:.9} {y:.9} {z:.9}\n");
    }
    std::fs::write(dir.join("lights.lp"), lp)?;
    println!("{count} photographs of {width} × {height} and lights.lp in {}", dir.display());
    Ok(())
}
