//! The adopted-baseline fit's integration tests: curves it must recover, and properties over
//! random lines, noise and outliers.

mod fit;
mod properties;
