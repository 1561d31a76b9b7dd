//! The station's integration tests, on the simulated instrument.

mod failures;
mod industrial;
mod refused_writes;
mod scalar_files;
mod simulator;
mod support;
mod variometer_letters;
