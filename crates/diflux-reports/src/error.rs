//! Why an export, plot, report or import could not be made.

use std::path::PathBuf;

/// Why an export, plot, report or import could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The database refused.
    #[error(transparent)]
    Store(#[from] diflux_store::StoreError),
    /// Another source of observations (the network's central store) refused.
    #[error(transparent)]
    Source(Box<dyn std::error::Error + Send + Sync>),
    /// A date on the command line that is not `YYYY-MM-DD`.
    #[error("bad date {text:?}: {reason} (expected YYYY-MM-DD)")]
    BadDate {
        /// What was given.
        text: String,
        /// Why it does not parse.
        reason: String,
    },
    /// `--from` after `--to`.
    #[error("the range {from} to {to} is reversed")]
    ReversedRange {
        /// Start.
        from: String,
        /// End.
        to: String,
    },
    /// Nothing to export in the range.
    #[error(
        "no complete observation with an exact result from {from} to {to} in {db} \
         ({observations} observations in the range)"
    )]
    EmptyRange {
        /// Start date.
        from: String,
        /// End date.
        to: String,
        /// The source: the station's database, or the central store and the station.
        db: String,
        /// Observations of any state found in the range.
        observations: usize,
    },
    /// The BLV file is one year's.
    #[error("a BLV file holds one year: the range {from} to {to} spans several")]
    SeveralYears {
        /// Start date.
        from: String,
        /// End date.
        to: String,
    },
    /// Results of both orientations where one file needs one.
    #[error(
        "set {set_id} (observation {observation_id}, {instrument}) has {found} baselines, the \
         others {expected}: a baseline series has one variometer orientation (re-import \
         manual sets with the station's orientation)"
    )]
    MixedOrientation {
        /// The odd set.
        set_id: i64,
        /// Its observation.
        observation_id: i64,
        /// Its instrument.
        instrument: String,
        /// Its orientation.
        found: &'static str,
        /// The series' orientation.
        expected: &'static str,
    },
    /// Sets of more than one station.
    #[error("the range holds sets of stations {0} and {1}: export one station at a time")]
    SeveralStations(String, String),
    /// The adopted-baseline fit failed for a component.
    #[error("adopted {component} baseline: {source}")]
    Adopt {
        /// Component name.
        component: String,
        /// Why.
        source: diflux_adopt::AdoptError,
    },
    /// The adoption configuration file is wrong.
    #[error("adoption configuration {path}: {reason}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The BLV writer refused a value.
    #[error("cannot write the BLV file: {0}")]
    Blv(#[from] diflux_formats::blv::BlvError),
    /// The plot could not be drawn.
    #[error("cannot draw the plot: {0}")]
    Plot(#[from] crate::plot::PlotError),
    /// No observation on the night asked for.
    #[error("no observation started on {night} (UTC) in {db}")]
    NoObservation {
        /// The date.
        night: String,
        /// The source: the station's database, or the central store and the station.
        db: String,
    },
    /// A manual DI file that cannot be imported.
    #[error("{file}: {reason}")]
    Import {
        /// The DI file.
        file: PathBuf,
        /// Why.
        reason: String,
    },
}
