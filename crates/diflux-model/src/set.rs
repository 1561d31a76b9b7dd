//! A set of readings as the reduction takes it: φ already turned into true azimuth, and
//! every value in the model's units (radians, nT, seconds).

use crate::instrument::Pose;
use crate::positions::{DEFAULT_MAX_STOP_DEVIATION, Kind, Position};

/// How the station's variometer is oriented.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orientation {
    /// Components h (magnetic north), e (magnetic east), z (down).
    Hez,
    /// Components x (geographic north), y (east), z (down).
    Xyz,
}

/// One fluxgate reading with everything needed to reduce it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// Which half of the set the reading belongs to: declination or inclination.
    pub kind: Kind,
    /// The position the reading was taken in, when whoever made the set knows it; without
    /// it the reduction assigns the nearest position of the reading's kind.
    pub position: Option<Position>,
    /// Time of the reading in seconds (any fixed epoch; the set format uses Unix time).
    pub time: f64,
    /// The axis angles and vertical-axis tilt at the reading, with φ as true azimuth.
    pub pose: Pose,
    /// Fluxgate output S (nT), with the probe's configured sign already applied.
    pub s_nt: f64,
    /// Total intensity at the DI pier at this time (nT): the scalar reading plus the pier
    /// difference.
    pub scalar_nt: Option<f64>,
    /// Variometer components at this time (nT), in the set's orientation.
    pub variometer: Option<[f64; 3]>,
}

/// Limits beyond which the reduction refuses a set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest fluxgate or scalar residual (nT) the exact fit accepts.
    pub max_residual_nt: f64,
    /// Farthest a reading may be from its position's nominal angles (radians), in φ or β.
    pub max_stop_deviation: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_residual_nt: 5.0,
            max_stop_deviation: DEFAULT_MAX_STOP_DEVIATION,
        }
    }
}

/// One set of readings with everything the reduction needs to reduce it.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadingSet {
    /// The readings, in any order.
    pub readings: Vec<Reading>,
    /// Readings taken on purpose tens of arcminutes away from a position's null, which
    /// measure the fluxgate's scale value; may be empty.
    pub scale_readings: Vec<Reading>,
    /// Scale value of the fluxgate (output per nT along its axis) that the reduction assumes
    /// when the set has no scale readings: 1 for an ideal probe, or a calibrated value.
    pub fluxgate_scale: f64,
    /// Orientation of the readings' variometer values; `None` takes the field as constant
    /// during the set.
    pub orientation: Option<Orientation>,
    /// The limits beyond which the reduction refuses the set.
    pub limits: Limits,
}
