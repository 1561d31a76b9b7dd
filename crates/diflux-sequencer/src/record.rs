//! What the sequence records: every raw reading, as the instrument gave it.

use diflux_model::Position;

/// One averaged reading at a stop, with everything read at that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time of the reading's midpoint (seconds, Unix time).
    pub time: f64,
    /// Length of the fluxgate's averaging (seconds).
    pub duration_s: f64,
    /// Vertical-axis encoder: raw circle (radians).
    pub phi: f64,
    /// Horizontal-axis encoder (radians).
    pub beta: f64,
    /// Fluxgate mean (nT), with the probe's configured sign.
    pub s_nt: f64,
    /// Fluxgate standard deviation over the average (nT).
    pub s_std_nt: f64,
    /// Fluxgate samples averaged.
    pub samples: u32,
    /// The fluxgate reported saturation.
    pub saturated: bool,
    /// Inclinometer dip along the sensor azimuth (radians, raw, with its zero offset).
    pub dip_along: f64,
    /// Inclinometer dip across (radians, raw).
    pub dip_across: f64,
    /// Inclinometer readings averaged into the two dips.
    pub dip_reads: u32,
    /// Scalar F at the scalar pier at this time (nT), if the magnetometer answered.
    pub scalar_nt: Option<f64>,
}

/// A reading kept for the reduction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionReading {
    /// The position it was taken in.
    pub position: Position,
    /// The reading.
    pub measurement: Measurement,
    /// Moves made to reach this stop (1 for a direct stop, more after re-points).
    pub moves: usize,
    /// Taken at the plan's scale offset from this position's null, to measure the fluxgate's
    /// scale value, not at the null itself.
    pub scale: bool,
}

/// One complete D+I set.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SetRecord {
    /// Readings in the order taken.
    pub readings: Vec<PositionReading>,
}

/// One face's mark scan: the circle readings and the return signal at each.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkScan {
    /// Unix time of the first and the last scan point.
    pub times: (f64, f64),
    /// (raw circle φ, β, signal) at each scan point.
    pub points: Vec<(f64, f64, f64)>,
    /// The fitted peak's circle reading (radians).
    pub peak_circle: f64,
}

/// A finished observation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// Mark scan, upright face.
    pub mark_upright: MarkScan,
    /// Mark scan, inverted face.
    pub mark_inverted: MarkScan,
    /// Raw circle + offset = true azimuth (radians).
    pub circle_offset: f64,
    /// The sets.
    pub sets: Vec<SetRecord>,
    /// Moves of both axes, counted once per move command.
    pub moves: usize,
    /// Readings discarded because they were outside the linear range or saturated.
    pub rejected_readings: usize,
}
