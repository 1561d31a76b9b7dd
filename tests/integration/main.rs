//! End-to-end tests of the `difluxd` binary: one test binary, one module per command.

mod daemon;
mod exports;
mod helpers;
mod logging;
mod network;
mod paper;
mod reduce;
