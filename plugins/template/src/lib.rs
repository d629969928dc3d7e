//! # ptm-plugin-template: the plugin to copy
//!
//! One pointwise effect, `exposure`: the relit image (as the built-in directional light shows
//! it) brightened or darkened by a number of photographic stops, with an optional gamma. It is
//! small on purpose: copy this crate, rename it, change [`Exposure::spec`] and
//! [`expose_pixel`], and build it with `cargo build --release` (docs/plugins.md).

use ptm_plugin_api::{EffectSpec, ParamSpec, PluginEffect, RenderInput, to_byte};

/// The effect: directional relighting × 2^stops, then an optional display gamma.
pub struct Exposure;

/// The effect's stable name (`--effect exposure`).
pub const NAME: &str = "exposure";

impl PluginEffect for Exposure {
    fn spec(&self) -> EffectSpec {
        EffectSpec::new(
            NAME,
            "Exposure (plugin template)",
            "The relit surface brightened or darkened by a number of photographic stops, with an optional gamma.",
        )
        .param(ParamSpec::float("stops", "Stops", "Brightness change: +1 doubles, −1 halves.", -6.0, 6.0, 0.1, 0.0))
        .param(ParamSpec::float(
            "gamma",
            "Gamma",
            "Display gamma applied after the exposure (1 = none).",
            0.2,
            5.0,
            0.05,
            1.0,
        ))
    }

    fn render(&self, input: &RenderInput<'_>, out: &mut [u8]) -> Result<(), String> {
        let gain = input.float("stops").exp2();
        let inverse_gamma = 1.0 / input.float("gamma");
        // `fill_relit` relights 256 pixels at a time in vectorised loops; the closure only does
        // this effect's own arithmetic. The gamma test is taken out of the loop: left
        // inside, the compiler may evaluate `powf` for every pixel and select afterwards.
        if inverse_gamma == 1.0 {
            input.fill_relit(out, input.weights(), |_, rgb| expose_pixel(rgb, gain, 1.0));
        } else {
            input.fill_relit(out, input.weights(), |_, rgb| expose_pixel(rgb, gain, inverse_gamma));
        }
        Ok(())
    }
}

/// The per-pixel arithmetic of the effect: `rgb` (0..255 relit colour) × `gain`, then the
/// display curve 255·(v/255)^(1/γ). Public so that the plugin-overhead benchmark runs exactly
/// this code built in.
#[inline]
pub fn expose_pixel(rgb: [f32; 3], gain: f32, inverse_gamma: f32) -> [u8; 4] {
    let curve = |v: f32| {
        let v = (v * gain).clamp(0.0, 255.0);
        if inverse_gamma == 1.0 { v } else { 255.0 * (v / 255.0).powf(inverse_gamma) }
    };
    [to_byte(curve(rgb[0])), to_byte(curve(rgb[1])), to_byte(curve(rgb[2])), 255]
}

ptm_plugin_api::export_plugin!(name: "ptm-plugin-template", version: env!("CARGO_PKG_VERSION"), effects: [Exposure]);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_stop_doubles_and_clamps() {
        assert_eq!(expose_pixel([10.0, 100.0, 200.0], 2.0, 1.0), [20, 200, 255, 255]);
        assert_eq!(expose_pixel([10.0, 100.0, 200.0], 0.5, 1.0), [5, 50, 100, 255]);
    }

    #[test]
    fn gamma_brightens_mid_tones_and_keeps_ends() {
        let [lo, mid, hi, _] = expose_pixel([0.0, 64.0, 255.0], 1.0, 1.0 / 2.2);
        assert_eq!((lo, hi), (0, 255));
        assert!(mid > 64, "{mid}");
    }

    #[test]
    fn spec_declares_both_controls() {
        let spec = Exposure.spec();
        assert_eq!(spec.name, NAME);
        assert_eq!(spec.params.iter().map(|p| p.name.as_str()).collect::<Vec<_>>(), ["stops", "gamma"]);
    }
}
