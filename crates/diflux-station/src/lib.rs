//! The station side of difluxd: carries out an observation's sequence on the instrument's
//! devices ([`runner`]), turns its sets into reductions with the station's variometer and
//! scalar data, judges them, and stores them.

pub mod clock;
pub mod daemon;
pub mod observation;
pub mod pipeline;
pub mod quality;
pub mod reprocess;
pub mod runner;
pub mod scalar;
pub mod simulated;

pub use clock::{Clock, SystemClock};
pub use runner::{Progress, RunOutcome, RunSettings, axis_travel, run_sequence};
