//! # ptm-plugin-slope: how steep is the surface, in degrees?
//!
//! Effect `slope`: the angle between each pixel's recovered normal and the view direction
//! (+z, straight out of the surface), in degrees, or the gradient tan(angle). It is a scalar
//! effect (ABI 1.1): the plugin computes one number per pixel and the host colours it through
//! the colour map the user picks, over the range the user sets, and draws the legend; a value
//! that is not a number is shown in magenta and counted in a warning.
//!
//! The slope depends on the map and the measure, not on the light, so it is computed once per
//! parameter change in [`PluginEffect::prepare`] and each frame only reads it back.

use ptm_plugin_api::{ColourMap, EffectSpec, ParamSpec, PluginEffect, PrepareInput, RenderInput, State};

/// The slope effect.
pub struct Slope;

/// The slopes of every map pixel, made by `prepare`.
struct Slopes(Vec<f32>);

impl PluginEffect for Slope {
    fn spec(&self) -> EffectSpec {
        EffectSpec::new(
            "slope",
            "Slope (degrees)",
            "The angle between the surface normal and the view direction, in degrees (or its tangent), coloured through a colour map.",
        )
        .param(ParamSpec::choice(
            "measure",
            "Measure",
            "The angle in degrees, or the gradient tan(angle) (rise over run).",
            &["degrees", "gradient"],
            0,
        ))
        .with_normals()
        .ignores_light()
        .scalar(0.0, 45.0, ColourMap::Viridis)
    }

    fn prepare(&self, input: &PrepareInput<'_>) -> Result<Option<State>, String> {
        let gradient = input.choice("measure") == 1;
        let pixels = input.width() as usize * input.height() as usize;
        let slopes = (0..pixels)
            .map(|i| {
                let [x, y, z] = input.normal(i).ok_or("the host gave no normals")?;
                Ok(slope([x, y, z], gradient))
            })
            .collect::<Result<Vec<f32>, String>>()?;
        Ok(Some(Box::new(Slopes(slopes))))
    }

    fn render_scalar(&self, input: &RenderInput<'_>, out: &mut [f32]) -> Result<(), String> {
        let Slopes(slopes) = input.state::<Slopes>().ok_or("prepare made no slopes")?;
        input.fill_scalar(out, |index| slopes[index]);
        Ok(())
    }
}

/// The slope of a surface with unit normal `n` (z out of the surface): the angle from +z in
/// degrees, or tan of it. A normal pointing into the surface (z ≤ 0, a fitting artefact) has
/// no finite gradient: NaN, which the host shows in magenta and counts.
pub fn slope(n: [f32; 3], gradient: bool) -> f32 {
    let [x, y, z] = n;
    let run = z;
    let rise = (x * x + y * y).sqrt();
    if gradient { if run <= 0.0 { f32::NAN } else { rise / run } } else { rise.atan2(run).to_degrees() }
}

ptm_plugin_api::export_plugin!(name: "ptm-plugin-slope", version: env!("CARGO_PKG_VERSION"), effects: [Slope]);

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_plugin_api::testing::TestModel;

    #[test]
    fn a_flat_surface_has_no_slope_and_a_tilted_one_has_its_angle() {
        assert_eq!(slope([0.0, 0.0, 1.0], false), 0.0);
        let tilted = [30f32.to_radians().sin(), 0.0, 30f32.to_radians().cos()];
        assert!((slope(tilted, false) - 30.0).abs() < 1e-4);
        assert!((slope(tilted, true) - 30f32.to_radians().tan()).abs() < 1e-5);
        assert!(slope([1.0, 0.0, 0.0], true).is_nan(), "vertical: no finite gradient");
    }

    #[test]
    fn the_values_reach_the_host_one_per_pixel() {
        // TestModel's normals point straight up: slope 0 everywhere.
        let values = TestModel::uniform(3, 2, 0, 0, 100).render_scalar(Slope, 0.3, 0.2, &[]).unwrap();
        assert_eq!(values, [0.0; 6]);
        let mut model = TestModel::uniform(2, 1, 0, 0, 100);
        let (s, c) = 40f32.to_radians().sin_cos();
        model.normals = Some([vec![(s * 32767.0) as i16; 2], vec![0; 2], vec![(c * 32767.0) as i16; 2]]);
        let values = model.render_scalar(Slope, 0.0, 0.0, &[]).unwrap();
        assert!(values.iter().all(|v| (v - 40.0).abs() < 0.01), "{values:?}");
    }
}
