//! The configuration file as the workspace reads it: one TOML document parsed once, the
//! sections its owners deserialise from it, and the one kind of issue they all report.
//!
//! The daemon's file has sections owned by three crates: `diflux-config` owns the daemon's
//! own sections, `diflux-devices` owns `[devices]` and `diflux-sim` owns `[sim]`. None of
//! them may link another (a station build leaves the simulator out, and the drivers know
//! nothing of schedules), so what they share lives here, below all three: the parsed
//! [`Document`] with the position of every key and value, the [`Section`] each owner parses
//! its type from, and the [`Issue`] each owner reports, with its key path, line, column and
//! reason. This crate knows no section's keys.
//!
//! ```
//! use diflux_toml::Document;
//!
//! #[derive(Debug, serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Clock {
//!     speed: f64,
//! }
//!
//! let doc = Document::parse("[clock]\nsped = 2.0\n").unwrap();
//! let error = doc.section("clock").unwrap().parse::<Clock>().unwrap_err();
//! assert_eq!(
//!     error.to_string(),
//!     "clock.sped: unknown field `sped`, expected `speed` (line 2, column 1)"
//! );
//! ```

mod document;
mod issue;

pub use document::{Document, Section};
pub use issue::{ConfigError, Issue, Issues, Location, read_file};
