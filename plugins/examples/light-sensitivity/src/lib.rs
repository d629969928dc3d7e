//! # ptm-plugin-light-sensitivity: where does the image change when the light moves?
//!
//! Effect `light-sensitivity`: a false-colour map of how fast each pixel's brightness changes
//! as the light moves away from its current direction: the length of the gradient of the
//! brightness with respect to the light (lu, lv). Flat, matte areas stay dark; relief, gloss
//! and edges that catch the light glow. Moving the light shows which features respond to which
//! direction, which helps choose raking angles and spot fitting artefacts.
//!
//! The gradient is a central difference over ±`h` = 0.05 along lu and along lv. Brightness is
//! linear in the coefficients, so the difference of two lights' folded weights (computed once
//! per call by the host, for any basis) gives the derivative at every pixel for the cost of one
//! more dot product. Near the rim of the light disc the host pulls sample lights onto the rim,
//! so the difference uses the distance between the lights actually sampled.

use ptm_plugin_api::{EffectSpec, FoldedWeights, ParamSpec, PluginEffect, RenderInput, to_byte};

/// The light-sensitivity effect.
pub struct LightSensitivity;

/// Half the distance between the two sample lights of each difference.
const H: f32 = 0.05;

impl PluginEffect for LightSensitivity {
    fn spec(&self) -> EffectSpec {
        EffectSpec::new(
            "light-sensitivity",
            "Light sensitivity",
            "False colour of how fast each pixel's brightness changes when the light moves from its current direction (gradient length with respect to lu, lv).",
        )
        .param(ParamSpec::float("gain", "Gain", "Scales the gradient before colouring.", 0.1, 20.0, 0.1, 1.0))
        .param(ParamSpec::choice(
            "measure",
            "Measure",
            "Absolute change (intensity per unit of lu, lv), or change relative to the brightness.",
            &["absolute", "relative"],
            0,
        ))
        .param(ParamSpec::choice("palette", "Palette", "Colour ramp, or grey.", &["heat", "grey"], 0))
    }

    fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
        let [lu, lv, _] = input.light();
        let d_du = derivative(input, [lu - H, lv], [lu + H, lv])?;
        let d_dv = derivative(input, [lu, lv - H], [lu, lv + H])?;
        let gain = input.float("gain");
        let relative = input.choice("measure") == 1;
        let grey = input.choice("palette") == 1;
        input.fill_brightness_lights(out, [&d_du, &d_dv, input.weights()], |_, [gu, gv, brightness]| {
            let mut amount = (gu * gu + gv * gv).sqrt() / 255.0;
            if relative {
                amount *= 255.0 / brightness.max(1.0);
            }
            let t = (amount * gain).clamp(0.0, 1.0);
            if grey {
                let v = to_byte(t * 255.0);
                [v, v, v, 255]
            } else {
                heat(t)
            }
        });
        Ok(())
    }
}

/// Where the host puts a light asked for at `p`: on the unit disc.
fn on_disc([u, v]: [f32; 2]) -> [f32; 2] {
    let r = (u * u + v * v).sqrt();
    if r > 1.0 { [u / r, v / r] } else { [u, v] }
}

/// Weights whose value at a pixel is the derivative of its brightness along the line from
/// light `a` to light `b`.
fn derivative(input: &RenderInput<'_>, a: [f32; 2], b: [f32; 2]) -> Result<FoldedWeights, String> {
    let (a, b) = (on_disc(a), on_disc(b));
    let distance = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let wa = input.weights_for(a[0], a[1])?;
    let wb = input.weights_for(b[0], b[1])?;
    Ok(wb.minus(&wa).scaled(1.0 / distance.max(1e-6)))
}

/// A dark-to-light ramp (black, indigo, crimson, orange, pale yellow) for t in 0..1: brightness
/// rises steadily, so the map also reads in grey.
pub fn heat(t: f32) -> [u8; 4] {
    const STOPS: [[f32; 3]; 5] =
        [[0.0, 0.0, 0.0], [60.0, 15.0, 110.0], [190.0, 30.0, 60.0], [245.0, 140.0, 20.0], [255.0, 250.0, 200.0]];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (x as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let [r, g, b] = [0, 1, 2].map(|c| to_byte(STOPS[i][c] + (STOPS[i + 1][c] - STOPS[i][c]) * f));
    [r, g, b, 255]
}

ptm_plugin_api::export_plugin!(
    name: "ptm-plugin-light-sensitivity",
    version: env!("CARGO_PKG_VERSION"),
    effects: [LightSensitivity],
);

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_plugin_api::testing::TestModel;

    #[test]
    fn a_map_that_ignores_the_light_is_black() {
        let rgba = TestModel::uniform(3, 2, 0, 0, 180).render(LightSensitivity, 0.2, 0.1, &[]).unwrap();
        assert!(rgba.chunks(4).all(|p| p == [0, 0, 0, 255]), "{rgba:?}");
    }

    #[test]
    fn the_gradient_of_a_linear_map_is_its_slope() {
        // Brightness 100·lu + 0·lv + 20: |∇| = 100, shown as grey 100 at gain 1.
        let rgba =
            TestModel::uniform(2, 2, 100, 0, 20).render(LightSensitivity, 0.0, 0.0, &[("palette", 1.0)]).unwrap();
        assert!(rgba.chunks(4).all(|p| p[0].abs_diff(100) <= 1 && p[3] == 255), "{rgba:?}");
    }

    #[test]
    fn gradients_along_lv_count_too_and_gain_scales() {
        let model = TestModel::uniform(1, 1, 0, 60, 20);
        let one = model.render(LightSensitivity, 0.0, 0.0, &[("palette", 1.0)]).unwrap();
        let three = model.render(LightSensitivity, 0.0, 0.0, &[("palette", 1.0), ("gain", 3.0)]).unwrap();
        assert!(one[0].abs_diff(60) <= 1, "{one:?}");
        assert!(three[0].abs_diff(180) <= 1, "{three:?}");
    }

    #[test]
    fn at_the_rim_the_difference_uses_the_lights_sampled() {
        // At lu = 1 the +H sample is pulled back onto the rim: still slope 100.
        let rgba =
            TestModel::uniform(1, 1, 100, 0, 20).render(LightSensitivity, 1.0, 0.0, &[("palette", 1.0)]).unwrap();
        assert!(rgba[0].abs_diff(100) <= 2, "{rgba:?}");
    }

    #[test]
    fn the_ramp_rises_in_brightness() {
        let luminance = |t: f32| {
            let [r, g, b, _] = heat(t);
            0.3 * f32::from(r) + 0.59 * f32::from(g) + 0.11 * f32::from(b)
        };
        assert!((0..10).all(|i| luminance(i as f32 / 10.0) < luminance((i + 1) as f32 / 10.0)));
    }
}
