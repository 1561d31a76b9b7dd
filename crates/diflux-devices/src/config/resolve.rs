//! Checking a `[devices]` section and resolving it: profiles merged onto their bases,
//! transports and durations typed, every problem collected with its key path.

use super::*;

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

impl ModbusAt {
    pub(super) fn targets(&self) -> (Option<RtuTarget>, Option<TcpTarget>) {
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
