//! The configuration's integration tests: every error class names its key, and mutated
//! configuration files never crash a section's owner.

mod config;
mod fuzz;
