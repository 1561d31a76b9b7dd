//! The automatic fluxgate theodolite as pure mathematics: frames, the rigid-body forward
//! model, the four positions, and the first-order and exact reductions of a set of readings.
//!
//! No I/O and no async: everything here is a function of its arguments, so the simulator,
//! the daemon and the tests share one model. Conventions are those of
//! `docs/reduction.md` (base frame x north, y east, z down; passive rotations; radians).

pub mod angles;
pub mod field;
pub mod instrument;

pub use field::Field;
pub use instrument::{InstrumentErrors, Pose, sensor_axis, sensor_output};
