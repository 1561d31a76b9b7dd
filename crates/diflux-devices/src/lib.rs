//! Device drivers of the automatic fluxgate theodolite: one trait per device kind
//! ([`traits`]), drivers speaking the profiles of `diflux-protocol` ([`drivers`]) over
//! Modbus RTU/TCP and ASCII serial lines ([`transport`]), in-memory fakes ([`fake`]), the
//! `[devices]` configuration ([`config`]), the commissioning probe ([`probe()`]) and raw
//! exchanges with one device, shown as bytes and decoded ([`raw`]).

#![warn(missing_docs)]

pub mod axis;
pub mod config;
pub mod devices;
pub mod drivers;
pub mod error;
pub mod fake;
pub mod health;
pub mod probe;
pub mod raw;
pub mod traits;
pub mod transport;

pub use axis::{Axis, AxisStop, END_ZONE, goal_within_travel};
pub use config::{ConfigError, DevicesConfig, Issue};
pub use devices::{Devices, connect};
pub use error::{DeviceError, DeviceErrorKind, DeviceResult, LinkError};
pub use probe::{ProbeReport, ProbeRow, probe, probe_devices};
pub use raw::{RawDevice, RawExchange, RawRequest};
