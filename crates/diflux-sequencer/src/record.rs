//! What the sequence records: every raw reading, as the instrument gave it.

use diflux_model::Position;

/// One averaged reading at a stop, with everything read at that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time of the reading's midpoint (seconds, Unix time).
    pub time: f64,
    /// Length of the fluxgate's averaging (seconds).
    pub duration_s: f64,
    /// Vertical-axis encoder reading, raw circle (radians).
    pub phi: f64,
    /// Horizontal-axis encoder reading (radians).
    pub beta: f64,
    /// Mean fluxgate output (nT), with the probe's configured sign.
    pub s_nt: f64,
    /// Standard deviation of the fluxgate samples averaged (nT).
    pub s_std_nt: f64,
    /// Number of fluxgate samples averaged.
    pub samples: u32,
    /// Whether the fluxgate reported saturation.
    pub saturated: bool,
    /// Inclinometer dip along the sensor azimuth (radians, raw, with its zero offset).
    pub dip_along: f64,
    /// Inclinometer dip across the sensor azimuth (radians, raw, with its zero offset).
    pub dip_across: f64,
    /// Number of inclinometer readings averaged into the two dips.
    pub dip_reads: u32,
    /// Scalar F at the scalar pier at this time (nT), when the magnetometer answered.
    pub scalar_nt: Option<f64>,
}

/// A reading kept for the reduction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionReading {
    /// The position it was taken in.
    pub position: Position,
    /// What was measured.
    pub measurement: Measurement,
    /// Moves made to reach this stop: 1 for a direct stop, more after re-points, and 0 for a
    /// further reading at the same stop.
    pub moves: usize,
    /// Whether this is a scale reading: taken at the plan's scale offset from the position's
    /// null to measure the fluxgate's scale value, rather than at the null itself.
    pub scale: bool,
}

/// The readings of one D+I set.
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
    /// Each scan point as (raw circle φ, β, signal), in the order scanned: the fine scan's
    /// points, then any wide scan's.
    pub points: Vec<(f64, f64, f64)>,
    /// The fitted peak's circle reading (radians).
    pub peak_circle: f64,
}

/// A finished observation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// The mark scan in the upright face.
    pub mark_upright: MarkScan,
    /// The mark scan in the inverted face.
    pub mark_inverted: MarkScan,
    /// The circle offset (radians): true azimuth = raw circle + offset.
    pub circle_offset: f64,
    /// The sets, in the order measured.
    pub sets: Vec<SetRecord>,
    /// Moves of both axes, counted once per move command.
    pub moves: usize,
    /// Number of readings discarded because they were outside the linear range or
    /// saturated, scale readings included.
    pub rejected_readings: usize,
}
