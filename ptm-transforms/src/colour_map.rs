//! Colour maps for analysis effects that compute one number per pixel (slope, curvature, change
//! with the light): [`ColourMap`] turns a value into a colour, and [`Legend`] is what a viewer
//! needs to draw the key beside the image (the range, colour stops, tick values).
//!
//! The maps are piecewise-linear in sRGB between published stops: viridis from its five-colour
//! palette (perceptually uniform, readable in grey and by most colour-blind readers; van der
//! Walt and Smith's matplotlib default), Moreland's cool-warm diverging map (its end points and
//! grey midpoint, "Diverging Color Maps for Scientific Visualization", 2009), and plain grey.
//! The stops are not the full 256-entry tables, so colours differ from those by a few levels.

use serde::{Deserialize, Serialize};

use crate::{EffectInfo, ParamValue, Params};

/// A colour map for one-number-per-pixel output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ColourMap {
    /// Dark blue through green to yellow; for values with one direction (slope, change).
    #[default]
    Viridis,
    /// Blue, grey, red; for signed values centred on zero (curvature).
    CoolWarm,
    /// Black to white.
    Grey,
}

/// The colour shown where a value is not finite (NaN or infinite): magenta, in no map.
pub const NON_FINITE_COLOUR: [u8; 3] = [255, 0, 255];

const VIRIDIS: [[u8; 3]; 5] =
    [[0x44, 0x01, 0x54], [0x3b, 0x52, 0x8b], [0x21, 0x91, 0x8c], [0x5e, 0xc9, 0x62], [0xfd, 0xe7, 0x25]];
const COOL_WARM: [[u8; 3]; 3] = [[0x3b, 0x4c, 0xc0], [0xdd, 0xdd, 0xdd], [0xb4, 0x04, 0x26]];
const GREY: [[u8; 3]; 2] = [[0, 0, 0], [255, 255, 255]];

impl ColourMap {
    /// Every map, in menu order.
    pub const ALL: [ColourMap; 3] = [ColourMap::Viridis, ColourMap::CoolWarm, ColourMap::Grey];

    /// The stable name (`viridis`, `cool-warm`, `grey`), used in parameters and saved state.
    pub fn name(self) -> &'static str {
        match self {
            ColourMap::Viridis => "viridis",
            ColourMap::CoolWarm => "cool-warm",
            ColourMap::Grey => "grey",
        }
    }

    /// The map of a stable name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The colours the map interpolates between, evenly spaced from 0 to 1.
    pub fn stops(self) -> &'static [[u8; 3]] {
        match self {
            ColourMap::Viridis => &VIRIDIS,
            ColourMap::CoolWarm => &COOL_WARM,
            ColourMap::Grey => &GREY,
        }
    }

    /// The colour at `t` in 0..=1 (clamped); [`NON_FINITE_COLOUR`] for NaN.
    #[inline]
    pub fn colour(self, t: f32) -> [u8; 3] {
        if t.is_nan() {
            return NON_FINITE_COLOUR;
        }
        let stops = self.stops();
        let x = t.clamp(0.0, 1.0) * (stops.len() - 1) as f32;
        let i = (x as usize).min(stops.len() - 2);
        let f = x - i as f32;
        let (a, b) = (stops[i], stops[i + 1]);
        [0, 1, 2].map(|c| (f32::from(a[c]) + (f32::from(b[c]) - f32::from(a[c])) * f).round() as u8)
    }

    /// Maps `values` (one per pixel) from `range` onto RGBA8 in `out` (four bytes per value)
    /// and returns how many values were not finite (drawn in [`NON_FINITE_COLOUR`]).
    pub fn fill(self, values: &[f32], range: ScalarRange, out: &mut [u8]) -> usize {
        let span = range.max - range.min;
        let scale = if span != 0.0 { 1.0 / span } else { 0.0 };
        let mut non_finite = 0;
        for (v, px) in values.iter().zip(out.as_chunks_mut::<4>().0) {
            let [r, g, b] = if v.is_finite() {
                self.colour((v - range.min) * scale)
            } else {
                non_finite += 1;
                NON_FINITE_COLOUR
            };
            *px = [r, g, b, 255];
        }
        non_finite
    }

    /// The key for values in `range`: the colour stops at their values and `ticks` (≥ 2)
    /// evenly spaced tick values from `min` to `max`.
    pub fn legend(self, range: ScalarRange, ticks: usize) -> Legend {
        let stops = self.stops();
        let at = |i: usize, n: usize| range.min + (range.max - range.min) * i as f32 / (n - 1) as f32;
        let ticks = ticks.max(2);
        Legend {
            colour_map: self,
            range,
            stops: stops.iter().enumerate().map(|(i, c)| (at(i, stops.len()), *c)).collect(),
            ticks: (0..ticks).map(|i| at(i, ticks)).collect(),
        }
    }
}

impl std::fmt::Display for ColourMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The values that map onto the two ends of a colour map; values outside take the end colours.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalarRange {
    /// The value shown in the first colour.
    pub min: f32,
    /// The value shown in the last colour.
    pub max: f32,
}

/// What a viewer needs to draw a colour map's key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Legend {
    /// The map.
    pub colour_map: ColourMap,
    /// The values at its ends.
    pub range: ScalarRange,
    /// Each colour stop at the value it shows (draw a gradient between them).
    pub stops: Vec<(f32, [u8; 3])>,
    /// Values to label along the key, from `range.min` to `range.max`.
    pub ticks: Vec<f32>,
}

/// The names of the parameters that choose a scalar effect's colour map and range (plugin
/// hosts add them to scalar effects; a built-in may declare them too).
pub const SCALAR_PARAMS: [&str; 3] = ["colour-map", "range-min", "range-max"];

/// The colour map and range an effect with the [`SCALAR_PARAMS`] shows under `params`
/// (defaults from its descriptors); `None` for an effect without them.
pub fn scalar_choice(info: &EffectInfo, params: &Params) -> Option<(ColourMap, ScalarRange)> {
    let [map, low, high] = SCALAR_PARAMS.map(|name| {
        let desc = info.params.iter().find(|p| p.name == name)?;
        Some(params.get(name).unwrap_or(&desc.default).clone())
    });
    let ParamValue::Choice(map) = map? else { return None };
    let (Some(ParamValue::Float(min)), Some(ParamValue::Float(max))) = (low, high) else { return None };
    Some((ColourMap::from_name(&map)?, ScalarRange { min, max }))
}

/// The legend (five ticks) a viewer draws beside a scalar effect's image; `None` for effects
/// without the [`SCALAR_PARAMS`].
pub fn legend_for(info: &EffectInfo, params: &Params) -> Option<Legend> {
    scalar_choice(info, params).map(|(map, range)| map.legend(range, 5))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_middle_are_the_published_stops() {
        assert_eq!(ColourMap::Viridis.colour(0.0), [0x44, 0x01, 0x54]);
        assert_eq!(ColourMap::Viridis.colour(0.5), [0x21, 0x91, 0x8c]);
        assert_eq!(ColourMap::Viridis.colour(1.0), [0xfd, 0xe7, 0x25]);
        assert_eq!(ColourMap::CoolWarm.colour(0.5), [0xdd, 0xdd, 0xdd]);
        assert_eq!(ColourMap::Grey.colour(0.25), [64, 64, 64]);
        assert_eq!(ColourMap::Grey.colour(-3.0), [0, 0, 0], "clamped");
        assert_eq!(ColourMap::Grey.colour(f32::NAN), NON_FINITE_COLOUR);
        for map in ColourMap::ALL {
            assert_eq!(ColourMap::from_name(map.name()), Some(map));
        }
    }

    #[test]
    fn fill_maps_the_range_and_counts_non_finite_values() {
        let mut out = [0u8; 16];
        let values = [10.0, 20.0, f32::NAN, f32::INFINITY];
        let bad = ColourMap::Grey.fill(&values, ScalarRange { min: 10.0, max: 20.0 }, &mut out);
        assert_eq!(bad, 2);
        assert_eq!(out, [0, 0, 0, 255, 255, 255, 255, 255, 255, 0, 255, 255, 255, 0, 255, 255]);
    }

    #[test]
    fn the_legend_puts_stops_and_ticks_on_the_range() {
        let legend = ColourMap::Viridis.legend(ScalarRange { min: -1.0, max: 1.0 }, 3);
        assert_eq!(legend.ticks, [-1.0, 0.0, 1.0]);
        assert_eq!(legend.stops.len(), 5);
        assert_eq!(legend.stops[2], (0.0, [0x21, 0x91, 0x8c]));
    }
}
