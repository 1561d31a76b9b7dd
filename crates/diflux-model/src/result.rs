//! What a reduction returns.

use crate::baseline::Baseline;
use crate::field::Field;
use crate::positions::Position;

/// Which reduction produced a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Nonlinear least squares over the full forward model.
    Exact,
    /// The seed paper's first-order four-position compensation.
    FirstOrder,
}

/// Sensor offset and elevation collimation estimated from one half of the set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfEstimate {
    /// Fluxgate zero offset S0 (nT).
    pub sensor_offset_nt: f64,
    /// ε·Z (nT).
    pub epsilon_z_nt: f64,
}

/// One-sigma uncertainties from the fit's covariance, scaled by the residual variance.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Uncertainty {
    /// Of D (radians).
    pub declination: f64,
    /// Of I (radians).
    pub inclination: f64,
    /// Of F (nT).
    pub intensity_nt: f64,
    /// Of H (nT).
    pub horizontal_nt: f64,
    /// Of Z (nT).
    pub vertical_nt: f64,
    /// Of S0 (nT).
    pub sensor_offset_nt: f64,
    /// Of δ·H (nT).
    pub delta_h_nt: f64,
    /// Of ε·Z (nT).
    pub epsilon_z_nt: f64,
    /// Of the three baseline parameters, in the baseline's units (nT, radians for D0).
    pub baseline: Option<[f64; 3]>,
    /// Of the fluxgate scale value (0 when it was not estimated).
    pub fluxgate_scale: f64,
}

/// The fluxgate scale value a reduction used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleValue {
    /// Output per nT along the sensor axis (1 = ideal).
    pub value: f64,
    /// Scale readings it was estimated from; 0 when it is the set's assumed value.
    pub readings: usize,
    /// Largest minus smallest of the scale values the scale readings give one by one (linear
    /// estimate), with two or more of them: they should agree to the readings' noise.
    pub spread: Option<f64>,
}

/// The reduced set.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduction {
    /// Method used.
    pub method: Method,
    /// Time (same epoch as the readings) that D, I, F, H, Z refer to: that of the reading
    /// nearest the middle of the set.
    pub reference_time: f64,
    /// The absolute field at the reference time.
    pub field: Field,
    /// Baselines, when the set has variometer values.
    pub baseline: Option<Baseline>,
    /// Fluxgate zero offset S0 (nT), from the whole set.
    pub sensor_offset_nt: f64,
    /// Azimuthal collimation γ (radians).
    pub gamma: f64,
    /// Elevation collimation ε (radians).
    pub epsilon: f64,
    /// δ·H = γ·H (nT).
    pub delta_h_nt: f64,
    /// ε·Z (nT).
    pub epsilon_z_nt: f64,
    /// The fluxgate scale value: estimated from the scale readings, or the assumed one.
    pub fluxgate_scale: ScaleValue,
    /// S0 and ε·Z from the declination half alone.
    pub d_half: HalfEstimate,
    /// S0 and ε·Z from the inclination half alone.
    pub i_half: HalfEstimate,
    /// Position assigned to each reading (input order).
    pub positions: Vec<Position>,
    /// Fluxgate residual of each reading, observed minus fitted (nT); exact method only.
    pub residuals_nt: Option<Vec<f64>>,
    /// RMS of the fluxgate residuals (nT); exact method only.
    pub residual_rms_nt: Option<f64>,
    /// One-sigma uncertainties; exact method with redundant readings only.
    pub uncertainty: Option<Uncertainty>,
    /// Iterations of the nonlinear fit (0 for first-order).
    pub iterations: usize,
}
