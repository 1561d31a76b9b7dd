//! The result of reducing one set: the field, the baselines, the instrument's terms and how
//! well the readings fit.

use crate::baseline::Baseline;
use crate::field::Field;
use crate::positions::Position;

/// Which reduction produced a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Fits the full forward model to every reading by nonlinear least squares.
    Exact,
    /// Applies the seed paper's first-order four-position compensation.
    FirstOrder,
}

/// The sensor offset and the elevation collimation estimated from one half of the set alone,
/// for comparing the halves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfEstimate {
    /// Fluxgate zero offset S0 (nT).
    pub sensor_offset_nt: f64,
    /// Elevation collimation times the vertical intensity, ε·Z (nT).
    pub epsilon_z_nt: f64,
}

/// One-sigma uncertainties of a result, from the exact fit's covariance scaled by the
/// residual variance.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Uncertainty {
    /// Uncertainty of D (radians).
    pub declination: f64,
    /// Uncertainty of I (radians).
    pub inclination: f64,
    /// Uncertainty of F (nT).
    pub intensity_nt: f64,
    /// Uncertainty of H (nT).
    pub horizontal_nt: f64,
    /// Uncertainty of Z (nT).
    pub vertical_nt: f64,
    /// Uncertainty of S0 (nT).
    pub sensor_offset_nt: f64,
    /// Uncertainty of δ·H (nT).
    pub delta_h_nt: f64,
    /// Uncertainty of ε·Z (nT).
    pub epsilon_z_nt: f64,
    /// Uncertainties of the three baseline parameters, in the baseline's units (nT, radians
    /// for D0).
    pub baseline: Option<[f64; 3]>,
    /// Uncertainty of the fluxgate scale value (0 when it was not estimated).
    pub fluxgate_scale: f64,
}

/// The fluxgate scale value a reduction used, and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleValue {
    /// Fluxgate output per nT along the sensor axis (1 for an ideal probe).
    pub value: f64,
    /// Number of scale readings it was estimated from; 0 when it is the set's assumed value.
    pub readings: usize,
    /// Spread (largest minus smallest) of the scale values that the scale readings give one
    /// by one in the linear estimate, when there are two or more of them. They should agree
    /// within the readings' noise.
    pub spread: Option<f64>,
}

/// The result of reducing one set.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduction {
    /// The method that produced the result.
    pub method: Method,
    /// The time that D, I, F, H and Z refer to, in the readings' epoch: the time of the
    /// reading nearest the middle of the set.
    pub reference_time: f64,
    /// The absolute field at the reference time.
    pub field: Field,
    /// The baselines, when the set has variometer values.
    pub baseline: Option<Baseline>,
    /// Fluxgate zero offset S0 (nT), from the whole set.
    pub sensor_offset_nt: f64,
    /// Azimuthal collimation γ (radians).
    pub gamma: f64,
    /// Elevation collimation ε (radians).
    pub epsilon: f64,
    /// δ·H = γ·H (nT).
    pub delta_h_nt: f64,
    /// Elevation collimation times the vertical intensity, ε·Z (nT).
    pub epsilon_z_nt: f64,
    /// The fluxgate scale value: estimated from the scale readings, or the assumed one.
    pub fluxgate_scale: ScaleValue,
    /// S0 and ε·Z from the declination half alone.
    pub d_half: HalfEstimate,
    /// S0 and ε·Z from the inclination half alone.
    pub i_half: HalfEstimate,
    /// The position assigned to each reading, in the order the readings were given.
    pub positions: Vec<Position>,
    /// Fluxgate residual of each reading, observed minus fitted (nT); only the exact method
    /// gives them.
    pub residuals_nt: Option<Vec<f64>>,
    /// RMS of the fluxgate residuals (nT); only the exact method gives it.
    pub residual_rms_nt: Option<f64>,
    /// One-sigma uncertainties; only the exact method gives them, and only when the fluxgate
    /// readings are redundant: more of them than the five unknowns they determine (six with
    /// a fitted scale value).
    pub uncertainty: Option<Uncertainty>,
    /// Iterations the nonlinear fit took (0 for the first-order method).
    pub iterations: usize,
}
