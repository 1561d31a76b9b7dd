//! The model's integration tests: the seed paper's check values, both reductions against the
//! exact forward model, and the fluxgate scale value.

mod paper;
mod reduction;
mod scale;
