//! The automatic fluxgate theodolite as pure mathematics: frames, the rigid-body forward
//! model, the four positions, and the first-order and exact reductions of a set of readings.
//!
//! No I/O and no async: everything here is a function of its arguments, so the simulator,
//! the daemon and the tests share one model. Conventions are those of `docs/reduction.md`
//! (base frame x north, y east, z down; passive rotations; radians and nT inside).

pub mod angles;
pub mod baseline;
pub mod error;
pub mod exact;
pub mod field;
pub mod first_order;
pub mod instrument;
mod linalg;
mod lm;
pub mod mark;
pub mod paper;
pub mod positions;
mod prepare;
pub mod random;
pub mod result;
pub mod set;
pub mod synthetic;
pub mod time;

pub use baseline::Baseline;
pub use error::ReduceError;
pub use exact::reduce_exact;
pub use field::Field;
pub use first_order::reduce_first_order;
pub use instrument::{InstrumentErrors, Pose, sensor_axis, sensor_output};
pub use positions::{Kind, Position};
pub use result::{HalfEstimate, Method, Reduction, ScaleValue, Uncertainty};
pub use set::{Limits, Orientation, Reading, ReadingSet};

/// Reduces a set with the chosen method.
pub fn reduce(set: &ReadingSet, method: Method) -> Result<Reduction, ReduceError> {
    match method {
        Method::Exact => reduce_exact(set),
        Method::FirstOrder => reduce_first_order(set),
    }
}
