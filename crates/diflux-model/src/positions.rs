//! The eight positions of the four-position method and how readings are assigned to them.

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

/// One of the eight nominal positions (see the positions table in `docs/reduction.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Position {
    /// β ≈ 0, φ − D ≈ 90°: magnetic east, upright.
    D1,
    /// β ≈ 0, φ − D ≈ 270°: magnetic west, upright.
    D2,
    /// β ≈ 180°, φ − D ≈ 270°: magnetic east, inverted.
    D3,
    /// β ≈ 180°, φ − D ≈ 90°: magnetic west, inverted.
    D4,
    /// φ − D ≈ 0, β ≈ 90° − I.
    I1,
    /// φ − D ≈ 0, β ≈ 270° − I.
    I2,
    /// φ − D ≈ 180°, β ≈ I − 90°.
    I3,
    /// φ − D ≈ 180°, β ≈ I + 90°.
    I4,
}

impl Position {
    /// All positions, D1 to I4.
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

    /// The half of the set this position belongs to.
    pub fn kind(self) -> Kind {
        match self {
            Position::D1 | Position::D2 | Position::D3 | Position::D4 => Kind::Declination,
            _ => Kind::Inclination,
        }
    }

    /// Index 0..8 in [`Position::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The nominal (φ, β) of this position for a field of declination `d` and inclination `i`.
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

    /// Deviation (Δφ, Δβ) of a pose from this position's nominal, each wrapped into (−π, π].
    pub fn deviation(self, phi: f64, beta: f64, d: f64, i: f64) -> (f64, f64) {
        let (p0, b0) = self.nominal(d, i);
        (wrap_pi(phi - p0), wrap_pi(beta - b0))
    }

    /// The position of `kind` nearest to (φ, β) for a field of declination `d`, inclination `i`.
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

    /// What the sensor does in this position, for messages.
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

    /// Parses "D1".."I4".
    pub fn parse(s: &str) -> Option<Position> {
        Position::ALL.into_iter().find(|p| p.to_string() == s)
    }
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self:?}")
    }
}

/// Default largest accepted distance of a reading from its nominal position.
pub const DEFAULT_MAX_STOP_DEVIATION: f64 = 5.0 * DEG;
