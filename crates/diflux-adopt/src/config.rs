//! The configuration of the adopted-baseline fit: method, robust weighting, rejection and
//! extrapolation.

use serde::Deserialize;

use crate::AdoptError;

/// The configuration of the fit, e.g. the `[adopt]` table of a station's configuration
/// file.
///
/// Every field has a default, so an empty table means: robust straight line per segment with
/// Tukey's biweight, sets beyond 3 robust sigmas rejected, baseline held constant beyond the
/// first and last observations of a segment.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdoptConfig {
    /// The curve fitted in each segment.
    pub method: Method,
    /// Polynomial degree, 0..=3 (method `polynomial`).
    pub degree: u8,
    /// Spacing of the spline's knots in days (method `spline`).
    pub knot_spacing_days: f64,
    /// The penalty λ on the spline's second differences (method `spline`). 0 gives a
    /// regression spline, though a floor of 10⁻⁶ still bridges knot intervals without data by
    /// a straight line. λ is relative to the data's total weight, so the same value smooths
    /// nightly and weekly series alike.
    pub smoothing: Smoothing,
    /// The robust weight function of the iteratively reweighted least squares.
    pub weight: WeightFunction,
    /// The weight function's tuning constant c, in robust sigmas; by default 1.345 for Huber
    /// and 4.685 for Tukey, the values with 95 % efficiency.
    pub tuning: Option<f64>,
    /// Observations further than this many robust sigmas from the fit are rejected.
    pub reject_sigma: f64,
    /// The most reweighting iterations the fit runs.
    pub max_iterations: u32,
    /// What the baseline does before a segment's first and after its last observation.
    pub extrapolation: Extrapolation,
    /// Instruments whose observations enter the fit (empty = all). Others are carried along
    /// with residuals but never fitted, e.g. manual check measurements.
    pub sources: Vec<String>,
}

impl Default for AdoptConfig {
    fn default() -> Self {
        Self {
            method: Method::Polynomial,
            degree: 1,
            knot_spacing_days: 30.0,
            smoothing: Smoothing::Fixed(1.0),
            weight: WeightFunction::Tukey,
            tuning: None,
            reject_sigma: 3.0,
            max_iterations: 50,
            extrapolation: Extrapolation::Hold,
            sources: Vec::new(),
        }
    }
}

/// The kind of curve fitted in each segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// A polynomial in time of degree `degree`.
    Polynomial,
    /// A penalised cubic B-spline (P-spline) with knots every `knot_spacing_days`.
    Spline,
}

/// How the spline's smoothing parameter λ is set.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Smoothing {
    /// A fixed penalty weight λ ≥ 0.
    Fixed(f64),
    /// Chosen per segment by generalised cross-validation: `smoothing = "gcv"`.
    Auto(AutoSmoothing),
}

/// The automatic ways of choosing λ; generalised cross-validation is the only one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AutoSmoothing {
    /// Generalised cross-validation over λ = 10⁻⁴ … 10⁴.
    Gcv,
}

/// The robust weight function ψ(u)/u, which weighs each standardised residual u.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightFunction {
    /// Ordinary least squares: every weight is 1, and only the sigma rejection acts.
    None,
    /// Huber: weight 1 inside ±c, c/|u| outside.
    Huber,
    /// Tukey's biweight: (1 − (u/c)²)² inside ±c, 0 outside.
    Tukey,
}

/// What the baseline does outside the span of a segment's observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Extrapolation {
    /// The baseline is held at its value at the first or the last observation's time.
    Hold,
    /// A polynomial is continued as fitted, a spline along its end tangent.
    Extend,
}

impl WeightFunction {
    /// Returns the default tuning constant (95 % efficiency at the normal distribution);
    /// infinite for [`WeightFunction::None`], which gives every residual weight 1.
    pub fn default_tuning(self) -> f64 {
        match self {
            WeightFunction::None => f64::INFINITY,
            WeightFunction::Huber => 1.345,
            WeightFunction::Tukey => 4.685,
        }
    }

    /// Returns the weight of a standardised residual `u` with tuning constant `c`.
    pub fn weight(self, u: f64, c: f64) -> f64 {
        let a = u.abs();
        match self {
            WeightFunction::None => 1.0,
            WeightFunction::Huber => {
                if a <= c {
                    1.0
                } else {
                    c / a
                }
            }
            WeightFunction::Tukey => {
                if a < c {
                    let q = 1.0 - (u / c) * (u / c);
                    q * q
                } else {
                    0.0
                }
            }
        }
    }

    /// Returns the name the BLV comments give the weight function (the configuration spells
    /// it in lower case: `none`, `huber`, `tukey`).
    pub fn name(self) -> &'static str {
        match self {
            WeightFunction::None => "none",
            WeightFunction::Huber => "Huber",
            WeightFunction::Tukey => "Tukey biweight",
        }
    }
}

impl AdoptConfig {
    /// Returns the tuning constant in effect: the configured one, or the weight function's
    /// default.
    pub fn tuning_constant(&self) -> f64 {
        self.tuning.unwrap_or_else(|| self.weight.default_tuning())
    }

    /// Checks every field's range; an error names the field and what it accepts.
    pub fn validate(&self) -> Result<(), AdoptError> {
        let bad = |field: &'static str, value: f64, expected: &'static str| {
            Err(AdoptError::InvalidConfig {
                field,
                value: value.to_string(),
                expected,
            })
        };
        if self.degree > 3 {
            return bad("degree", f64::from(self.degree), "an integer 0..=3");
        }
        if !(self.knot_spacing_days.is_finite() && self.knot_spacing_days > 0.0) {
            return bad(
                "knot_spacing_days",
                self.knot_spacing_days,
                "a number of days > 0",
            );
        }
        if let Smoothing::Fixed(l) = self.smoothing
            && !(l.is_finite() && l >= 0.0)
        {
            return bad("smoothing", l, "a number >= 0 or \"gcv\"");
        }
        if let Some(c) = self.tuning
            && !(c.is_finite() && c > 0.0)
        {
            return bad("tuning", c, "a number of robust sigmas > 0");
        }
        if self.reject_sigma.is_nan() || self.reject_sigma <= 0.0 {
            return bad(
                "reject_sigma",
                self.reject_sigma,
                "a number of robust sigmas > 0",
            );
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "an integer >= 1");
        }
        Ok(())
    }
}
