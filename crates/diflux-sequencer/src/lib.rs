//! One night's observation as a pure state machine: the daemon feeds it [`Event`]s (the
//! instrument arrived, the fluxgate answered) and carries out the [`Action`]s it returns. No
//! I/O and no clock here, so the whole sequence is tested against the model alone.
//!
//! Sequence: azimuth mark in both faces (scan the laser across a narrow window around the
//! expected reading, across the wide one only if that shows no peak; fit the return peak);
//! then per set the four D positions, each reached in one move to the predicted null,
//! then the four I positions in the meridian the D half just found (or, as configured, all
//! eight in the one order that slews least); a re-point only when the fluxgate is outside its
//! linear range; park at the end. The conventional iterate-to-null strategy is also here, for
//! comparison.

mod mark;
mod plan;
mod record;
mod sequencer;
mod to_set;
mod tour;

pub use mark::{MarkFit, MarkFitError, fit_mark_peak, try_fit_mark_peak};
pub use plan::{MarkPlan, Order, Plan, Prediction, Strategy, Travel, Turn};
pub use record::{MarkScan, Measurement, Observation, PositionReading, SetRecord};
pub use sequencer::{Action, Event, Note, SequenceError, Sequencer, Settle};
pub use to_set::{InputError, InputOptions, reading_set};
