//! Light paths for animation: functions from time to light direction, which a viewer drives.
//!
//! The seed's Java viewer moved the light along (cos 0.02 t, sin 0.03 t) with t in frames
//! (docs/peer-viewers.md §3.7, `PTMFrame.java`): a Lissajous figure that sweeps the whole light
//! disc. An orbit circles the surface at a fixed elevation.

use ptm_core::Light;
use serde::{Deserialize, Serialize};

/// A path of the light over time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LightPath {
    /// A circle at a fixed distance from the centre of the light disc.
    Orbit {
        /// Distance from overhead in lu/lv units (0..1; 1 is grazing).
        radius: f32,
        /// Radians per time unit, counter-clockwise.
        speed: f32,
        /// The angle at time 0, radians from +lu.
        phase: f32,
    },
    /// (radius · cos(fu · t), radius · sin(fv · t)).
    Lissajous {
        /// Extent in lu/lv units (0..1).
        radius: f32,
        /// Angular frequency along lu, radians per time unit.
        fu: f32,
        /// Angular frequency along lv, radians per time unit.
        fv: f32,
    },
}

impl LightPath {
    /// The seed's path: (cos 0.02 t, sin 0.03 t), t in frames.
    pub fn lissajous_seed() -> Self {
        Self::Lissajous { radius: 1.0, fu: 0.02, fv: 0.03 }
    }

    /// An orbit at `elevation` radians above the surface taking `period` time units a turn.
    pub fn orbit(elevation: f32, period: f32) -> Self {
        let speed = if period.abs() > f32::EPSILON { std::f32::consts::TAU / period } else { 0.0 };
        Self::Orbit { radius: elevation.cos().abs().min(1.0), speed, phase: 0.0 }
    }

    /// The light at time `t`.
    pub fn light_at(&self, t: f32) -> Light {
        match *self {
            Self::Orbit { radius, speed, phase } => {
                let a = phase + speed * t;
                Light::new(radius * a.cos(), radius * a.sin())
            }
            Self::Lissajous { radius, fu, fv } => Light::new(radius * (fu * t).cos(), radius * (fv * t).sin()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_path_is_the_java_viewers() {
        let p = LightPath::lissajous_seed();
        let l = p.light_at(10.0);
        // (cos 0.2, sin 0.3) lies outside the unit disc, so it is pulled onto the rim.
        let (u, v) = (0.2f32.cos(), 0.3f32.sin());
        let r = (u * u + v * v).sqrt();
        assert!((l.lu() - u / r).abs() < 1e-5 && (l.lv() - v / r).abs() < 1e-5);
        assert_ne!(p.light_at(0.0), p.light_at(50.0));
    }

    #[test]
    fn orbit_keeps_its_elevation_and_closes_after_a_period() {
        let p = LightPath::orbit(std::f32::consts::FRAC_PI_4, 100.0);
        for t in [0.0f32, 13.0, 47.0, 88.0] {
            let l = p.light_at(t);
            assert!((l.lw() - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-4, "{l:?}");
        }
        let (a, b) = (p.light_at(5.0), p.light_at(105.0));
        assert!((a.lu() - b.lu()).abs() < 1e-4 && (a.lv() - b.lv()).abs() < 1e-4);
        assert!((p.light_at(25.0).lv() - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-4);
    }
}
