//! The reports' integration tests: a simulated year in a temporary database exported as BLV,
//! CSV, JSON, SVG and night reports, and the SVG's structure element by element.

mod reports;
mod svg;
