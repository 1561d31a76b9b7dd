//! End-to-end tests of the `difluxd` binary: one test binary, one module per command.

mod check_config;
mod daemon;
mod dense_station;
mod device;
mod exports;
mod helpers;
mod logging;
mod magpy_peer;
mod messages;
mod network;
mod paper;
mod process;
mod reduce;
mod scalar_stream;
mod simulation;
mod storage;
mod web;
