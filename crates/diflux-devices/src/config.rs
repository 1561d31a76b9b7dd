//! The `[devices]` section of the daemon's configuration: buses, one entry per device with
//! its transport, protocol profile (a named base plus overrides) and timeouts.
//!
//! ```toml
//! [devices.buses.rs485]
//! port = "/dev/ttyUSB0"
//! settings = { baud = 19200, parity = "even" }
//!
//! [devices.motor_azimuth]
//! rtu = { bus = "rs485", unit = 1 }
//!
//! [devices.encoder_azimuth]
//! tcp = { address = "192.168.1.20:502", unit = 11 }
//! profile = { counts_per_rev = 8388608 }
//!
//! [devices.motor_elevation]
//! rtu = { bus = "rs485", unit = 2 }
//! [devices.motor_elevation.profile]
//! name = "default"                  # base profile (the only one built in: docs/devices.md)
//! target_position = 0x0010          # then any field of diflux_protocol::motor::MotorProfile
//! word_order = "low_first"
//!
//! [devices.fluxgate]
//! serial = { port = "/dev/ttyS1", baud = 19200 }   # baud overrides profile.serial.baud
//! timeout_ms = 500                  # beyond the averaging time
//! ```
//!
//! Timeouts are wall-clock milliseconds; `time_scale` (a simulator running faster than real
//! time) scales only what the instrument does: averaging, moves, axis speeds, the stream.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;

use diflux_protocol::encoder::EncoderProfile;
use diflux_protocol::fluxgate::FluxgateProfile;
use diflux_protocol::inclinometer::InclinometerProfile;
use diflux_protocol::mark::MarkProfile;
use diflux_protocol::motor::MotorProfile;
use diflux_protocol::profiles::RtuBus;
use diflux_protocol::scalar::ScalarProfile;
use diflux_protocol::serial::SerialSettings;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::transport::BackoffConfig;

/// The `[devices]` section: buses and every device of the instrument.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DevicesConfig {
    /// RS-485 buses by name, referenced by the devices' `rtu.bus`.
    #[serde(default)]
    pub buses: BTreeMap<String, BusConfig>,
    /// Instrument time runs this many times faster than the wall clock (a simulator may
    /// accelerate time; real hardware: 1). Device-side durations (averaging, axis speeds)
    /// are divided by it.
    #[serde(default = "one")]
    pub time_scale: f64,
    /// Motor controller of the vertical axis (azimuth, φ).
    pub motor_azimuth: MotorConfig,
    /// Motor controller of the horizontal axis (elevation, β).
    pub motor_elevation: MotorConfig,
    /// Circle encoder of the vertical axis.
    pub encoder_azimuth: EncoderConfig,
    /// Circle encoder of the horizontal axis.
    pub encoder_elevation: EncoderConfig,
    /// Inclinometer on the alidade.
    pub inclinometer: InclinometerConfig,
    /// Fluxgate electronics.
    pub fluxgate: FluxgateConfig,
    /// Laser mark detector, if the station has one.
    #[serde(default)]
    pub mark_detector: Option<MarkConfig>,
    /// Scalar magnetometer, if the station streams one to the daemon.
    #[serde(default)]
    pub scalar: Option<ScalarConfig>,
}

fn one() -> f64 {
    1.0
}

/// One RS-485 bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// Serial device path.
    pub port: PathBuf,
    /// Line settings (default 19200 8E1).
    #[serde(default)]
    pub settings: RtuBus,
    /// Reopen policy after the port is lost.
    #[serde(default)]
    pub backoff: BackoffConfig,
    /// After a timeout or garbled reply, wait for this much silence before the next request.
    #[serde(default = "default_drain_ms")]
    pub drain_ms: u64,
}

fn default_drain_ms() -> u64 {
    20
}

/// A slave on an RS-485 bus.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtuTarget {
    /// Bus name (a key of `devices.buses`).
    pub bus: String,
    /// Unit id, 1..=247.
    pub unit: u8,
}

/// A unit behind a Modbus TCP server or gateway.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TcpTarget {
    /// `host:port`, an IP address (no name lookup at run time).
    pub address: String,
    /// Unit id.
    pub unit: u8,
}

/// A point-to-point serial line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialTarget {
    /// Serial device path.
    pub port: PathBuf,
    /// Baud rate; overrides the profile's `serial.baud`.
    #[serde(default)]
    pub baud: Option<u32>,
    /// Reopen policy after the port is lost.
    #[serde(default)]
    pub backoff: BackoffConfig,
}

/// A motor controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorConfig {
    /// On an RS-485 bus (exactly one of `rtu` and `tcp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtu: Option<RtuTarget>,
    /// Over Modbus TCP.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tcp: Option<TcpTarget>,
    /// Profile: `name` of the base profile (default "default"), then overridden fields of
    /// `diflux_protocol::motor::MotorProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of one request, ms.
    #[serde(default = "default_modbus_timeout_ms")]
    pub timeout_ms: u64,
    /// Longest a move may take, ms of instrument time.
    #[serde(default = "default_move_timeout_ms")]
    pub move_timeout_ms: u64,
    /// Status polling interval while moving, ms.
    #[serde(default = "default_poll_ms")]
    pub poll_ms: u64,
    /// Speed written before moves, deg/s.
    #[serde(default = "default_speed")]
    pub speed_deg_s: f64,
    /// Acceleration written before moves, deg/s².
    #[serde(default = "default_accel")]
    pub accel_deg_s2: f64,
}

/// A circle encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// On an RS-485 bus (exactly one of `rtu` and `tcp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtu: Option<RtuTarget>,
    /// Over Modbus TCP.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tcp: Option<TcpTarget>,
    /// Profile: base `name` plus fields of `diflux_protocol::encoder::EncoderProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of one request, ms.
    #[serde(default = "default_modbus_timeout_ms")]
    pub timeout_ms: u64,
    /// Fastest the axis can turn, deg/s of instrument time; a faster change between two
    /// readings is an implausible jump.
    #[serde(default = "default_max_rate")]
    pub max_rate_deg_s: f64,
    /// Largest disagreement between the encoder's and the motor's change over a move, deg.
    #[serde(default = "default_agreement")]
    pub motor_agreement_deg: f64,
}

/// The inclinometer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InclinometerConfig {
    /// Serial line.
    pub serial: SerialTarget,
    /// Profile: base `name` plus fields of `InclinometerProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of one query, ms.
    #[serde(default = "default_ascii_timeout_ms")]
    pub timeout_ms: u64,
}

/// The fluxgate electronics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluxgateConfig {
    /// Serial line.
    pub serial: SerialTarget,
    /// Profile: base `name` plus fields of `FluxgateProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of a query beyond the averaging time, ms.
    #[serde(default = "default_ascii_timeout_ms")]
    pub timeout_ms: u64,
    /// Samples the probe averages.
    #[serde(default = "default_probe_samples")]
    pub probe_samples: u16,
}

/// The laser mark detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkConfig {
    /// Serial line.
    pub serial: SerialTarget,
    /// Profile: base `name` plus fields of `MarkProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of one query, ms.
    #[serde(default = "default_ascii_timeout_ms")]
    pub timeout_ms: u64,
    /// Level (fraction of full scale) above which the return counts as detected.
    #[serde(default = "default_threshold")]
    pub threshold: f64,
}

/// The scalar magnetometer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalarConfig {
    /// Serial line.
    pub serial: SerialTarget,
    /// Profile: base `name` plus fields of `ScalarProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// How long past the sample interval a missing line counts as a timeout, ms.
    #[serde(default = "default_ascii_timeout_ms")]
    pub timeout_ms: u64,
}

fn default_modbus_timeout_ms() -> u64 {
    200
}
fn default_ascii_timeout_ms() -> u64 {
    500
}
fn default_move_timeout_ms() -> u64 {
    120_000
}
fn default_poll_ms() -> u64 {
    50
}
fn default_speed() -> f64 {
    10.0
}
fn default_accel() -> f64 {
    5.0
}
fn default_max_rate() -> f64 {
    30.0
}
fn default_agreement() -> f64 {
    1.0
}
fn default_probe_samples() -> u16 {
    10
}
fn default_threshold() -> f64 {
    0.5
}

/// One configuration problem, with the key path it concerns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigIssue {
    /// Dotted key path, e.g. `devices.encoder_azimuth.profile.counts_per_rev`.
    pub path: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// Every problem found in a `[devices]` section.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid device configuration:\n  {}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n  "))]
pub struct ConfigError(pub Vec<ConfigIssue>);

#[derive(Default)]
struct Issues(Vec<ConfigIssue>);

impl Issues {
    fn push(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.0.push(ConfigIssue {
            path: path.into(),
            message: message.into(),
        });
    }
}

/// Where a Modbus device is, after validation.
#[derive(Debug, Clone, PartialEq)]
pub enum ModbusAt {
    /// On a bus.
    Rtu {
        /// Bus name.
        bus: String,
        /// Unit id.
        unit: u8,
    },
    /// Over TCP.
    Tcp {
        /// Server address.
        addr: SocketAddr,
        /// Unit id.
        unit: u8,
    },
}

/// A validated, fully resolved configuration: profiles merged, durations typed.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// Buses by name.
    pub buses: BTreeMap<String, BusConfig>,
    /// Instrument-time acceleration.
    pub time_scale: f64,
    /// Azimuth motor.
    pub motor_azimuth: (ModbusAt, MotorProfile),
    /// Elevation motor.
    pub motor_elevation: (ModbusAt, MotorProfile),
    /// Azimuth encoder.
    pub encoder_azimuth: (ModbusAt, EncoderProfile),
    /// Elevation encoder.
    pub encoder_elevation: (ModbusAt, EncoderProfile),
    /// Inclinometer.
    pub inclinometer: InclinometerProfile,
    /// Fluxgate.
    pub fluxgate: FluxgateProfile,
    /// Mark detector.
    pub mark_detector: Option<MarkProfile>,
    /// Scalar magnetometer.
    pub scalar: Option<ScalarProfile>,
}

/// Names of the built-in base profiles. Every kind has the default hardware of
/// `docs/devices.md` as "default".
pub const PROFILE_NAMES: &[&str] = &["default"];

fn base_profile<P: Default>(name: &str) -> Option<P> {
    (name == "default").then(P::default)
}

/// Merges `overrides` (minus its `name` key) over the named base profile.
fn resolve_profile<P>(path: &str, table: &toml::Table, issues: &mut Issues) -> Option<P>
where
    P: Default + Serialize + DeserializeOwned,
{
    let mut overrides = table.clone();
    let name = match overrides.remove("name") {
        None => "default".to_string(),
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            issues.push(
                format!("{path}.name"),
                format!("must be a string, not {}", other.type_str()),
            );
            return None;
        }
    };
    let Some(base) = base_profile::<P>(&name) else {
        issues.push(
            format!("{path}.name"),
            format!(
                "unknown profile \"{name}\" (known: {})",
                PROFILE_NAMES.join(", ")
            ),
        );
        return None;
    };
    let mut merged = match toml::Table::try_from(&base) {
        Ok(t) => t,
        Err(e) => {
            issues.push(path, format!("profile cannot be represented: {e}"));
            return None;
        }
    };
    merge(&mut merged, overrides);
    match toml::Value::Table(merged).try_into::<P>() {
        Ok(p) => Some(p),
        Err(e) => {
            issues.push(path, e.message().trim().to_string());
            None
        }
    }
}

/// Recursive merge: tables merge key by key, everything else replaces.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn check_serial(path: &str, s: &SerialSettings, issues: &mut Issues) {
    if let Err(e) = s.validate() {
        issues.push(path, e.to_string());
    }
}

fn check_bits(path: &str, bits: &[(&str, u8)], issues: &mut Issues) {
    for (i, (name, b)) in bits.iter().enumerate() {
        if *b > 15 {
            issues.push(format!("{path}.{name}"), format!("bit {b} must be 0..=15"));
        }
        if let Some((other, _)) = bits[..i].iter().find(|(_, o)| o == b) {
            issues.push(
                format!("{path}.{name}"),
                format!("bit {b} is also used by {other}"),
            );
        }
    }
}

fn positive(issues: &mut Issues, path: String, v: f64) {
    if !(v.is_finite() && v > 0.0) {
        issues.push(path, "must be > 0");
    }
}

impl DevicesConfig {
    /// Checks the section and returns every problem with its key path.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.resolve().map(|_| ())
    }

    /// Validates and resolves profiles and transports.
    pub fn resolve(&self) -> Result<Resolved, ConfigError> {
        let mut is = Issues::default();
        let root = "devices";
        positive(&mut is, format!("{root}.time_scale"), self.time_scale);
        for (name, bus) in &self.buses {
            let p = format!("{root}.buses.{name}");
            if bus.port.as_os_str().is_empty() {
                is.push(format!("{p}.port"), "must not be empty");
            }
            check_serial(&format!("{p}.settings"), &bus.settings.settings(), &mut is);
            check_backoff(&format!("{p}.backoff"), &bus.backoff, &mut is);
        }

        let mut units: HashMap<String, String> = HashMap::new();
        let mut modbus = |is: &mut Issues,
                          dev: &str,
                          rtu: &Option<RtuTarget>,
                          tcp: &Option<TcpTarget>,
                          timeout_ms: u64| {
            let p = format!("{root}.{dev}");
            if timeout_ms == 0 {
                is.push(format!("{p}.timeout_ms"), "must be > 0");
            }
            let at = match (rtu, tcp) {
                (Some(r), None) => {
                    if !self.buses.contains_key(&r.bus) {
                        let known: Vec<&str> = self.buses.keys().map(String::as_str).collect();
                        is.push(
                            format!("{p}.rtu.bus"),
                            format!(
                                "no bus \"{}\" in devices.buses (defined: {})",
                                r.bus,
                                if known.is_empty() {
                                    "none".to_string()
                                } else {
                                    known.join(", ")
                                }
                            ),
                        );
                    }
                    if !(1..=247).contains(&r.unit) {
                        is.push(format!("{p}.rtu.unit"), "must be 1..=247");
                    }
                    Some(ModbusAt::Rtu {
                        bus: r.bus.clone(),
                        unit: r.unit,
                    })
                }
                (None, Some(t)) => match t.address.parse::<SocketAddr>() {
                    Ok(addr) => Some(ModbusAt::Tcp { addr, unit: t.unit }),
                    Err(e) => {
                        is.push(
                            format!("{p}.tcp.address"),
                            format!("\"{}\" is not ip:port ({e})", t.address),
                        );
                        None
                    }
                },
                (None, None) => {
                    is.push(p.clone(), "needs a transport: `rtu` or `tcp`");
                    None
                }
                (Some(_), Some(_)) => {
                    is.push(p.clone(), "has both `rtu` and `tcp`; choose one");
                    None
                }
            };
            if let Some(at) = &at {
                let key = match at {
                    ModbusAt::Rtu { bus, unit } => format!("bus {bus} unit {unit}"),
                    ModbusAt::Tcp { addr, unit } => format!("{addr} unit {unit}"),
                };
                if let Some(other) = units.insert(key.clone(), dev.to_string()) {
                    is.push(p.clone(), format!("{key} is also used by devices.{other}"));
                }
            }
            at
        };

        let motors = [
            ("motor_azimuth", &self.motor_azimuth),
            ("motor_elevation", &self.motor_elevation),
        ]
        .map(|(dev, m)| {
            let at = modbus(&mut is, dev, &m.rtu, &m.tcp, m.timeout_ms);
            let p = format!("{root}.{dev}");
            for (k, v) in [
                ("move_timeout_ms", m.move_timeout_ms),
                ("poll_ms", m.poll_ms),
            ] {
                if v == 0 {
                    is.push(format!("{p}.{k}"), "must be > 0");
                }
            }
            positive(&mut is, format!("{p}.speed_deg_s"), m.speed_deg_s);
            positive(&mut is, format!("{p}.accel_deg_s2"), m.accel_deg_s2);
            let pp = format!("{p}.profile");
            let prof = resolve_profile::<MotorProfile>(&pp, &m.profile, &mut is);
            if let Some(pr) = &prof {
                check_motor(&pp, pr, &mut is);
                if pr.speed_unit_deg_s > 0.0 && m.speed_deg_s / pr.speed_unit_deg_s > 65535.0 {
                    is.push(
                        format!("{p}.speed_deg_s"),
                        "exceeds what the speed register can hold",
                    );
                }
            }
            at.zip(prof)
        });
        let encoders = [
            ("encoder_azimuth", &self.encoder_azimuth),
            ("encoder_elevation", &self.encoder_elevation),
        ]
        .map(|(dev, e)| {
            let at = modbus(&mut is, dev, &e.rtu, &e.tcp, e.timeout_ms);
            let p = format!("{root}.{dev}");
            positive(&mut is, format!("{p}.max_rate_deg_s"), e.max_rate_deg_s);
            positive(
                &mut is,
                format!("{p}.motor_agreement_deg"),
                e.motor_agreement_deg,
            );
            let pp = format!("{p}.profile");
            let prof = resolve_profile::<EncoderProfile>(&pp, &e.profile, &mut is);
            if let Some(pr) = &prof {
                if pr.counts_per_rev == 0 {
                    is.push(format!("{pp}.counts_per_rev"), "must be > 0");
                }
                check_bits(
                    &pp,
                    &[("bit_valid", pr.bit_valid), ("bit_error", pr.bit_error)],
                    &mut is,
                );
            }
            at.zip(prof)
        });

        let mut ports: HashMap<PathBuf, String> = self
            .buses
            .iter()
            .map(|(n, b)| (b.port.clone(), format!("buses.{n}")))
            .collect();
        let mut serial = |is: &mut Issues,
                          dev: &str,
                          t: &SerialTarget,
                          timeout_ms: u64,
                          s: &mut SerialSettings| {
            let p = format!("{root}.{dev}");
            if t.port.as_os_str().is_empty() {
                is.push(format!("{p}.serial.port"), "must not be empty");
            } else if let Some(other) = ports.insert(t.port.clone(), dev.to_string()) {
                is.push(
                    format!("{p}.serial.port"),
                    format!("{} is also used by devices.{other}", t.port.display()),
                );
            }
            if timeout_ms == 0 {
                is.push(format!("{p}.timeout_ms"), "must be > 0");
            }
            check_backoff(&format!("{p}.serial.backoff"), &t.backoff, is);
            if let Some(b) = t.baud {
                s.baud = b;
            }
            check_serial(&format!("{p}.serial"), s, is);
        };

        let inclinometer = {
            let c = &self.inclinometer;
            let pp = format!("{root}.inclinometer.profile");
            resolve_profile::<InclinometerProfile>(&pp, &c.profile, &mut is).map(|mut pr| {
                serial(
                    &mut is,
                    "inclinometer",
                    &c.serial,
                    c.timeout_ms,
                    &mut pr.serial,
                );
                positive(&mut is, format!("{pp}.range_arcsec"), pr.range_arcsec);
                if pr.temperature_min_c >= pr.temperature_max_c {
                    is.push(
                        format!("{pp}.temperature_min_c"),
                        "must be below temperature_max_c",
                    );
                }
                pr
            })
        };
        let fluxgate = {
            let c = &self.fluxgate;
            let p = format!("{root}.fluxgate");
            let pp = format!("{p}.profile");
            resolve_profile::<FluxgateProfile>(&pp, &c.profile, &mut is).map(|mut pr| {
                serial(&mut is, "fluxgate", &c.serial, c.timeout_ms, &mut pr.serial);
                positive(&mut is, format!("{pp}.range_nt"), pr.range_nt);
                positive(&mut is, format!("{pp}.sample_rate_hz"), pr.sample_rate_hz);
                if pr.max_samples == 0 {
                    is.push(format!("{pp}.max_samples"), "must be > 0");
                }
                if c.probe_samples == 0 || c.probe_samples > pr.max_samples {
                    is.push(
                        format!("{p}.probe_samples"),
                        format!("must be 1..={}", pr.max_samples),
                    );
                }
                pr
            })
        };
        let mark_detector = self.mark_detector.as_ref().map(|c| {
            let p = format!("{root}.mark_detector");
            let pp = format!("{p}.profile");
            if !(c.threshold > 0.0 && c.threshold < 1.0) {
                is.push(format!("{p}.threshold"), "must be between 0 and 1");
            }
            resolve_profile::<MarkProfile>(&pp, &c.profile, &mut is).map(|mut pr| {
                serial(
                    &mut is,
                    "mark_detector",
                    &c.serial,
                    c.timeout_ms,
                    &mut pr.serial,
                );
                if pr.full_scale == 0 {
                    is.push(format!("{pp}.full_scale"), "must be > 0");
                }
                pr
            })
        });
        let scalar = self.scalar.as_ref().map(|c| {
            let pp = format!("{root}.scalar.profile");
            resolve_profile::<ScalarProfile>(&pp, &c.profile, &mut is).map(|mut pr| {
                serial(&mut is, "scalar", &c.serial, c.timeout_ms, &mut pr.serial);
                positive(&mut is, format!("{pp}.interval_s"), pr.interval_s);
                if pr.min_nt >= pr.max_nt {
                    is.push(format!("{pp}.min_nt"), "must be below max_nt");
                }
                if pr.min_quality > 99 {
                    is.push(format!("{pp}.min_quality"), "must be 0..=99");
                }
                pr
            })
        });

        if !is.0.is_empty() {
            return Err(ConfigError(is.0));
        }
        let [ma, me] = motors;
        let [ea, ee] = encoders;
        const OK: &str = "no issue, so resolved";
        Ok(Resolved {
            buses: self.buses.clone(),
            time_scale: self.time_scale,
            motor_azimuth: ma.expect(OK),
            motor_elevation: me.expect(OK),
            encoder_azimuth: ea.expect(OK),
            encoder_elevation: ee.expect(OK),
            inclinometer: inclinometer.expect("resolved"),
            fluxgate: fluxgate.expect("resolved"),
            mark_detector: mark_detector.map(|m| m.expect("resolved")),
            scalar: scalar.map(|s| s.expect("resolved")),
        })
    }
}

fn check_backoff(path: &str, b: &BackoffConfig, is: &mut Issues) {
    if b.initial_ms == 0 {
        is.push(format!("{path}.initial_ms"), "must be > 0");
    }
    if b.max_ms < b.initial_ms {
        is.push(format!("{path}.max_ms"), "must be >= initial_ms");
    }
}

fn check_motor(pp: &str, pr: &MotorProfile, is: &mut Issues) {
    if pr.counts_per_rev == 0 || pr.counts_per_rev > i32::MAX as u32 {
        is.push(format!("{pp}.counts_per_rev"), "must be 1..=2147483647");
    }
    positive(is, format!("{pp}.speed_unit_deg_s"), pr.speed_unit_deg_s);
    positive(is, format!("{pp}.accel_unit_deg_s2"), pr.accel_unit_deg_s2);
    let b = &pr.bits;
    check_bits(
        &format!("{pp}.bits"),
        &[
            ("moving", b.moving),
            ("in_position", b.in_position),
            ("fault", b.fault),
            ("stall", b.stall),
            ("homed", b.homed),
        ],
        is,
    );
    let cmds = [
        ("cmd_move_absolute", pr.cmd_move_absolute),
        ("cmd_stop", pr.cmd_stop),
        ("cmd_home", pr.cmd_home),
        ("cmd_reset", pr.cmd_reset),
    ];
    for (i, (name, v)) in cmds.iter().enumerate() {
        if let Some((other, _)) = cmds[..i].iter().find(|(_, o)| o == v) {
            is.push(format!("{pp}.{name}"), format!("value {v} is also {other}"));
        }
    }
    if pr.target_position == u16::MAX {
        is.push(
            format!("{pp}.target_position"),
            "needs two registers below 0xFFFF",
        );
    }
}

impl MotorConfig {
    /// A motor at `at` with default profile and timings.
    pub fn new(at: &ModbusAt) -> Self {
        let (rtu, tcp) = at.targets();
        Self {
            rtu,
            tcp,
            profile: toml::Table::new(),
            timeout_ms: default_modbus_timeout_ms(),
            move_timeout_ms: default_move_timeout_ms(),
            poll_ms: default_poll_ms(),
            speed_deg_s: default_speed(),
            accel_deg_s2: default_accel(),
        }
    }
}

impl EncoderConfig {
    /// An encoder at `at` with default profile and limits.
    pub fn new(at: &ModbusAt) -> Self {
        let (rtu, tcp) = at.targets();
        Self {
            rtu,
            tcp,
            profile: toml::Table::new(),
            timeout_ms: default_modbus_timeout_ms(),
            max_rate_deg_s: default_max_rate(),
            motor_agreement_deg: default_agreement(),
        }
    }
}

impl SerialTarget {
    /// A line on `port` with the profile's baud rate.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            port: port.into(),
            baud: None,
            backoff: BackoffConfig::default(),
        }
    }
}

impl ModbusAt {
    fn targets(&self) -> (Option<RtuTarget>, Option<TcpTarget>) {
        match self {
            Self::Rtu { bus, unit } => (
                Some(RtuTarget {
                    bus: bus.clone(),
                    unit: *unit,
                }),
                None,
            ),
            Self::Tcp { addr, unit } => (
                None,
                Some(TcpTarget {
                    address: addr.to_string(),
                    unit: *unit,
                }),
            ),
        }
    }

    /// Unit id.
    pub fn unit(&self) -> u8 {
        match self {
            Self::Rtu { unit, .. } | Self::Tcp { unit, .. } => *unit,
        }
    }
}

impl InclinometerConfig {
    /// An inclinometer on `port` with default profile and timeout.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: SerialTarget::new(port),
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
        }
    }
}

impl FluxgateConfig {
    /// Fluxgate electronics on `port` with default profile and timeout.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: SerialTarget::new(port),
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
            probe_samples: default_probe_samples(),
        }
    }
}

impl MarkConfig {
    /// A mark detector on `port` with default profile and threshold.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: SerialTarget::new(port),
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
            threshold: default_threshold(),
        }
    }
}

impl ScalarConfig {
    /// A scalar magnetometer on `port` with default profile and timeout.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: SerialTarget::new(port),
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
        }
    }
}

impl DevicesConfig {
    /// Reads the `[devices]` section of a whole daemon configuration file, ignoring the
    /// other sections. Syntax and unknown keys are errors (with line and column); values
    /// are checked by [`DevicesConfig::validate`].
    pub fn from_toml_section(text: &str) -> Result<Self, ConfigError> {
        #[derive(Deserialize)]
        struct Document {
            devices: Option<DevicesConfig>,
        }
        let doc: Document = toml::from_str(text).map_err(|e| {
            ConfigError(vec![ConfigIssue {
                path: "devices".into(),
                message: e.to_string().trim_end().to_string(),
            }])
        })?;
        doc.devices.ok_or_else(|| {
            ConfigError(vec![ConfigIssue {
                path: "devices".into(),
                message: "no [devices] section".into(),
            }])
        })
    }
}

/// Where a set of devices is served, as the simulator reports it (`diflux_sim::DeviceTable`).
#[derive(Debug, Clone, PartialEq)]
pub struct Endpoints {
    /// The RS-485 bus.
    pub rs485: PathBuf,
    /// The Modbus TCP server.
    pub tcp: SocketAddr,
    /// Inclinometer line.
    pub inclinometer: PathBuf,
    /// Fluxgate line.
    pub fluxgate: PathBuf,
    /// Mark detector line.
    pub mark: PathBuf,
    /// Scalar magnetometer line.
    pub scalar: PathBuf,
    /// Unit ids: azimuth motor, elevation motor, azimuth encoder, elevation encoder.
    pub units: [u8; 4],
}

/// Which link the Modbus devices are reached over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModbusVia {
    /// The RS-485 bus (RTU).
    Rtu,
    /// Modbus TCP.
    Tcp,
}

/// Name of the bus [`DevicesConfig::for_endpoints`] defines.
pub const ENDPOINT_BUS: &str = "rs485";

impl DevicesConfig {
    /// A configuration for devices served at `endpoints` with `profiles` (the simulator's
    /// own, so that both sides agree), its clock running `time_scale` times real time.
    pub fn for_endpoints(
        endpoints: &Endpoints,
        profiles: &diflux_protocol::DeviceProfiles,
        time_scale: f64,
        via: ModbusVia,
    ) -> Self {
        let at = |unit| match via {
            ModbusVia::Rtu => ModbusAt::Rtu {
                bus: ENDPOINT_BUS.into(),
                unit,
            },
            ModbusVia::Tcp => ModbusAt::Tcp {
                addr: endpoints.tcp,
                unit,
            },
        };
        let [ma, me, ea, ee] = endpoints.units;
        let motor = |unit| MotorConfig {
            profile: profile_table(&profiles.motor),
            ..MotorConfig::new(&at(unit))
        };
        let encoder = |unit| EncoderConfig {
            profile: profile_table(&profiles.encoder),
            ..EncoderConfig::new(&at(unit))
        };
        let mut buses = BTreeMap::new();
        buses.insert(
            ENDPOINT_BUS.to_string(),
            BusConfig {
                port: endpoints.rs485.clone(),
                settings: profiles.rtu_bus,
                backoff: BackoffConfig::default(),
                drain_ms: default_drain_ms(),
            },
        );
        Self {
            buses,
            time_scale,
            motor_azimuth: motor(ma),
            motor_elevation: motor(me),
            encoder_azimuth: encoder(ea),
            encoder_elevation: encoder(ee),
            inclinometer: InclinometerConfig {
                profile: profile_table(&profiles.inclinometer),
                ..InclinometerConfig::new(&endpoints.inclinometer)
            },
            fluxgate: FluxgateConfig {
                profile: profile_table(&profiles.fluxgate),
                ..FluxgateConfig::new(&endpoints.fluxgate)
            },
            mark_detector: Some(MarkConfig {
                profile: profile_table(&profiles.mark),
                ..MarkConfig::new(&endpoints.mark)
            }),
            scalar: Some(ScalarConfig {
                profile: profile_table(&profiles.scalar),
                ..ScalarConfig::new(&endpoints.scalar)
            }),
        }
    }
}

/// Serialises a profile as override table (every field set), for configurations generated
/// from a known profile (the simulator's).
pub fn profile_table<P: Serialize>(profile: &P) -> toml::Table {
    toml::Table::try_from(profile).expect("profiles are plain data")
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIM_SAMPLE: &str = include_str!("../config/sim-devices.toml");

    const EXAMPLE: &str = r#"
        [buses.rs485]
        port = "/dev/ttyUSB0"
        settings = { baud = 38400 }

        [motor_azimuth]
        rtu = { bus = "rs485", unit = 1 }
        [motor_elevation]
        rtu = { bus = "rs485", unit = 2 }
        profile = { target_position = 0x10, bits = { stall = 9 } }
        [encoder_azimuth]
        rtu = { bus = "rs485", unit = 11 }
        [encoder_elevation]
        tcp = { address = "127.0.0.1:1502", unit = 12 }
        profile = { name = "default", counts_per_rev = 8388608 }
        [inclinometer]
        serial = { port = "/dev/ttyS1" }
        [fluxgate]
        serial = { port = "/dev/ttyS2", baud = 19200 }
        timeout_ms = 800
        [scalar]
        serial = { port = "/dev/ttyS3" }
    "#;

    fn parse(s: &str) -> DevicesConfig {
        toml::from_str(s).unwrap()
    }

    fn paths(e: ConfigError) -> Vec<String> {
        e.0.into_iter().map(|i| i.to_string()).collect()
    }

    #[test]
    fn example_resolves_with_overrides_merged() {
        let r = parse(EXAMPLE).resolve().unwrap();
        assert_eq!(r.buses["rs485"].settings.baud, 38400);
        assert_eq!(
            r.buses["rs485"].settings.parity,
            diflux_protocol::serial::Parity::Even
        );
        assert_eq!(r.motor_elevation.1.target_position, 0x10);
        assert_eq!(r.motor_elevation.1.bits.stall, 9);
        assert_eq!(r.motor_elevation.1.bits.fault, 2);
        assert_eq!(r.motor_azimuth.1, MotorProfile::default());
        assert_eq!(r.encoder_elevation.1.counts_per_rev, 1 << 23);
        assert_eq!(
            r.encoder_elevation.0,
            ModbusAt::Tcp {
                addr: "127.0.0.1:1502".parse().unwrap(),
                unit: 12
            }
        );
        assert_eq!(r.fluxgate.serial.baud, 19200);
        assert_eq!(r.inclinometer.serial.baud, 9600);
        assert!(r.mark_detector.is_none());
        assert!(r.scalar.is_some());
    }

    #[test]
    fn unknown_keys_are_rejected_by_serde() {
        let bad = EXAMPLE.replace("[inclinometer]", "[inclinometer]\ntimeout = 3");
        let e = toml::from_str::<DevicesConfig>(&bad).unwrap_err();
        assert!(e.to_string().contains("timeout"), "{e}");
        let bad = EXAMPLE.replace("[scalar]", "[scalr]");
        assert!(toml::from_str::<DevicesConfig>(&bad).is_err());
        // The sign of the output is the instrument's (`instrument.residual_sign`), not the
        // driver's.
        let bad = EXAMPLE.replace("timeout_ms = 800", "timeout_ms = 800\npolarity = -1");
        let e = toml::from_str::<DevicesConfig>(&bad).unwrap_err();
        assert!(e.to_string().contains("unknown field `polarity`"), "{e}");
    }

    #[test]
    fn errors_name_the_key_path() {
        let bad = EXAMPLE
            .replace(
                "profile = { name = \"default\", counts_per_rev = 8388608 }",
                "profile = { counts_per_rev = 0 }",
            )
            .replace("unit = 2 }", "unit = 1 }")
            .replace("bus = \"rs485\", unit = 11", "bus = \"rs458\", unit = 11")
            .replace("target_position = 0x10,", "target_postion = 0x10,")
            .replace("timeout_ms = 800", "timeout_ms = 0");
        let p = paths(parse(&bad).validate().unwrap_err());
        assert!(
            p.contains(&"devices.encoder_elevation.profile.counts_per_rev: must be > 0".into()),
            "{p:#?}"
        );
        assert!(
            p.iter().any(|s| s.starts_with(
                "devices.motor_elevation: bus rs485 unit 1 is also used by devices.motor_azimuth"
            )),
            "{p:#?}"
        );
        assert!(
            p.iter()
                .any(|s| s.starts_with("devices.encoder_azimuth.rtu.bus: no bus \"rs458\"")),
            "{p:#?}"
        );
        assert!(
            p.iter()
                .any(|s| s.starts_with("devices.motor_elevation.profile: ")
                    && s.contains("target_postion")),
            "{p:#?}"
        );
        assert!(
            p.contains(&"devices.fluxgate.timeout_ms: must be > 0".into()),
            "{p:#?}"
        );
    }

    #[test]
    fn transport_must_be_exactly_one_and_ports_unique() {
        let bad = EXAMPLE
            .replace(
                "[motor_azimuth]\n        rtu = { bus = \"rs485\", unit = 1 }",
                "[motor_azimuth]\n        rtu = { bus = \"rs485\", unit = 1 }\n        tcp = { address = \"127.0.0.1:502\", unit = 1 }",
            )
            .replace("[encoder_elevation]\n        tcp = { address = \"127.0.0.1:1502\", unit = 12 }", "[encoder_elevation]\n        tcp = { address = \"localhost:1502\", unit = 12 }")
            .replace("/dev/ttyS3", "/dev/ttyS1")
            .replace("name = \"default\"", "name = \"acme\"");
        let p = paths(parse(&bad).validate().unwrap_err());
        let want = [
            "devices.motor_azimuth: has both `rtu` and `tcp`; choose one",
            "devices.scalar.serial.port: /dev/ttyS1 is also used by devices.inclinometer",
            "devices.encoder_elevation.profile.name: unknown profile \"acme\" (known: default)",
        ];
        for w in want {
            assert!(p.contains(&w.to_string()), "{w} not in {p:#?}");
        }
        assert!(
            p.iter().any(|s| s.starts_with(
                "devices.encoder_elevation.tcp.address: \"localhost:1502\" is not ip:port"
            )),
            "{p:#?}"
        );
    }

    #[test]
    fn section_of_a_daemon_file() {
        let doc = format!(
            "[daemon]\nschedule = \"0 2 * * *\"\n\n{}",
            EXAMPLE
                .lines()
                .map(|l| match l.trim().strip_prefix('[') {
                    Some(rest) => format!("[devices.{rest}"),
                    None => l.to_string(),
                })
                .collect::<Vec<_>>()
                .join("\n")
        );
        let c = DevicesConfig::from_toml_section(&doc).unwrap();
        assert_eq!(c, parse(EXAMPLE));
        let e = DevicesConfig::from_toml_section("[daemon]\n").unwrap_err();
        assert_eq!(e.0[0].to_string(), "devices: no [devices] section");
        let typo = doc.replace(
            "[devices.inclinometer]",
            "[devices.inclinometer]\ntimeout = 1",
        );
        let e = DevicesConfig::from_toml_section(&typo).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("timeout") && msg.contains("line"), "{msg}");
    }

    #[test]
    fn sample_configuration_for_the_standalone_simulator_is_valid() {
        let c = DevicesConfig::from_toml_section(SIM_SAMPLE).unwrap();
        let r = c.resolve().unwrap();
        assert_eq!(
            r.buses["rs485"].port,
            PathBuf::from("/tmp/diflux-sim/rs485")
        );
        assert_eq!(
            r.motor_elevation.0,
            ModbusAt::Rtu {
                bus: "rs485".into(),
                unit: 2
            }
        );
        assert_eq!(r.scalar, Some(ScalarProfile::default()));
    }

    #[test]
    fn generated_tables_round_trip() {
        let mut c = parse(EXAMPLE);
        let prof = EncoderProfile {
            counts_per_rev: 1 << 20,
            ..EncoderProfile::default()
        };
        c.encoder_azimuth.profile = profile_table(&prof);
        let text = toml::to_string(&c).unwrap();
        let back: DevicesConfig = toml::from_str(&text).unwrap();
        assert_eq!(back.resolve().unwrap().encoder_azimuth.1, prof);
    }
}
