//! Float helpers for the per-pixel loops that must stay vector code.

/// `v` rounded to the nearest integer (ties to even), for |v| < 2²²: adding 1.5 · 2²³, whose
/// unit in the last place is 1, leaves the rounded value in the low mantissa bits, read back by
/// an integer subtraction of the bits. Two vector instructions per lane, where `v.round() as
/// i32` is a library call and a scalar saturating conversion per lane. Outside the range (NaN
/// and infinities included) the result is meaningless: callers clamp first.
#[inline(always)]
pub fn round_to_i32(v: f32) -> i32 {
    const ROUND: f32 = 12_582_912.0;
    (v + ROUND).to_bits() as i32 - ROUND.to_bits() as i32
}

/// The byte of a whole number in 0..=255 held as an f64 (already rounded and clamped): its bits
/// after adding 2⁵², whose lowest byte is the number. `as u8` gives the same byte, and both give
/// 0 for a NaN widened from an f32 (whose lowest 29 bits are zero); but its conversion
/// (saturating) stays a scalar instruction per value, which made the fitter's nearest-plane
/// rounding loop a scalar one.
#[inline(always)]
pub fn whole_byte(v: f64) -> u8 {
    debug_assert!(v.is_nan() || (v == v.round() && (0.0..=255.0).contains(&v)), "{v}");
    (v + 4_503_599_627_370_496.0).to_bits() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bytes of the float's bits are those of `as u8` for every value the rounding makes.
    #[test]
    fn whole_bytes_are_the_saturating_casts() {
        for n in 0..=255u8 {
            assert_eq!(whole_byte(f64::from(n)), n);
        }
        assert_eq!(whole_byte(-0.0), 0);
        let nan = f64::from(f32::NAN);
        assert_eq!(whole_byte(nan), nan as u8);
    }

    #[test]
    fn rounds_to_nearest_with_ties_to_even() {
        for (v, r) in [(0.0, 0), (0.49, 0), (0.5, 0), (1.5, 2), (2.5, 2), (-0.5, 0), (-1.5, -2), (-2.6, -3)] {
            assert_eq!(round_to_i32(v), r, "{v}");
        }
        for i in -40_000..40_000 {
            let v = i as f32 * 0.37;
            assert_eq!(round_to_i32(v), v.round_ties_even() as i32, "{v}");
        }
    }
}
