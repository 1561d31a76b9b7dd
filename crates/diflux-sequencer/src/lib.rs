//! One night's observation as a pure state machine. The daemon feeds it [`Event`]s (the
//! instrument arrived, the fluxgate answered) and carries out the [`Action`]s it returns.
//! There is no I/O and no clock here, so the whole sequence is tested against the model alone.
//!
//! In the default order ([`Order::Halves`]) the sequence runs:
//! 1. The azimuth mark in the upright face. The laser scans a narrow window around the
//!    expected reading, and the wide window only if that scan shows no peak; the return
//!    signal's peak is then fitted.
//! 2. The first set's four D positions, each reached in one move to the predicted null.
//! 3. The mark in the inverted face, scanned the same way.
//! 4. The four I positions, pointed into the meridian the D half has just found.
//! 5. Further sets, each a D half and an I half, without the mark.
//! 6. Park.
//!
//! [`Order::OneTour`] instead visits all of a set's positions (and, in the first set, both
//! faces of the mark) in the one order that slews least. The axis re-points only when the
//! fluxgate reads outside its linear range. The conventional iterate-to-null strategy is also
//! here, for comparison.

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
