//! The station's integration tests, on the simulated instrument.

mod failures;
mod scalar_files;
mod simulator;
mod support;
mod variometer_letters;
