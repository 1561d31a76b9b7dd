//! Why a set cannot be reduced.

use crate::positions::Position;

/// A set that cannot be reduced, with the reading that causes it (indices are 0-based in the
/// order the readings were given).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReduceError {
    /// A number is NaN or infinite.
    #[error("reading {index}: {quantity} is not a finite number")]
    NotFinite {
        /// Reading index.
        index: usize,
        /// Which value.
        quantity: &'static str,
    },
    /// No reading of a position that the method needs.
    #[error("no reading in position {position} ({description})")]
    MissingPosition {
        /// The missing position.
        position: Position,
        /// What the sensor does there.
        description: &'static str,
    },
    /// A reading too far from any position of its kind.
    #[error(
        "reading {index} ({position}): {deviation_deg:.3}° from the position's nominal angles (limit {limit_deg:.3}°)"
    )]
    OffPosition {
        /// Reading index.
        index: usize,
        /// The position it was assigned to or labelled with.
        position: Position,
        /// Its distance from the nominal angles.
        deviation_deg: f64,
        /// The limit.
        limit_deg: f64,
    },
    /// No total-intensity value anywhere in the set.
    #[error("no reading carries a scalar F value")]
    NoScalar,
    /// A variometer orientation is given but a reading has no variometer values.
    #[error("reading {index}: no variometer values although the set has a variometer")]
    MissingVariometer {
        /// Reading index.
        index: usize,
    },
    /// The direction of the field cannot be decided from unlabelled readings.
    #[error(
        "the field's sense is ambiguous: the readings sit too exactly on the nulls to tell north from south; label the positions"
    )]
    AmbiguousSense,
    /// A reading that the fit cannot reconcile with the rest.
    #[error(
        "reading {index} ({position}) does not fit the others: fluxgate residual {residual_nt:.2} nT (limit {limit_nt:.2} nT)"
    )]
    ReadingDoesNotFit {
        /// Reading index.
        index: usize,
        /// Its position.
        position: Position,
        /// Its residual.
        residual_nt: f64,
        /// The limit.
        limit_nt: f64,
    },
    /// A scalar value that the fit cannot reconcile with the rest.
    #[error(
        "reading {index}: scalar F does not fit the fitted field: residual {residual_nt:.2} nT (limit {limit_nt:.2} nT)"
    )]
    ScalarDoesNotFit {
        /// Reading index.
        index: usize,
        /// Its residual.
        residual_nt: f64,
        /// The limit.
        limit_nt: f64,
    },
    /// The nonlinear fit did not converge.
    #[error("the exact fit did not converge after {iterations} iterations")]
    NoConvergence {
        /// Iterations done.
        iterations: usize,
    },
    /// The assumed fluxgate scale value is not usable.
    #[error("the assumed fluxgate scale {value} is not a positive finite number")]
    BadAssumedScale {
        /// The value given.
        value: f64,
    },
    /// A scale reading that cannot measure the fluxgate's scale value.
    #[error("scale reading {index}: {reason}")]
    BadScaleReading {
        /// Index among the set's scale readings.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The mark readings cannot give an azimuth.
    #[error("mark: {0}")]
    Mark(String),
}
