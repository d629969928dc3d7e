//! The animated light: a phase advanced by a clock (a background thread on native, frame time
//! on the web) and a path that turns the phase into a light.
//!
//! The path is `ptm_transforms::LightPath::orbit` at a fixed elevation: the light circles the
//! object so that relief reveals itself from every side.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use ptm_core::Light;
use ptm_transforms::LightPath;

/// The elevation of the orbit, in degrees above the horizon.
pub const ORBIT_ELEVATION_DEG: f32 = 35.0;

/// The animation's shared state: written by the clock, read by the UI every frame.
#[derive(Debug)]
pub struct AnimationClock {
    /// Whether the light moves; the native clock thread stops when this is cleared.
    pub running: AtomicBool,
    /// Revolutions per second, as f32 bits.
    speed: AtomicU32,
    /// Turns done, in 0..1.
    phase: Mutex<f32>,
}

impl Default for AnimationClock {
    fn default() -> Self {
        Self { running: AtomicBool::new(false), speed: AtomicU32::new(0.1f32.to_bits()), phase: Mutex::new(0.0) }
    }
}

impl AnimationClock {
    /// Revolutions per second.
    pub fn speed(&self) -> f32 {
        f32::from_bits(self.speed.load(Ordering::Relaxed))
    }

    /// Sets the revolutions per second.
    pub fn set_speed(&self, speed: f32) {
        self.speed.store(speed.to_bits(), Ordering::Relaxed);
    }

    /// Moves the phase on by `seconds` at the current speed.
    pub fn advance(&self, seconds: f32) {
        let mut phase = self.phase.lock().unwrap_or_else(|e| e.into_inner());
        *phase = (*phase + seconds * self.speed()).rem_euclid(1.0);
    }

    /// Turns done, in 0..1.
    pub fn phase(&self) -> f32 {
        *self.phase.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Starts the orbit from the azimuth of `light`, so that switching the animation on does
    /// not make the light jump sideways.
    pub fn start_from(&self, light: Light) {
        let azimuth = light.lv().atan2(light.lu());
        *self.phase.lock().unwrap_or_else(|e| e.into_inner()) = (azimuth / std::f32::consts::TAU).rem_euclid(1.0);
    }

    /// The light at the current phase.
    pub fn light(&self) -> Light {
        orbit(self.phase())
    }
}

/// The light at `phase` turns along the orbit.
pub fn orbit(phase: f32) -> Light {
    // A period of one time unit makes the path's time the phase in turns.
    LightPath::orbit(ORBIT_ELEVATION_DEG.to_radians(), 1.0).light_at(phase)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advancing_moves_the_light_around_at_the_orbit_elevation() {
        let clock = AnimationClock::default();
        clock.set_speed(0.25);
        clock.start_from(Light::new(1.0, 0.0));
        let a = clock.light();
        clock.advance(1.0);
        let b = clock.light();
        assert!((clock.phase() - 0.25).abs() < 1e-5);
        assert!(a.lu() > 0.8 && b.lv() > 0.8, "{a:?} → {b:?}");
        let elevation = b.lw().asin().to_degrees();
        assert!((elevation - ORBIT_ELEVATION_DEG).abs() < 0.01);
    }
}
