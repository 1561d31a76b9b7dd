//! The adopted baseline: a robust fit of one component's observed baselines, with one curve
//! per segment between declared discontinuities. The fit can be evaluated at any time, gives
//! daily values with the IBFV2.00 continuity flags, and is described in words for the BLV
//! comments.
//!
//! Times are Unix seconds (UTC); [`calendar`] converts from and to day of year.

#![warn(missing_docs)]

mod basis;
pub mod calendar;
mod comments;
pub mod config;
mod fit;

use thiserror::Error;

use crate::basis::Basis;
use crate::calendar::DAY;
pub use crate::comments::{BLV_COMMENT_WIDTH, ComponentFit, describe, wrap};
pub use crate::config::{
    AdoptConfig, AutoSmoothing, Extrapolation, Method, Smoothing, WeightFunction,
};

/// Why a fit could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AdoptError {
    /// A configuration field is out of range.
    #[error("adopt configuration: {field} = {value} is invalid, expected {expected}")]
    InvalidConfig {
        /// Configuration key.
        field: &'static str,
        /// The value given.
        value: String,
        /// What would be accepted.
        expected: &'static str,
    },
    /// An observation's time or value is NaN or infinite.
    #[error("observation {index}: {field} is not a finite number")]
    NonFinite {
        /// Index in the observation slice.
        index: usize,
        /// "time" or "value".
        field: &'static str,
    },
    /// A discontinuity's time is NaN or infinite.
    #[error("discontinuity {index} ({reason}): time is not a finite number")]
    NonFiniteDiscontinuity {
        /// Index in the discontinuity slice.
        index: usize,
        /// Its stated reason.
        reason: String,
    },
    /// After excluding flagged sets and other instruments, nothing is left to fit.
    #[error(
        "no usable observation: {total} given, {flagged} flagged, {other_source} from instruments not selected for the fit{}",
        include_hint(*.other_source)
    )]
    NoUsableObservations {
        /// Number of observations given.
        total: usize,
        /// How many of them were flagged.
        flagged: usize,
        /// How many unflagged ones came from instruments not selected for the fit.
        other_source: usize,
    },
    /// The least-squares system of a segment could not be solved.
    #[error("segment {segment}: the least-squares system is singular")]
    Singular {
        /// Segment index.
        segment: usize,
    },
}

/// How to fit the sets of instruments the fit leaves out, when there are any.
fn include_hint(other_source: usize) -> &'static str {
    if other_source == 0 {
        ""
    } else {
        " (to fit them, name their instrument in the adoption's sources, e.g. sources = \
         [\"automatic\", \"manual\"] in the [adopt] table)"
    }
}

/// One observed baseline value of one component.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Time of the observation, Unix seconds UTC.
    pub time: f64,
    /// Observed baseline (the caller's unit, e.g. nT, or minutes of arc for D).
    pub value: f64,
    /// Whether the quality checks or the observer flagged the set bad; a flagged observation
    /// is never fitted.
    pub flagged: bool,
    /// Instrument that made the observation (see [`AdoptConfig::sources`]).
    pub source: String,
}

impl Observation {
    /// Creates an unflagged observation at Unix seconds `time`.
    pub fn new(time: f64, value: f64, source: impl Into<String>) -> Self {
        Self {
            time,
            value,
            flagged: false,
            source: source.into(),
        }
    }

    /// Creates an unflagged observation at a day of year with fraction (1.0 = 1 January
    /// 00:00 UTC).
    pub fn at_doy(year: i32, doy: f64, value: f64, source: impl Into<String>) -> Self {
        Self::new(calendar::unix_from_doy(year, doy), value, source)
    }

    /// Returns the same observation, flagged.
    pub fn flagged(mut self) -> Self {
        self.flagged = true;
        self
    }
}

/// A time where the baseline may jump (instrument or pier change); the fit is split there.
#[derive(Debug, Clone, PartialEq)]
pub struct Discontinuity {
    /// When the jump may happen (Unix seconds UTC); an observation at exactly this time
    /// belongs to the later segment.
    pub time: f64,
    /// Why the baseline may jump there, in a few words for the BLV comments.
    pub reason: String,
}

/// What the fit did with one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The observation entered the final fit.
    Used,
    /// The observation was usable but lay further than `reject_sigma` robust sigmas from the
    /// fit.
    Rejected,
    /// The observation was flagged in the input and left out.
    Flagged,
    /// The observation came from an instrument not listed in [`AdoptConfig::sources`] and
    /// was left out.
    OtherSource,
}

impl Status {
    /// Returns the lower-case name used in the CSV and JSON exports and the plot's classes.
    pub fn name(self) -> &'static str {
        match self {
            Status::Used => "used",
            Status::Rejected => "rejected",
            Status::Flagged => "flagged",
            Status::OtherSource => "other-source",
        }
    }
}

/// One observation against the adopted baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct Residual {
    /// Index of the observation in the input slice.
    pub index: usize,
    /// Index of the segment the observation falls in.
    pub segment: usize,
    /// Observation time (Unix seconds).
    pub time: f64,
    /// Observed value.
    pub value: f64,
    /// Adopted baseline at that time; `None` if its segment has no fit.
    pub adopted: Option<f64>,
    /// Observed minus adopted; `None` where the adopted value is.
    pub residual: Option<f64>,
    /// What the fit did with it.
    pub status: Status,
}

/// The curve fitted in one segment.
#[derive(Debug, Clone, PartialEq)]
pub enum Curve {
    /// The segment has no usable observation, so the baseline is undefined there.
    Empty,
    /// A fitted polynomial or spline.
    Fitted(FittedCurve),
}

/// A fitted curve with its coefficients and the span of its data.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedCurve {
    basis: Basis,
    coefficients: Vec<f64>,
    first: f64,
    last: f64,
    extrapolation: Extrapolation,
}

impl FittedCurve {
    /// Returns the curve's value at `t` (Unix seconds). Outside the span of the fitted
    /// observations it holds or extends the curve, as configured.
    pub fn value_at(&self, t: f64) -> f64 {
        let c = &self.coefficients;
        match self.extrapolation {
            Extrapolation::Hold => self.basis.eval(c, t.clamp(self.first, self.last)),
            Extrapolation::Extend => match self.basis {
                Basis::Polynomial { .. } => self.basis.eval(c, t),
                Basis::Spline { .. } => {
                    let end = t.clamp(self.first, self.last);
                    self.basis.eval(c, end) + self.basis.slope(c, end) * (t - end)
                }
            },
        }
    }

    /// Returns the time of the first observation fitted.
    pub fn first_time(&self) -> f64 {
        self.first
    }

    /// Returns the time of the last observation fitted.
    pub fn last_time(&self) -> f64 {
        self.last
    }

    /// Describes the curve in a few words, e.g. "degree 1" or "6 knot intervals of 30.0 d".
    pub fn describe(&self) -> String {
        self.basis.describe()
    }
}

/// The fit of one segment and its statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentFit {
    /// Start of the segment (the discontinuity opening it), `None` for the first.
    pub start: Option<f64>,
    /// End of the segment (the next discontinuity, exclusive), `None` for the last.
    pub end: Option<f64>,
    /// The fitted curve.
    pub curve: Curve,
    /// Number of observations in the final fit.
    pub used: usize,
    /// Number of usable observations rejected as outliers.
    pub rejected: usize,
    /// Number of flagged observations left out.
    pub flagged: usize,
    /// Number of observations from instruments not selected for the fit.
    pub other_source: usize,
    /// Root mean square of the used observations' residuals (0 if none).
    pub rms: f64,
    /// Robust sigma of the residuals: 1.4826 × median |residual|, corrected for the fitted
    /// parameters (0 when there are no more observations than parameters).
    pub robust_sigma: f64,
    /// Effective number of fitted parameters (degree + 1 for polynomials, the trace of the
    /// hat matrix for splines).
    pub effective_parameters: f64,
    /// Polynomial degree actually fitted (lower than configured when there are too few
    /// distinct observation times), `None` for a spline.
    pub degree: Option<u8>,
    /// The relative spline smoothing λ in effect (chosen by GCV when so configured); `None`
    /// for a polynomial.
    pub smoothing: Option<f64>,
    /// Number of reweighting iterations run.
    pub iterations: u32,
    /// Whether the reweighting settled before `max_iterations`.
    pub converged: bool,
}

impl SegmentFit {
    /// Returns whether `t` falls in this segment.
    pub fn contains(&self, t: f64) -> bool {
        self.start.is_none_or(|s| t >= s) && self.end.is_none_or(|e| t < e)
    }
}

/// The IBFV2.00 continuity flag of an adopted daily value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Continuity {
    /// `c`: the baseline is continuous through the day.
    Continuous,
    /// `d`: a declared discontinuity falls in the day.
    Discontinuous,
}

impl Continuity {
    /// Returns the flag's character in a BLV file.
    pub fn as_char(self) -> char {
        match self {
            Continuity::Continuous => 'c',
            Continuity::Discontinuous => 'd',
        }
    }
}

/// The adopted baseline of one day.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DailyValue {
    /// Day of year, 1-based.
    pub doy: u32,
    /// Adopted value at 12:00 UTC of the day; `None` where the baseline is undefined (a
    /// segment without observations), to be written as missing.
    pub value: Option<f64>,
    /// Whether a declared discontinuity falls in the day.
    pub continuity: Continuity,
}

/// The adopted baseline of one component: one fit per segment, with every observation's
/// residual.
#[derive(Debug, Clone, PartialEq)]
pub struct AdoptedBaseline {
    /// The configuration the fit was made with.
    pub config: AdoptConfig,
    /// Discontinuities, sorted by time.
    pub discontinuities: Vec<Discontinuity>,
    /// Segments in time order; segment k lies between discontinuities k−1 and k.
    pub segments: Vec<SegmentFit>,
    /// One entry per input observation, in input order.
    pub residuals: Vec<Residual>,
}

/// Fits the adopted baseline of one component.
///
/// Flagged observations and those of unselected instruments are left out. The rest are
/// fitted per segment by iteratively reweighted least squares, and those beyond
/// `reject_sigma` robust sigmas are rejected.
///
/// Where a segment has too few data the fit falls back, and [`SegmentFit`] reports it: a
/// segment with no usable observation has no curve (its daily values are `None`); with fewer
/// distinct times than the configured polynomial needs, the degree is lowered (one point
/// gives a constant); a spline with fewer than three distinct times becomes a constant or a
/// straight line. The fit fails only when nothing at all is usable, a value is not finite, or
/// the configuration is out of range.
pub fn fit(
    observations: &[Observation],
    discontinuities: &[Discontinuity],
    config: &AdoptConfig,
) -> Result<AdoptedBaseline, AdoptError> {
    config.validate()?;
    for (index, o) in observations.iter().enumerate() {
        if !o.time.is_finite() {
            return Err(AdoptError::NonFinite {
                index,
                field: "time",
            });
        }
        if !o.value.is_finite() {
            return Err(AdoptError::NonFinite {
                index,
                field: "value",
            });
        }
    }
    for (index, d) in discontinuities.iter().enumerate() {
        if !d.time.is_finite() {
            return Err(AdoptError::NonFiniteDiscontinuity {
                index,
                reason: d.reason.clone(),
            });
        }
    }
    let mut discontinuities = discontinuities.to_vec();
    discontinuities.sort_by(|a, b| a.time.total_cmp(&b.time));

    let selected =
        |o: &Observation| config.sources.is_empty() || config.sources.contains(&o.source);
    let usable_count = observations
        .iter()
        .filter(|o| !o.flagged && selected(o))
        .count();
    if usable_count == 0 {
        return Err(AdoptError::NoUsableObservations {
            total: observations.len(),
            flagged: observations.iter().filter(|o| o.flagged).count(),
            other_source: observations
                .iter()
                .filter(|o| !o.flagged && !selected(o))
                .count(),
        });
    }

    let segment_of = |t: f64| discontinuities.partition_point(|d| d.time <= t);
    let mut status = vec![Status::Used; observations.len()];
    let mut segments = Vec::with_capacity(discontinuities.len() + 1);
    for k in 0..=discontinuities.len() {
        let start = k.checked_sub(1).map(|j| discontinuities[j].time);
        let end = discontinuities.get(k).map(|d| d.time);
        let members: Vec<usize> = (0..observations.len())
            .filter(|&i| segment_of(observations[i].time) == k)
            .collect();
        let mut usable = Vec::new();
        let (mut flagged, mut other_source) = (0, 0);
        for &i in &members {
            let o = &observations[i];
            if o.flagged {
                status[i] = Status::Flagged;
                flagged += 1;
            } else if !selected(o) {
                status[i] = Status::OtherSource;
                other_source += 1;
            } else {
                usable.push(i);
            }
        }
        let (mut seg, kept) = fit_segment(observations, &usable, config, k)?;
        seg.start = start;
        seg.end = end;
        seg.flagged = flagged;
        seg.other_source = other_source;
        for (&i, &keep) in usable.iter().zip(&kept) {
            if !keep {
                status[i] = Status::Rejected;
            }
        }
        segments.push(seg);
    }
    let mut residuals = Vec::with_capacity(observations.len());
    for (index, o) in observations.iter().enumerate() {
        let segment = segment_of(o.time);
        let adopted = match &segments[segment].curve {
            Curve::Empty => None,
            Curve::Fitted(c) => Some(c.value_at(o.time)),
        };
        residuals.push(Residual {
            index,
            segment,
            time: o.time,
            value: o.value,
            adopted,
            residual: adopted.map(|a| o.value - a),
            status: status[index],
        });
    }
    for (k, seg) in segments.iter_mut().enumerate() {
        let used: Vec<f64> = residuals
            .iter()
            .filter(|r| r.segment == k && r.status == Status::Used)
            .filter_map(|r| r.residual)
            .collect();
        seg.used = used.len();
        seg.rejected = residuals
            .iter()
            .filter(|r| r.segment == k && r.status == Status::Rejected)
            .count();
        seg.rms = if used.is_empty() {
            0.0
        } else {
            (used.iter().map(|r| r * r).sum::<f64>() / used.len() as f64).sqrt()
        };
    }
    Ok(AdoptedBaseline {
        config: config.clone(),
        discontinuities,
        segments,
        residuals,
    })
}

/// Fits one segment's usable observations (indices into `observations`); also returns,
/// per usable observation, whether it was kept (false = rejected).
fn fit_segment(
    observations: &[Observation],
    usable: &[usize],
    config: &AdoptConfig,
    k: usize,
) -> Result<(SegmentFit, Vec<bool>), AdoptError> {
    let mut seg = SegmentFit {
        start: None,
        end: None,
        curve: Curve::Empty,
        used: 0,
        rejected: 0,
        flagged: 0,
        other_source: 0,
        rms: 0.0,
        robust_sigma: 0.0,
        effective_parameters: 0.0,
        degree: None,
        smoothing: None,
        iterations: 0,
        converged: true,
    };
    if usable.is_empty() {
        return Ok((seg, Vec::new()));
    }
    let times: Vec<f64> = usable.iter().map(|&i| observations[i].time).collect();
    let values: Vec<f64> = usable.iter().map(|&i| observations[i].value).collect();
    let first = times.iter().copied().fold(f64::INFINITY, f64::min);
    let last = times.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut distinct = times.clone();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    let center = 0.5 * (first + last);
    let half_span = (0.5 * (last - first)).max(1.0);
    let polynomial = |degree: usize| Basis::Polynomial {
        center,
        half_span,
        degree,
    };
    let basis = match config.method {
        Method::Polynomial => polynomial(usize::from(config.degree).min(distinct.len() - 1)),
        Method::Spline if distinct.len() < 3 => polynomial(distinct.len() - 1),
        Method::Spline => {
            let spacing_s = config.knot_spacing_days * DAY;
            let intervals = (((last - first) / spacing_s) - 1e-9).ceil().max(1.0) as usize;
            Basis::Spline {
                start: first,
                spacing: (last - first) / intervals as f64,
                intervals,
            }
        }
    };
    let rf = fit::robust_fit(&basis, &times, &values, config, k)?;
    seg.degree = match basis {
        Basis::Polynomial { degree, .. } => Some(degree as u8),
        Basis::Spline { .. } => None,
    };
    seg.smoothing = matches!(basis, Basis::Spline { .. }).then_some(rf.smoothing);
    seg.robust_sigma = rf.robust_sigma;
    seg.effective_parameters = rf.effective_parameters;
    seg.iterations = rf.iterations;
    seg.converged = rf.converged;
    seg.curve = Curve::Fitted(FittedCurve {
        basis,
        coefficients: rf.coefficients,
        first,
        last,
        extrapolation: config.extrapolation,
    });
    Ok((seg, rf.kept))
}

impl AdoptedBaseline {
    /// Returns the index of the segment that contains `t`.
    pub fn segment_at(&self, t: f64) -> usize {
        self.discontinuities.partition_point(|d| d.time <= t)
    }

    /// Returns the adopted baseline at Unix seconds `t`; `None` in a segment without
    /// observations.
    pub fn value_at(&self, t: f64) -> Option<f64> {
        match &self.segments[self.segment_at(t)].curve {
            Curve::Empty => None,
            Curve::Fitted(c) => Some(c.value_at(t)),
        }
    }

    /// Returns the adopted value of every day of `year` at 12:00 UTC, with the continuity flag
    /// `d` on the days in which a discontinuity falls.
    pub fn daily_values(&self, year: i32) -> Vec<DailyValue> {
        let start = calendar::year_start(year);
        (1..=calendar::days_in_year(year))
            .map(|doy| {
                let day0 = start + f64::from(doy - 1) * DAY;
                let jump = self
                    .discontinuities
                    .iter()
                    .any(|d| d.time >= day0 && d.time < day0 + DAY);
                DailyValue {
                    doy,
                    value: self.value_at(day0 + 0.5 * DAY),
                    continuity: if jump {
                        Continuity::Discontinuous
                    } else {
                        Continuity::Continuous
                    },
                }
            })
            .collect()
    }

    /// Samples the curve every `step` seconds (daily for a `step` of 0 or less) between `from`
    /// and `to`, one polyline per segment, so that a plot shows the jump at a discontinuity
    /// instead of bridging it. Each polyline also has a point at each end of its segment that
    /// lies inside the range.
    pub fn polylines(&self, from: f64, to: f64, step: f64) -> Vec<Vec<(f64, f64)>> {
        let step = if step > 0.0 { step } else { DAY };
        let mut out = Vec::new();
        for seg in &self.segments {
            let Curve::Fitted(c) = &seg.curve else {
                continue;
            };
            let a = seg.start.map_or(from, |s| s.max(from));
            // The segment's end is exclusive: stop a hair before it.
            let b = seg.end.map_or(to, |e| (e - 1e-3).min(to));
            if b < a {
                continue;
            }
            let mut line = Vec::new();
            let mut t = a;
            while t < b {
                line.push((t, c.value_at(t)));
                t += step;
            }
            line.push((b, c.value_at(b)));
            out.push(line);
        }
        out
    }

    /// Returns the residuals of the observations rejected as outliers.
    pub fn rejected(&self) -> impl Iterator<Item = &Residual> {
        self.residuals
            .iter()
            .filter(|r| r.status == Status::Rejected)
    }
}
