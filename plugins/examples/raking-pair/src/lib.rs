//! # ptm-plugin-raking-pair: two opposite raking lights in two colours
//!
//! Effect `raking-pair`: lights the surface with two raking (grazing) lights from opposite
//! sides, one in each colour, and adds them. Slopes facing one light take its colour, slopes
//! facing the other take the other's, flat areas mix to a neutral tone, so the direction of
//! every slope of faint relief (inscriptions, tool marks, brush strokes) shows in one image.
//! The pair turns with the light: the first light comes from the current light's azimuth, the
//! second from the opposite side, both at `elevation` degrees above the surface.

use ptm_plugin_api::{EffectSpec, ParamSpec, PluginEffect, RenderInput, to_byte};

/// The two-colour raking-light effect.
pub struct RakingPair;

impl PluginEffect for RakingPair {
    fn spec(&self) -> EffectSpec {
        EffectSpec::new(
            "raking-pair",
            "Two-colour raking pair",
            "Two grazing lights from opposite sides, in two colours, added: slopes facing each way take each colour. The pair turns with the light's azimuth.",
        )
        .param(ParamSpec::float("elevation", "Elevation (°)", "Height of both lights above the surface.", 2.0, 60.0, 1.0, 15.0))
        .param(ParamSpec::colour("first", "First colour", "Colour of the light from the current azimuth.", [255, 140, 30]))
        .param(ParamSpec::colour("second", "Second colour", "Colour of the light from the opposite side.", [30, 150, 255]))
        .param(ParamSpec::float("gain", "Gain", "Brightness of the sum.", 0.1, 4.0, 0.05, 1.0))
    }

    fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
        let [first, second] = pair(input.light(), input.float("elevation"));
        let first_weights = input.weights_for(first[0], first[1])?;
        let second_weights = input.weights_for(second[0], second[1])?;
        let gain = input.float("gain") / 255.0;
        let tint = |name: &str| input.colour(name).map(|c| f32::from(c) * gain);
        let (first_tint, second_tint) = (tint("first"), tint("second"));
        input.fill_relit_lights(out, [&first_weights, &second_weights], |_, [a, b]| {
            let [r, g, b] = [0, 1, 2].map(|c| to_byte(a[c] * first_tint[c] + b[c] * second_tint[c]));
            [r, g, b, 255]
        });
        Ok(())
    }
}

/// The (lu, lv) of the two lights: at the azimuth of `light` (or +x if it is overhead) and
/// opposite, `elevation_deg` above the surface.
pub fn pair(light: [f32; 3], elevation_deg: f32) -> [[f32; 2]; 2] {
    let azimuth = if light[0] == 0.0 && light[1] == 0.0 { 0.0 } else { light[1].atan2(light[0]) };
    let r = elevation_deg.to_radians().cos();
    let (s, c) = azimuth.sin_cos();
    [[r * c, r * s], [-r * c, -r * s]]
}

ptm_plugin_api::export_plugin!(name: "ptm-plugin-raking-pair", version: env!("CARGO_PKG_VERSION"), effects: [RakingPair]);

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_plugin_api::testing::TestModel;

    #[test]
    fn the_pair_is_opposite_and_low() {
        let [a, b] = pair([0.0, 0.5, 0.866], 30.0);
        assert!(a[0].abs() < 1e-6 && (a[1] - 0.866).abs() < 1e-3, "{a:?}");
        assert_eq!(b, [-a[0], -a[1]]);
    }

    #[test]
    fn a_slope_facing_the_first_light_takes_its_colour() {
        // Brightness 100 + 100·lu: faces +lu. Light from +lu: the first (warm) light wins.
        let model = TestModel::uniform(1, 1, 100, 0, 100);
        let facing = model.render(RakingPair, 0.5, 0.0, &[]).unwrap();
        assert!(facing[0] > facing[2], "{facing:?}");
        // Turn the light round: now the second (cool) light faces the slope.
        let away = model.render(RakingPair, -0.5, 0.0, &[]).unwrap();
        assert!(away[2] > away[0], "{away:?}");
    }

    #[test]
    fn a_flat_surface_gets_the_sum_of_both_colours() {
        // Brightness 120 under every light: each light contributes colour · 120 / 255.
        let rgba = TestModel::uniform(1, 1, 0, 0, 120).render(RakingPair, 0.3, 0.3, &[]).unwrap();
        let expected =
            [255 + 30, 140 + 150, 30 + 255].map(|c: u32| (c as f32 * 120.0 / 255.0).round().min(255.0) as u8);
        assert_eq!(&rgba[..3], &expected);
    }
}
