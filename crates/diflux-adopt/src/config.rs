//! How the adopted baseline is fitted: method, robust weighting, rejection, extrapolation.

use serde::Deserialize;

use crate::AdoptError;

/// Fit configuration (e.g. the `[adopt]` table of a station's configuration file).
///
/// Every field has a default, so an empty table means: robust straight line per segment with
/// Tukey's biweight, sets beyond 3 robust sigmas rejected, baseline held constant beyond the
/// first and last observations of a segment.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdoptConfig {
    /// Curve fitted in each segment.
    pub method: Method,
    /// Polynomial degree, 0..=3 (method `polynomial`).
    pub degree: u8,
    /// Spacing of the spline's knots in days (method `spline`).
    pub knot_spacing_days: f64,
    /// Penalty on the spline's second differences (method `spline`); 0 = regression spline
    /// (a floor of 10⁻⁶ still bridges knot intervals without data by a straight line).
    /// Relative to the data's total weight, so the same value smooths nightly and weekly
    /// series alike.
    pub smoothing: Smoothing,
    /// Robust weight function of the iteratively reweighted least squares.
    pub weight: WeightFunction,
    /// Tuning constant of the weight function in robust sigmas; default 1.345 (Huber) or
    /// 4.685 (Tukey), the 95 %-efficiency values.
    pub tuning: Option<f64>,
    /// Observations further than this many robust sigmas from the fit are rejected.
    pub reject_sigma: f64,
    /// Maximum number of reweighting iterations.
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

/// Curve fitted in each segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Polynomial in time of degree `degree`.
    Polynomial,
    /// Penalised cubic B-spline (P-spline) with knots every `knot_spacing_days`.
    Spline,
}

/// Smoothing parameter of the spline.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Smoothing {
    /// A fixed penalty weight λ ≥ 0.
    Fixed(f64),
    /// Chosen per segment by generalised cross-validation: `smoothing = "gcv"`.
    Auto(AutoSmoothing),
}

/// The one automatic smoothing choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AutoSmoothing {
    /// Generalised cross-validation over λ = 10⁻⁴ … 10⁴.
    Gcv,
}

/// Robust weight function ψ(u)/u of standardised residuals u.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightFunction {
    /// Ordinary least squares; only the sigma rejection acts.
    None,
    /// Huber: weight 1 inside ±c, c/|u| outside.
    Huber,
    /// Tukey's biweight: (1 − (u/c)²)² inside ±c, 0 outside.
    Tukey,
}

/// Behaviour of the baseline outside the span of a segment's observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Extrapolation {
    /// Held at the value of the first/last observation time.
    Hold,
    /// Polynomial continued as fitted; spline continued along its end tangent.
    Extend,
}

impl WeightFunction {
    /// Default tuning constant (95 % efficiency at the normal distribution).
    pub fn default_tuning(self) -> f64 {
        match self {
            WeightFunction::None => f64::INFINITY,
            WeightFunction::Huber => 1.345,
            WeightFunction::Tukey => 4.685,
        }
    }

    /// Weight of a standardised residual `u` with tuning constant `c`.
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

    /// Name as written in the configuration and the comments.
    pub fn name(self) -> &'static str {
        match self {
            WeightFunction::None => "none",
            WeightFunction::Huber => "Huber",
            WeightFunction::Tukey => "Tukey biweight",
        }
    }
}

impl AdoptConfig {
    /// Tuning constant in effect (configured or the weight function's default).
    pub fn tuning_constant(&self) -> f64 {
        self.tuning.unwrap_or_else(|| self.weight.default_tuning())
    }

    /// Checks every field's range; the error names the field.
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
