//! Light directions in the PTM convention.

use serde::{Deserialize, Serialize};

/// A directional light, given by its projection (lu, lv) onto the texture plane.
///
/// +lu points right and +lv points up on the image (docs/formats.md §2.1, as RTIViewer);
/// lw = √(1 − lu² − lv²) points out of the surface towards the viewer. The constructor keeps
/// the light on or inside the unit disc, so `lw` is always real.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Light {
    lu: f32,
    lv: f32,
}

impl Default for Light {
    /// Straight overhead.
    fn default() -> Self {
        Self::OVERHEAD
    }
}

impl Light {
    /// The light straight above the surface: (0, 0, 1).
    pub const OVERHEAD: Light = Light { lu: 0.0, lv: 0.0 };

    /// A light at (lu, lv); points outside the unit disc are pulled onto its rim.
    /// Non-finite input gives the overhead light.
    pub fn new(lu: f32, lv: f32) -> Self {
        if !lu.is_finite() || !lv.is_finite() {
            return Self::OVERHEAD;
        }
        let r2 = lu * lu + lv * lv;
        if r2 > 1.0 {
            let r = r2.sqrt();
            Self { lu: lu / r, lv: lv / r }
        } else {
            Self { lu, lv }
        }
    }

    /// A light from a 3-D direction (x right, y up, z towards the viewer), normalised.
    /// A direction below the surface (z < 0) is reflected above it; a zero vector gives overhead.
    pub fn from_direction(x: f32, y: f32, z: f32) -> Self {
        let len = (x * x + y * y + z * z).sqrt();
        if len <= 0.0 || !len.is_finite() {
            return Self::OVERHEAD;
        }
        Self::new(x / len, y / len)
    }

    /// A light at azimuth `azimuth` (radians, counter-clockwise from +x) and elevation
    /// `elevation` (radians above the surface plane).
    pub fn from_angles(azimuth: f32, elevation: f32) -> Self {
        let r = elevation.cos();
        Self::new(r * azimuth.cos(), r * azimuth.sin())
    }

    /// The lu component (right).
    pub fn lu(self) -> f32 {
        self.lu
    }

    /// The lv component (up).
    pub fn lv(self) -> f32 {
        self.lv
    }

    /// The lw component (towards the viewer), derived: √(1 − lu² − lv²).
    pub fn lw(self) -> f32 {
        (1.0 - self.lu * self.lu - self.lv * self.lv).max(0.0).sqrt()
    }

    /// The unit 3-D direction (lu, lv, lw).
    pub fn direction(self) -> [f32; 3] {
        [self.lu, self.lv, self.lw()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_disc_is_pulled_onto_rim() {
        let l = Light::new(3.0, 4.0);
        assert!((l.lu() - 0.6).abs() < 1e-6 && (l.lv() - 0.8).abs() < 1e-6);
        assert_eq!(l.lw(), 0.0);
    }

    #[test]
    fn direction_is_unit_length() {
        let l = Light::from_direction(1.0, 2.0, 2.0);
        let [x, y, z] = l.direction();
        assert!(((x * x + y * y + z * z) - 1.0).abs() < 1e-5);
        assert!((z - 2.0 / 3.0).abs() < 1e-5);
    }

    #[test]
    fn nan_is_overhead() {
        assert_eq!(Light::new(f32::NAN, 0.0), Light::OVERHEAD);
        assert_eq!(Light::from_direction(0.0, 0.0, 0.0), Light::OVERHEAD);
    }
}
