//! The eight positions of the four-position method, their nominal angles, and how a reading
//! is matched to the nearest of them.

use crate::angles::{DEG, wrap_pi};
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;

/// Which half of a set a reading belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Declination: sensor horizontal, perpendicular to the magnetic meridian.
    Declination,
    /// Inclination: sensor in the magnetic meridian, perpendicular to the field.
    Inclination,
}

/// One of the eight positions of a set, named as in the positions table of
/// `docs/reduction.md`. φ is the sensor's true azimuth, β the horizontal-axis angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Position {
    /// Sensor pointing magnetic east, upright: β ≈ 0, φ − D ≈ 90°.
    D1,
    /// Sensor pointing magnetic west, upright: β ≈ 0, φ − D ≈ 270°.
    D2,
    /// Sensor pointing magnetic east, inverted: β ≈ 180°, φ − D ≈ 270°.
    D3,
    /// Sensor pointing magnetic west, inverted: β ≈ 180°, φ − D ≈ 90°.
    D4,
    /// North face, sensor perpendicular to the field: φ − D ≈ 0, β ≈ 90° − I.
    I1,
    /// North face, sensor perpendicular to the field: φ − D ≈ 0, β ≈ 270° − I.
    I2,
    /// South face, sensor perpendicular to the field: φ − D ≈ 180°, β ≈ I − 90°.
    I3,
    /// South face, sensor perpendicular to the field: φ − D ≈ 180°, β ≈ I + 90°.
    I4,
}

impl Position {
    /// Lists all eight positions in order, D1 to I4.
    pub const ALL: [Position; 8] = [
        Position::D1,
        Position::D2,
        Position::D3,
        Position::D4,
        Position::I1,
        Position::I2,
        Position::I3,
        Position::I4,
    ];

    /// Returns the half of the set this position belongs to.
    pub fn kind(self) -> Kind {
        match self {
            Position::D1 | Position::D2 | Position::D3 | Position::D4 => Kind::Declination,
            _ => Kind::Inclination,
        }
    }

    /// Returns the position's index (0 to 7) in [`Position::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Returns the nominal angles (φ, β) of this position for a field of declination `d` and
    /// inclination `i`.
    pub fn nominal(self, d: f64, i: f64) -> (f64, f64) {
        match self {
            Position::D1 => (d + FRAC_PI_2, 0.0),
            Position::D2 => (d + 3.0 * FRAC_PI_2, 0.0),
            Position::D3 => (d + 3.0 * FRAC_PI_2, PI),
            Position::D4 => (d + FRAC_PI_2, PI),
            Position::I1 => (d, FRAC_PI_2 - i),
            Position::I2 => (d, 3.0 * FRAC_PI_2 - i),
            Position::I3 => (d + PI, i - FRAC_PI_2),
            Position::I4 => (d + PI, i + FRAC_PI_2),
        }
    }

    /// Returns how far the angles (`phi`, `beta`) are from this position's nominal angles, as
    /// (Δφ, Δβ), each wrapped into (−π, π].
    pub fn deviation(self, phi: f64, beta: f64, d: f64, i: f64) -> (f64, f64) {
        let (p0, b0) = self.nominal(d, i);
        (wrap_pi(phi - p0), wrap_pi(beta - b0))
    }

    /// Returns the position of `kind` whose nominal angles are nearest to (`phi`, `beta`), for
    /// a field of declination `d` and inclination `i`; the distance is the larger of |Δφ| and
    /// |Δβ|.
    pub fn nearest(kind: Kind, phi: f64, beta: f64, d: f64, i: f64) -> Position {
        let candidates: &[Position] = match kind {
            Kind::Declination => &Position::ALL[..4],
            Kind::Inclination => &Position::ALL[4..],
        };
        let mut best = candidates[0];
        let mut best_dist = f64::INFINITY;
        for &p in candidates {
            let (dp, db) = p.deviation(phi, beta, d, i);
            let dist = dp.abs().max(db.abs());
            if dist < best_dist {
                best = p;
                best_dist = dist;
            }
        }
        best
    }

    /// Says in a few words where the sensor points in this position, for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Position::D1 => "magnetic east, upright",
            Position::D2 => "magnetic west, upright",
            Position::D3 => "magnetic east, inverted",
            Position::D4 => "magnetic west, inverted",
            Position::I1 => "north face, β ≈ 90° − I",
            Position::I2 => "north face, β ≈ 270° − I",
            Position::I3 => "south face, β ≈ I − 90°",
            Position::I4 => "south face, β ≈ I + 90°",
        }
    }

    /// Parses a position's name, "D1" to "I4"; `None` for anything else.
    pub fn parse(s: &str) -> Option<Position> {
        Position::ALL.into_iter().find(|p| p.to_string() == s)
    }
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self:?}")
    }
}

/// Farthest a reading may be from its position's nominal angles unless the set says
/// otherwise: 5°.
pub const DEFAULT_MAX_STOP_DEVIATION: f64 = 5.0 * DEG;
