//! The station around the instrument: the field, the variometer and its files, the scalar
//! magnetometer.

pub mod field;
pub mod iaga_writer;
pub mod variometer;
