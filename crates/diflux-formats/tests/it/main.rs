//! The formats' integration tests: IBFV2.00 files written and checked, IAGA-2002 files and
//! their columns, MagPy's DI files imported, and the reduce-set file format.

mod common;

mod blv;
mod columns;
mod fuzz;
mod iaga2002;
mod magpy;
mod setfile;
