//! A set of readings as the reduction sees it: angles already in true azimuth, SI-free units
//! (radians, nT, seconds).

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
    /// Declination or inclination half.
    pub kind: Kind,
    /// The position, when the producer knows it; otherwise the reduction assigns one.
    pub position: Option<Position>,
    /// Time of the reading in seconds (any fixed epoch; the set format uses Unix time).
    pub time: f64,
    /// Angles (φ as true azimuth) and vertical-axis tilt at the reading.
    pub pose: Pose,
    /// Fluxgate output S (nT), already with the probe's configured sign.
    pub s_nt: f64,
    /// Total intensity at the DI pier at this time (scalar reading plus pier difference), nT.
    pub scalar_nt: Option<f64>,
    /// Variometer components at this time, in the set's orientation (nT).
    pub variometer: Option<[f64; 3]>,
}

/// Limits that decide when a set cannot be reduced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest accepted fluxgate or scalar residual after the exact fit (nT).
    pub max_residual_nt: f64,
    /// Largest accepted distance of a reading from its position's nominal angles (radians).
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

/// Everything the reduction needs for one set.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadingSet {
    /// The readings, in any order.
    pub readings: Vec<Reading>,
    /// Readings taken at a deliberate offset from a position's null (tens of arcminutes),
    /// which measure the fluxgate's scale value; may be empty.
    pub scale_readings: Vec<Reading>,
    /// Scale value of the fluxgate (output per nT along its axis) assumed when the set has no
    /// scale readings: 1 for an ideal probe, or a calibrated value.
    pub fluxgate_scale: f64,
    /// Orientation of the variometer values; `None` when the field is taken as constant.
    pub orientation: Option<Orientation>,
    /// When to refuse the set.
    pub limits: Limits,
}
