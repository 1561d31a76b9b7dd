//! The byte-level protocols of the automatic fluxgate theodolite's devices, as pure data and
//! functions: Modbus RTU/TCP framing and the default register maps of the motor controllers and
//! absolute encoders, and the ASCII lines of the inclinometer, the fluxgate electronics, the
//! laser mark detector and the scalar magnetometer.
//!
//! No I/O and no async: the simulator (device side) and the drivers (client side) both encode
//! and decode with these functions, so the two cannot drift apart. `docs/devices.md` documents
//! every default profile byte for byte.
//!
//! Every profile is a serde struct with `Default` = the default hardware profile; a station
//! overrides single fields in TOML (unknown fields are rejected).

#![warn(missing_docs)]

pub mod ascii;
pub mod civil;
pub mod drive;
pub mod encoder;
pub mod endpoints;
pub mod error;
pub mod fluxgate;
pub mod inclinometer;
pub mod line;
pub mod mark;
pub mod modbus;
pub mod motor;
pub mod profiles;
pub mod regmap;
pub mod scalar;
pub mod scpi;
pub mod serial;
pub mod station;

pub use endpoints::Endpoints;
pub use error::{ExceptionCode, ProtocolError};
pub use profiles::DeviceProfiles;
