//! # ptm-plugin-cavity: cavity and curvature shading from the surface normals
//!
//! Effect `cavity`: measures how the surface bends around each pixel from the recovered
//! normals, and either shades the relit image with it (cavities darker, ridges lighter, like
//! the "cavity" pass of 3-D renderers) or shows it as a diverging false-colour map (concave
//! blue, convex red). Tool marks, incisions and worn relief read at a glance under any light.
//!
//! The measure is the divergence of the normal field's slope components over a window of
//! ±`radius` map pixels (scaled by the view's sampling step, so the look does not change with
//! zoom): κ = (n_x(x + r) − n_x(x − r) + n_y(y − r) − n_y(y + r)) / 2, with +y up on the image.
//! A dome spreads its normals outwards (κ > 0), a bowl gathers them (κ < 0). Pixels beyond the
//! map's edge repeat the edge. This needs neighbouring pixels, which no built-in pointwise
//! effect can do, so the effect declares [`EffectSpec::neighbourhood`] and asks for normals.

use ptm_plugin_api::{EffectSpec, ParamSpec, PluginEffect, RenderInput, to_byte};

/// The cavity / curvature effect.
pub struct Cavity;

/// Output modes, in the order of the `mode` choice.
const MODES: [&str; 2] = ["shade", "curvature"];

impl PluginEffect for Cavity {
    fn spec(&self) -> EffectSpec {
        EffectSpec::new(
            "cavity",
            "Cavity shading",
            "Shades the relit surface by its local curvature from the normals: cavities darker, ridges lighter; or shows the curvature in false colour (concave blue, convex red).",
        )
        .param(ParamSpec::choice("mode", "Mode", "Shade the relit image, or show the curvature alone.", &MODES, 0))
        .param(ParamSpec::float("strength", "Strength", "How strongly curvature changes the output.", 0.0, 8.0, 0.1, 2.0))
        .param(ParamSpec::int("radius", "Radius", "Half the window, in map pixels at full size.", 1, 16, 2))
        .neighbourhood()
        .with_normals()
    }

    fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
        let strength = input.float("strength");
        let curvature_only = input.choice("mode") == 1;
        let region = input.region();
        let radius = (input.int("radius") as u32).saturating_mul(region.step);
        let (width, height) = (input.width(), input.height());
        let normal_at = |x: u32, y: u32| input.normal(input.index(x.min(width - 1), y.min(height - 1)));
        let mut failure = None;
        input.fill_pointwise(out, |index| {
            let (x, y) = ((index % width as usize) as u32, (index / width as usize) as u32);
            let samples = [
                normal_at(x.saturating_sub(radius), y),
                normal_at(x.saturating_add(radius), y),
                normal_at(x, y.saturating_sub(radius)),
                normal_at(x, y.saturating_add(radius)),
            ];
            let [Some(left), Some(right), Some(up), Some(down)] = samples else {
                failure = Some("the host gave no normals");
                return [0, 0, 0, 255];
            };
            let kappa = curvature(left, right, up, down);
            if curvature_only {
                curvature_colour(kappa * strength)
            } else {
                let factor = (1.0 + strength * kappa).clamp(0.0, 2.0);
                let [r, g, b] = input.relit_rgb(index, input.weights()).map(|c| to_byte(c * factor));
                [r, g, b, 255]
            }
        });
        failure.map_or(Ok(()), |f| Err(f.to_owned()))
    }
}

/// κ from the normals left, right, above and below a pixel (+y up): positive on domes and
/// ridges, negative in bowls and grooves, 0 on planes of any tilt.
pub fn curvature(left: [f32; 3], right: [f32; 3], up: [f32; 3], down: [f32; 3]) -> f32 {
    0.5 * ((right[0] - left[0]) + (up[1] - down[1]))
}

/// A diverging colour for a signed amount: white at 0, towards blue below, red above (±1 full).
pub fn curvature_colour(t: f32) -> [u8; 4] {
    let t = t.clamp(-1.0, 1.0);
    let (warm, cool) = ([200.0, 30.0, 30.0], [30.0, 60.0, 200.0]);
    let target = if t >= 0.0 { warm } else { cool };
    let a = t.abs();
    let [r, g, b] = target.map(|c: f32| to_byte(235.0 + (c - 235.0) * a));
    [r, g, b, 255]
}

ptm_plugin_api::export_plugin!(name: "ptm-plugin-cavity", version: env!("CARGO_PKG_VERSION"), effects: [Cavity]);

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_plugin_api::testing::TestModel;

    /// A 9 × 9 map whose normals are those of a dome (`sign` = 1) or a bowl (−1).
    fn curved(sign: f32) -> TestModel {
        let mut model = TestModel::uniform(9, 9, 0, 0, 200);
        let normals = model.normals.as_mut().unwrap();
        for y in 0..9 {
            for x in 0..9 {
                let (u, v) = (sign * (x as f32 - 4.0) / 8.0, sign * (4.0 - y as f32) / 8.0);
                let z = (1.0 - u * u - v * v).sqrt();
                let i = y * 9 + x;
                normals[0][i] = (u * 32767.0) as i16;
                normals[1][i] = (v * 32767.0) as i16;
                normals[2][i] = (z * 32767.0) as i16;
            }
        }
        model
    }

    fn centre(rgba: &[u8]) -> [u8; 4] {
        let i = (4 * 9 + 4) * 4;
        [rgba[i], rgba[i + 1], rgba[i + 2], rgba[i + 3]]
    }

    #[test]
    fn planes_have_no_curvature_at_any_tilt() {
        let n = [0.3, -0.2, 0.933];
        assert_eq!(curvature(n, n, n, n), 0.0);
    }

    #[test]
    fn a_dome_is_lighter_and_a_bowl_darker_than_flat() {
        let plain = TestModel::uniform(9, 9, 0, 0, 200).render(Cavity, 0.0, 0.0, &[]).unwrap();
        let dome = curved(1.0).render(Cavity, 0.0, 0.0, &[]).unwrap();
        let bowl = curved(-1.0).render(Cavity, 0.0, 0.0, &[]).unwrap();
        // Flat normals leave the relit value (200 under any light for this map) untouched.
        assert_eq!(centre(&plain), [200, 200, 200, 255]);
        assert!(centre(&dome)[0] > centre(&plain)[0], "{:?} vs {:?}", centre(&dome), centre(&plain));
        assert!(centre(&bowl)[0] < centre(&plain)[0], "{:?} vs {:?}", centre(&bowl), centre(&plain));
    }

    #[test]
    fn curvature_mode_is_red_on_domes_and_blue_in_bowls() {
        let dome = centre(&curved(1.0).render(Cavity, 0.0, 0.0, &[("mode", 1.0)]).unwrap());
        let bowl = centre(&curved(-1.0).render(Cavity, 0.0, 0.0, &[("mode", 1.0)]).unwrap());
        assert!(dome[0] > dome[2], "{dome:?}");
        assert!(bowl[2] > bowl[0], "{bowl:?}");
    }

    #[test]
    fn without_normals_it_is_an_error_not_a_crash() {
        let mut model = TestModel::uniform(4, 4, 0, 0, 100);
        model.normals = None;
        let err = model.render(Cavity, 0.0, 0.0, &[]).unwrap_err();
        assert!(err.contains("normals"), "{err}");
    }
}
