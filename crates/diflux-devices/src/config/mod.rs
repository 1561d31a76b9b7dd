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
use diflux_toml::{Document, Section};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::transport::BackoffConfig;

mod endpoints;
mod line;
mod modbus;
mod resolve;

pub use diflux_protocol::Endpoints;
pub use diflux_toml::{ConfigError, Issue};
pub use endpoints::{ENDPOINT_BUS, ModbusVia, ServedAt, profile_table};
pub use line::{FluxgateAt, LineAt, LineTcpTarget};
pub use modbus::MOTOR_PROFILE_NAMES;
pub use resolve::{ModbusAt, PROFILE_NAMES, Resolved};

/// The key of the drivers' section in the daemon's configuration file.
pub const SECTION: &str = "devices";

/// The `[devices]` section: the RS-485 buses and every device of the instrument.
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

/// One RS-485 bus, shared by the Modbus devices on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// The path of the serial device.
    pub port: PathBuf,
    /// The line settings (default 19200 8E1).
    #[serde(default)]
    pub settings: RtuBus,
    /// Reopen policy after the port is lost.
    #[serde(default)]
    pub backoff: BackoffConfig,
    /// After a timeout or garbled reply, wait for this much silence before the next request.
    #[serde(default = "default_drain_ms")]
    pub drain_ms: u64,
    /// After a timeout, wait until the line has been quiet this long before the next
    /// request, so that a late reply is discarded (default: twice the longest `timeout_ms`
    /// of the bus's devices).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub late_reply_quiet_ms: Option<u64>,
    /// How many times a request is repeated after a lost, garbled or late reply or a busy
    /// device, before its error counts (default 2).
    #[serde(default = "default_repeats")]
    pub repeats: u32,
}

fn default_drain_ms() -> u64 {
    20
}

fn default_repeats() -> u32 {
    crate::transport::modbus::DEFAULT_REPEATS
}

/// Where a Modbus device is on an RS-485 bus.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtuTarget {
    /// Bus name (a key of `devices.buses`).
    pub bus: String,
    /// Unit id, 1..=247.
    pub unit: u8,
}

/// Where a Modbus device is behind a Modbus TCP server or gateway.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TcpTarget {
    /// `host:port`, an IP address (no name lookup at run time).
    pub address: String,
    /// Unit id.
    pub unit: u8,
}

/// The serial line of a device that has a port to itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialTarget {
    /// The path of the serial device.
    pub port: PathBuf,
    /// The baud rate; overrides the profile's `serial.baud`.
    #[serde(default)]
    pub baud: Option<u32>,
    /// Reopen policy after the port is lost.
    #[serde(default)]
    pub backoff: BackoffConfig,
}

/// How a motor controller is reached and driven.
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

/// How a circle encoder is reached and its readings judged.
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

/// How the inclinometer is reached: a line device on a serial line, or a Modbus device
/// (`rtu` or `tcp`) whose profile has a register map (`registers`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InclinometerConfig {
    /// Serial line (exactly one of `serial`, `rtu` and `tcp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serial: Option<SerialTarget>,
    /// On an RS-485 bus, a Modbus unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtu: Option<RtuTarget>,
    /// Over Modbus TCP.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tcp: Option<TcpTarget>,
    /// Profile: base `name` plus fields of `InclinometerProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of one query, ms.
    #[serde(default = "default_ascii_timeout_ms")]
    pub timeout_ms: u64,
    /// How many times a query of a serial inclinometer is sent again after a lost, late or
    /// garbled reply, before its error counts (default 2; a Modbus inclinometer repeats as
    /// its bus or TCP link does).
    #[serde(default = "default_line_repeats")]
    pub repeats: u32,
}

/// How the fluxgate electronics are reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluxgateConfig {
    /// Serial line (exactly one of `serial` and `tcp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serial: Option<SerialTarget>,
    /// A raw TCP socket, as a SCPI voltmeter serves on port 5025.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tcp: Option<LineTcpTarget>,
    /// A SCPI voltmeter reading the electronics' analog output; without it the electronics
    /// speak the line protocol of `profile`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scpi: Option<diflux_protocol::scpi::ScpiVoltmeter>,
    /// Profile: base `name` plus fields of `FluxgateProfile`.
    #[serde(default)]
    pub profile: toml::Table,
    /// Timeout of a query beyond the averaging time, ms.
    #[serde(default = "default_ascii_timeout_ms")]
    pub timeout_ms: u64,
    /// Samples the probe averages.
    #[serde(default = "default_probe_samples")]
    pub probe_samples: u16,
    /// How many times a query is sent again after a lost, late or garbled reply, before its
    /// error counts (default 2); an average is never repeated (the station times a reading
    /// by its call).
    #[serde(default = "default_line_repeats")]
    pub repeats: u32,
}

/// How the laser mark detector is reached, and when its return counts as the mark.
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
    /// How many times a query is sent again after a lost, late or garbled reply, before its
    /// error counts (default 2).
    #[serde(default = "default_line_repeats")]
    pub repeats: u32,
}

/// How the scalar magnetometer's stream is reached.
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

fn default_line_repeats() -> u32 {
    crate::transport::modbus::DEFAULT_REPEATS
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

impl MotorConfig {
    /// Creates the configuration of a motor at `at` with the default profile and timings.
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
    /// Creates the configuration of an encoder at `at` with the default profile and limits.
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
    /// Creates a line on `port` at the profile's baud rate.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            port: port.into(),
            baud: None,
            backoff: BackoffConfig::default(),
        }
    }
}

impl InclinometerConfig {
    /// Creates the configuration of an inclinometer on `port` with the default profile and
    /// timeout.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: Some(SerialTarget::new(port)),
            rtu: None,
            tcp: None,
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
            repeats: default_line_repeats(),
        }
    }
}

impl FluxgateConfig {
    /// Creates the configuration of fluxgate electronics on `port` with the default profile
    /// and timeout.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: Some(SerialTarget::new(port)),
            tcp: None,
            scpi: None,
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
            probe_samples: default_probe_samples(),
            repeats: default_line_repeats(),
        }
    }
}

impl MarkConfig {
    /// Creates the configuration of a mark detector on `port` with the default profile and
    /// threshold.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: SerialTarget::new(port),
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
            threshold: default_threshold(),
            repeats: default_line_repeats(),
        }
    }
}

impl ScalarConfig {
    /// Creates the configuration of a scalar magnetometer on `port` with the default profile
    /// and timeout.
    pub fn new(port: impl Into<PathBuf>) -> Self {
        Self {
            serial: SerialTarget::new(port),
            profile: toml::Table::new(),
            timeout_ms: default_ascii_timeout_ms(),
        }
    }
}

impl DevicesConfig {
    /// Parses the `[devices]` section handed over from the configuration file and checks it;
    /// every problem of its values is returned at once, each located in the file.
    pub fn from_section(section: &Section<'_, '_>) -> Result<Self, ConfigError> {
        section.parse_and_check(|config: &DevicesConfig, issues| {
            config.resolve_into(issues);
        })
    }

    /// Parses the `[devices]` section of a whole configuration file given as TOML text, the
    /// other sections left to their owners, and checks it.
    pub fn from_toml_section(text: &str) -> Result<Self, ConfigError> {
        let document = Document::parse(text)?;
        let section = document
            .section(SECTION)
            .ok_or_else(|| Issue::new(SECTION, "no [devices] section"))?;
        Self::from_section(&section)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_protocol::regmap::ValueType;

    const SIM_SAMPLE: &str = include_str!("../../config/sim-devices.toml");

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
        e.issues.into_iter().map(|i| i.to_string()).collect()
    }

    #[test]
    fn example_resolves_with_overrides_merged() {
        let r = parse(EXAMPLE).resolve().unwrap();
        assert_eq!(r.buses["rs485"].settings.baud, 38400);
        assert_eq!(
            r.buses["rs485"].settings.parity,
            diflux_protocol::serial::Parity::Even
        );
        assert_eq!(r.motor_elevation.1.target.address, 0x10);
        let flags = r.motor_elevation.1.flags;
        assert_eq!(flags.stall.map(|b| b.bit), Some(9));
        assert_eq!(flags.fault.bit, 2);
        assert_eq!(r.motor_azimuth.1, MotorProfile::default().description());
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

    /// `doc`, a `[devices]` section's content, as it stands in a whole file: every table
    /// header under `devices.`, each line ended.
    fn under_devices(doc: &str) -> String {
        doc.lines()
            .map(|l| match l.trim().strip_prefix('[') {
                Some(rest) => format!("[devices.{rest}\n"),
                None => format!("{l}\n"),
            })
            .collect()
    }

    #[test]
    fn section_of_a_daemon_file() {
        let doc = format!(
            "[daemon]\nschedule = \"0 2 * * *\"\n\n{}",
            under_devices(EXAMPLE)
        );
        let c = DevicesConfig::from_toml_section(&doc).unwrap();
        assert_eq!(c, parse(EXAMPLE));
        let e = DevicesConfig::from_toml_section("[daemon]\n").unwrap_err();
        assert_eq!(e.issues[0].to_string(), "devices: no [devices] section");
        let line_of =
            |text: &str, key: &str| text[..text.find(key).unwrap()].matches('\n').count() + 1;
        let typo = doc.replace(
            "[devices.inclinometer]",
            "[devices.inclinometer]\ntimeout = 1",
        );
        let e = DevicesConfig::from_toml_section(&typo).unwrap_err();
        assert_eq!(e.paths(), ["devices.inclinometer.timeout"]);
        assert_eq!(
            e.issues[0].location.map(|l| l.line),
            Some(line_of(&typo, "timeout = 1"))
        );
        assert!(e.to_string().contains("unknown field `timeout`"), "{e}");
        // The checks of the values are located too, every one of them.
        let bad = doc
            .replace("timeout_ms = 800", "timeout_ms = 0")
            .replace("baud = 38400", "baud = 7");
        let e = DevicesConfig::from_toml_section(&bad).unwrap_err();
        assert_eq!(
            e.paths(),
            [
                "devices.buses.rs485.settings",
                "devices.fluxgate.timeout_ms"
            ]
        );
        assert_eq!(
            e.issues[1].location.map(|l| l.line),
            Some(line_of(&bad, "timeout_ms = 0"))
        );
        assert_eq!(
            e.issues[0].location.map(|l| l.line),
            Some(line_of(&bad, "settings = {"))
        );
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

    #[test]
    fn line_devices_repeat_within_bounds_and_a_stream_never() {
        let r = parse(EXAMPLE);
        assert_eq!((r.inclinometer.repeats, r.fluxgate.repeats), (2, 2));
        let bad = EXAMPLE
            .replace("timeout_ms = 800", "timeout_ms = 800\nrepeats = 11")
            .replace(
                "[inclinometer]\n        serial = { port = \"/dev/ttyS1\" }",
                "[inclinometer]\nserial = { port = \"/dev/ttyS1\" }\nrepeats = 0",
            );
        let e = parse(&bad).resolve().unwrap_err();
        assert_eq!(paths(e), ["devices.fluxgate.repeats: 11 must be in 0..=10"]);
        assert_eq!(parse(&bad).inclinometer.repeats, 0);
        // A streaming device sends no request that could be repeated.
        let stream = EXAMPLE.replace(
            "[scalar]\n        serial = { port = \"/dev/ttyS3\" }",
            "[scalar]\nserial = { port = \"/dev/ttyS3\" }\nrepeats = 1",
        );
        let e = toml::from_str::<DevicesConfig>(&stream).unwrap_err();
        assert!(e.to_string().contains("unknown field `repeats`"), "{e}");
    }

    /// A magnetometer streaming `F=<nT> <ISO date and time> Q=<quality>` with an XOR
    /// checksum: another field order, a `T` between date and time, and a checksum.
    const OTHER_SCALAR: &str = r#"[scalar.profile]
interval_s = 5.0
[scalar.profile.line]
framing = { checksum = "xor_hex", checksum_separator = "*", terminator = "\r\n" }
stream = { reply = '^F=(?P<field>[0-9]+\.[0-9]{3}) (?P<time>\S+) Q=(?P<quality>[0-9]+)$', reply_format = "F={field:.3} {time} Q={quality}" }
[scalar.profile.line.fields]
time = { number = "datetime", format = "%Y-%m-%dT%H:%M:%S.%2f" }
quality = { number = "integer" }
"#;

    #[test]
    fn a_described_scalar_stream_is_checked_with_key_and_line() {
        let with_profile = |profile: &str| {
            let doc = format!("{EXAMPLE}\n{profile}");
            let doc = under_devices(&doc);
            (DevicesConfig::from_toml_section(&doc), doc)
        };
        let (ok, _) = with_profile(OTHER_SCALAR);
        let r = ok.unwrap().resolve().unwrap();
        let p = r.scalar.unwrap();
        assert_eq!(p.interval_s, 5.0);
        let stream = p.stream().unwrap();
        let line = b"F=50012.345 2026-12-12T08:15:30.50 Q=97*";
        let body = &line[..line.len() - 1];
        let xor = body.iter().fold(0u8, |a, b| a ^ b);
        let framed = [line.as_slice(), format!("{xor:02X}\r\n").as_bytes()].concat();
        let s = stream.decode(&framed).unwrap();
        assert_eq!(
            (s.unix_ms, s.field_nt, s.quality),
            (1_797_063_330_500, 50012.345, Some(97))
        );

        let line_of =
            |text: &str, key: &str| text[..text.find(key).unwrap()].matches('\n').count() + 1;
        for (edit, path, at, why) in [
            (
                ("%Y-%m-%dT%H:%M:%S.%2f", "%Y-%m-%dT%H:%M:%S.%2f%Z"),
                "devices.scalar.profile.line.fields.time.format",
                "time = {",
                "unknown directive %Z",
            ),
            (
                ("(?P<field>", "(?P<value>"),
                "devices.scalar.profile.line.stream",
                "stream = {",
                "{field} is not a field",
            ),
            (
                (
                    "number = \"datetime\", format = \"%Y-%m-%dT%H:%M:%S.%2f\"",
                    "number = \"decimal\"",
                ),
                "devices.scalar.profile.line.fields.time.number",
                "time = {",
                "datetime",
            ),
            (
                ("stream = {", "streams = {"),
                "devices.scalar.profile",
                "[devices.scalar.profile]",
                "unknown field `streams`",
            ),
        ] {
            let (e, doc) = with_profile(&OTHER_SCALAR.replace(edit.0, edit.1));
            let e = e.unwrap_err();
            assert!(e.issues[0].to_string().starts_with(path), "{edit:?}: {e}");
            assert!(e.to_string().contains(why), "{edit:?}: {e}");
            assert_eq!(
                e.issues[0].location.map(|l| l.line),
                Some(line_of(&doc, at)),
                "{edit:?}: {e}"
            );
        }
    }

    #[test]
    fn typed_encoder_maps_and_their_layout_are_checked_with_key_and_line() {
        let with_profile = |profile: &str| {
            let doc = EXAMPLE.replace(
                "[encoder_azimuth]\n        rtu = { bus = \"rs485\", unit = 11 }",
                &format!(
                    "[encoder_azimuth]\nrtu = {{ bus = \"rs485\", unit = 11 }}\n\
                     [encoder_azimuth.profile]\n{profile}"
                ),
            );
            let doc = under_devices(&doc);
            (DevicesConfig::from_toml_section(&doc), doc)
        };
        // A map with a hole, no identity and no counts-per-revolution register is fine.
        let (ok, _) = with_profile(
            "position = { table = \"input\", address = 0x10 }\n\
             position_type = \"i32\"\nword_order = \"low_first\"\n\
             status = { table = \"input\", address = 0x18 }\n\
             counts_per_rev_readback = \"none\"\nmodel = \"none\"\nfirmware = \"none\"\n",
        );
        let r = ok.unwrap().resolve().unwrap();
        assert_eq!(r.encoder_azimuth.1.model, None);
        assert_eq!(r.encoder_azimuth.1.position_type, ValueType::I32);

        let line_of =
            |text: &str, key: &str| text[..text.find(key).unwrap()].matches('\n').count() + 1;
        let find = |e: &ConfigError, key: &str| {
            e.issues
                .iter()
                .find(|i| i.path == format!("devices.encoder_azimuth.profile.{key}"))
                .cloned()
                .unwrap_or_else(|| panic!("{key} not in {:#?}", paths(e.clone())))
        };
        // Overlapping registers and a two-register value at 0xFFFF.
        let (bad, doc) = with_profile(
            "status = { table = \"input\", address = 1 }\n\
             counts_per_rev_readback = { table = \"input\", address = 0xFFFF }\n",
        );
        let e = bad.unwrap_err();
        let status = find(&e, "status");
        assert_eq!(
            status.reason,
            "registers 0x0001..=0x0001 overlap position (0x0000..=0x0001)"
        );
        assert_eq!(
            status.location.map(|l| l.line),
            Some(line_of(&doc, "status = {"))
        );
        let past = find(&e, "counts_per_rev_readback");
        assert_eq!(past.reason, "2 registers from 0xffff run past 0xFFFF");
        assert_eq!(
            past.location.map(|l| l.line),
            Some(line_of(&doc, "counts_per_rev_readback = {"))
        );
        // Counts that do not fit the position's type, and a type that cannot carry counts.
        let (bad, doc) = with_profile("position_type = \"u16\"\n");
        let e = bad.unwrap_err();
        assert_eq!(
            find(&e, "counts_per_rev").reason,
            "16777216 counts do not fit the u16 position (at most 65536 values)"
        );
        let (bad, _) = with_profile("position_type = \"f32\"\n");
        let e = bad.unwrap_err();
        let t = find(&e, "position_type");
        assert!(
            t.reason.starts_with("f32 cannot carry encoder counts"),
            "{t}"
        );
        assert_eq!(
            t.location.map(|l| l.line),
            Some(line_of(&doc, "position_type"))
        );
    }
}
