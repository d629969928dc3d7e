//! Captures made in code: a known map rendered under chosen lights, as an 8-bit camera would
//! record it. Tests fit them back, benchmarks time the fit, samples are built from them.

use ptm_core::{FoldedWeights, Layout, Light, ReflectanceMap};
use rayon::prelude::*;

use crate::{Capture, Photo};

/// `n` lights spread evenly over the hemisphere above `min_elevation` (radians): a Fibonacci
/// spiral in the (lu, lv) disc, so no two lights repeat and every direction is covered.
pub fn spread_lights(n: usize, min_elevation: f32) -> Vec<Light> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let rim = min_elevation.cos();
    (0..n)
        .map(|i| {
            let r = rim * ((i as f32 + 0.5) / n as f32).sqrt();
            let azimuth = i as f32 * golden;
            Light::new(r * azimuth.cos(), r * azimuth.sin())
        })
        .collect()
}

/// The value of pixel `i` of `map` under the light folded into `fold` (one fold per coefficient
/// channel), unclamped, on the 0..255 scale.
#[inline]
pub(crate) fn predict(map: &ReflectanceMap, fold: &[FoldedWeights; 3], i: usize) -> [f32; 3] {
    let terms = map.basis().term_count();
    let value = |s: usize| {
        fold[s].constant + (0..terms).map(|j| f32::from(map.plane(s, j)[i]) * fold[s].factors()[j]).sum::<f32>()
    };
    match map.layout() {
        Layout::Lrgb => {
            let l = value(0) / 255.0;
            [0, 1, 2].map(|c| f32::from(map.albedo()[c][i]) * l)
        }
        Layout::Rgb => [value(0), value(1), value(2)],
        Layout::Lum => [value(0); 3],
    }
}

/// Renders `map` under each light into photographs (rounded and clamped to bytes), named
/// `synthetic_NNN.png`.
pub fn render_capture(map: &ReflectanceMap, lights: &[Light]) -> Capture {
    let photos = lights
        .iter()
        .enumerate()
        .map(|(k, &light)| {
            let fold = map.quantisation().fold_channels(&map.weights(light));
            let mut pixels = vec![0u8; map.pixel_count() * 3];
            pixels.par_chunks_mut(3 * 4096).enumerate().for_each(|(chunk, out)| {
                for (n, px) in out.chunks_exact_mut(3).enumerate() {
                    let rgb = predict(map, &fold, chunk * 4096 + n);
                    for (o, v) in px.iter_mut().zip(rgb) {
                        *o = v.round().clamp(0.0, 255.0) as u8;
                    }
                }
            });
            Photo { name: format!("synthetic_{k:03}.png"), light, pixels }
        })
        .collect();
    Capture::new(map.width(), map.height(), photos).expect("photographs rendered at the map's size")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_lights_stay_above_the_elevation() {
        let lights = spread_lights(40, 0.3);
        assert_eq!(lights.len(), 40);
        for l in &lights {
            assert!(l.lw() >= 0.3f32.sin() - 1e-5, "{l:?}");
        }
        assert!(lights.windows(2).all(|w| w[0] != w[1]));
    }
}
