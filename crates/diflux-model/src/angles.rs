//! Angle units and wrapping. Everything inside the model is in radians.

use std::f64::consts::{PI, TAU};

/// Radians per degree.
pub const DEG: f64 = PI / 180.0;
/// Radians per minute of arc.
pub const ARCMIN: f64 = DEG / 60.0;
/// Radians per second of arc.
pub const ARCSEC: f64 = DEG / 3600.0;

/// Wraps an angle into (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// Wraps an angle into [0, 2π).
pub fn wrap_tau(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU { 0.0 } else { w }
}

/// Converts radians to seconds of arc.
pub fn to_arcsec(a: f64) -> f64 {
    a / ARCSEC
}

/// Returns the circular mean of angles (radians), in (-π, π]: the direction of the sum of
/// their unit vectors, so that 359° and 1° average to 0°, not 180°.
pub fn circular_mean(angles: impl IntoIterator<Item = f64>) -> f64 {
    let (s, c) = angles
        .into_iter()
        .fold((0.0, 0.0), |(s, c), a| (s + a.sin(), c + a.cos()));
    s.atan2(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_stays_in_range() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_tau(-0.5) - (TAU - 0.5)).abs() < 1e-12);
        assert!((circular_mean([359.0 * DEG, 1.0 * DEG])).abs() < 1e-12);
    }
}
