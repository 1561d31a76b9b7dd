//! The file formats an observatory exchanges: IAGA-2002 variometer and scalar data (read,
//! write, interpolate), INTERMAGNET's IBFV2.00 baseline file (write, check) and MagPy's DI
//! text format for manual measurements (parse, convert to a set of the reduce format v1), and
//! the reduce format v1 itself (`setfile`): one DI set's readings as JSON, as `difluxd reduce`
//! reads it.
//!
//! Text in, text out: the parsers take `&str` and the writers return `String`; only
//! [`iaga2002::read`] and [`variometer::Variometer`] touch the file system.

pub mod blv;
pub mod columns;
pub mod file_pattern;
pub mod iaga2002;
pub mod magpy;
pub mod setfile;
pub mod variometer;
