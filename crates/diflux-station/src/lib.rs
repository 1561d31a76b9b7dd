//! The station side of difluxd: carries out an observation's sequence on the instrument's
//! devices ([`runner`]), has its sets reduced, judged and stored by [`diflux_pipeline`] with
//! the station's variometer and scalar data, and runs the nightly schedule ([`daemon`]).

pub mod clock;
pub mod daemon;
pub mod error;
pub mod observation;
mod planning;
pub mod runner;
pub mod scalar;
#[cfg(feature = "simulator")]
pub mod simulated;

pub use clock::{Clock, SystemClock};
/// The fluxgate electronics' profile, which a [`observation::Station`] is given.
pub use diflux_protocol::fluxgate::FluxgateProfile;
pub use error::{ObservationError, ScalarFilesError, Stage, StationError, describe};
pub use runner::{Progress, RunOutcome, RunSettings, axis_travel, run_sequence};
