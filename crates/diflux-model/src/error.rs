//! The reasons a set cannot be reduced.

use crate::positions::Position;

/// Says why a set cannot be reduced, naming the reading at fault where there is one (indices
/// count from 0 in the order the readings were given).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReduceError {
    /// A value of a reading is NaN or infinite.
    #[error("reading {index}: {quantity} is not a finite number")]
    NotFinite {
        /// Reading index.
        index: usize,
        /// Which value it is.
        quantity: &'static str,
    },
    /// A position that the method needs has no reading.
    #[error("no reading in position {position} ({description})")]
    MissingPosition {
        /// The missing position.
        position: Position,
        /// Where the sensor points in that position.
        description: &'static str,
    },
    /// A reading is too far from every position of its kind, or from the position it is
    /// labelled with (or is labelled with a position of the other kind).
    #[error(
        "reading {index} ({position}): {deviation_deg:.3}° from the position's nominal angles (limit {limit_deg:.3}°)"
    )]
    OffPosition {
        /// Reading index.
        index: usize,
        /// The position it was assigned to or labelled with.
        position: Position,
        /// How far it is from the position's nominal angles (degrees).
        deviation_deg: f64,
        /// The farthest a reading may be (degrees).
        limit_deg: f64,
    },
    /// No reading in the set carries a total-intensity value.
    #[error("no reading carries a scalar F value")]
    NoScalar,
    /// A variometer orientation is given but a reading has no variometer values.
    #[error("reading {index}: no variometer values although the set has a variometer")]
    MissingVariometer {
        /// Reading index.
        index: usize,
    },
    /// Unlabelled readings sit so exactly on the nulls that the field's sense (north or
    /// south) cannot be decided.
    #[error(
        "the field's sense is ambiguous: the readings sit too exactly on the nulls to tell north from south; label the positions"
    )]
    AmbiguousSense,
    /// One reading does not fit the others.
    #[error(
        "reading {index} ({position}) does not fit the others: fluxgate residual {residual_nt:.2} nT (limit {limit_nt:.2} nT)"
    )]
    ReadingDoesNotFit {
        /// Reading index.
        index: usize,
        /// Its position.
        position: Position,
        /// Its fluxgate residual, observed minus fitted (nT).
        residual_nt: f64,
        /// The largest residual accepted (nT).
        limit_nt: f64,
    },
    /// One reading's scalar value does not fit the fitted field.
    #[error(
        "reading {index}: scalar F does not fit the fitted field: residual {residual_nt:.2} nT (limit {limit_nt:.2} nT)"
    )]
    ScalarDoesNotFit {
        /// Reading index.
        index: usize,
        /// Its residual, observed minus fitted (nT).
        residual_nt: f64,
        /// The largest residual accepted (nT).
        limit_nt: f64,
    },
    /// The nonlinear fit did not converge.
    #[error("the exact fit did not converge after {iterations} iterations")]
    NoConvergence {
        /// Iterations it ran.
        iterations: usize,
    },
    /// The assumed fluxgate scale value is not a positive finite number.
    #[error("the assumed fluxgate scale {value} is not a positive finite number")]
    BadAssumedScale {
        /// The value given.
        value: f64,
    },
    /// A scale reading cannot measure the fluxgate's scale value.
    #[error("scale reading {index}: {reason}")]
    BadScaleReading {
        /// Index among the set's scale readings.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The mark readings cannot give the circle's azimuth.
    #[error("mark: {0}")]
    Mark(String),
}
