#![recursion_limit = "256"]
//! What a station does with its stored baselines: exports (INTERMAGNET IBFV2.00, CSV, JSON)
//! for a date range, the adopted baseline fitted over the stored series, the baseline plot,
//! the full report of one night, and the import of manual DI measurements (MagPy's DI text)
//! as a second instrument beside the automatic one.
//!
//! Loading ([`data::load_sets`], [`report::night`], [`manual::store`]) is async and thin, and
//! reads through an [`ObservationSource`]: the station's database or the central store; everything else works on loaded rows and returns text, so it is tested
//! without a database.

pub mod adoption;
pub mod data;
pub mod error;
pub mod export;
pub mod manual;
pub mod plot;
pub mod report;
pub mod source;
pub mod synthetic;

pub use crate::adoption::{AdoptFile, Adoption, adopt};
pub use crate::data::{DateRange, SetRow, load_sets};
pub use crate::error::ReportError;
pub use crate::source::{LoadedObservation, ObservationSource};
