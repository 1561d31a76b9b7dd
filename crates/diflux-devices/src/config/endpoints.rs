//! A `[devices]` section for devices served at known endpoints (the simulator's).

use super::*;
use diflux_protocol::Endpoints;
use diflux_protocol::station::{ModbusUnits, StationDescription};
use diflux_toml::Issues;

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
                late_reply_quiet_ms: None,
                repeats: crate::transport::modbus::DEFAULT_REPEATS,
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

/// Where a simulator serves a station's devices, for [`DevicesConfig::served_at`].
#[derive(Debug, Clone)]
pub struct ServedAt {
    /// The RS-485 bus, the Modbus TCP server, the line devices' ports.
    pub endpoints: Endpoints,
    /// The SCPI voltmeter's raw socket, when one is served.
    pub scpi: Option<SocketAddr>,
}

impl DevicesConfig {
    /// The same devices, with the same profiles, timeouts and unit ids, reached where
    /// `served` says: every Modbus device (motors, encoders, a Modbus inclinometer) over
    /// `via` (all on one bus, or all through the one TCP server), every line device on its
    /// port, the SCPI voltmeter over TCP when the station reaches it so, and instrument time
    /// running `time_scale` times real time.
    pub fn served_at(&self, served: &ServedAt, time_scale: f64, via: ModbusVia) -> Self {
        let e = &served.endpoints;
        let mut c = self.clone();
        let bus = self.buses.values().next().cloned();
        c.buses = BTreeMap::from([(
            ENDPOINT_BUS.to_string(),
            BusConfig {
                port: e.rs485.clone(),
                ..bus.unwrap_or(BusConfig {
                    port: e.rs485.clone(),
                    settings: RtuBus::default(),
                    backoff: BackoffConfig::default(),
                    drain_ms: default_drain_ms(),
                    late_reply_quiet_ms: None,
                    repeats: default_repeats(),
                })
            },
        )]);
        c.time_scale = time_scale;
        let repoint = |rtu: &mut Option<RtuTarget>, tcp: &mut Option<TcpTarget>| {
            let unit = rtu
                .as_ref()
                .map(|r| r.unit)
                .or(tcp.as_ref().map(|t| t.unit))
                .unwrap_or_default();
            let at = match via {
                ModbusVia::Rtu => ModbusAt::Rtu {
                    bus: ENDPOINT_BUS.into(),
                    unit,
                },
                ModbusVia::Tcp => ModbusAt::Tcp { addr: e.tcp, unit },
            };
            (*rtu, *tcp) = at.targets();
        };
        repoint(&mut c.motor_azimuth.rtu, &mut c.motor_azimuth.tcp);
        repoint(&mut c.motor_elevation.rtu, &mut c.motor_elevation.tcp);
        repoint(&mut c.encoder_azimuth.rtu, &mut c.encoder_azimuth.tcp);
        repoint(&mut c.encoder_elevation.rtu, &mut c.encoder_elevation.tcp);
        let i = &mut c.inclinometer;
        match &mut i.serial {
            Some(serial) => serial.port = e.inclinometer.clone(),
            None => repoint(&mut i.rtu, &mut i.tcp),
        }
        let f = &mut c.fluxgate;
        match (&mut f.tcp, served.scpi) {
            (Some(tcp), Some(addr)) if f.scpi.is_some() => tcp.address = addr.to_string(),
            _ => {
                let backoff = f.tcp.as_ref().map(|t| t.backoff);
                let serial = f
                    .serial
                    .get_or_insert_with(|| SerialTarget::new(&e.fluxgate));
                serial.port = e.fluxgate.clone();
                if let Some(b) = backoff {
                    serial.backoff = b;
                }
                f.tcp = None;
            }
        }
        if let Some(m) = &mut c.mark_detector {
            m.serial.port = e.mark.clone();
        }
        if let Some(s) = &mut c.scalar {
            s.serial.port = e.scalar.clone();
        }
        c
    }
}

impl DevicesConfig {
    /// Reads a section from the table [`DevicesConfig::for_simulator`] wrote it as.
    pub fn from_table(table: toml::Table) -> Result<Self, ConfigError> {
        toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| Issue::new(SECTION, e.message().trim()).into())
    }

    /// The section resolved into one description of every device, for a simulator to serve,
    /// and the section as a table, from which [`DevicesConfig::from_table`] gives it back
    /// for the drivers that connect to that simulator.
    pub fn for_simulator(&self) -> Result<(StationDescription, toml::Table), ConfigError> {
        let description = self.resolve()?.station_description()?;
        let table = toml::Table::try_from(self)
            .map_err(|e| Issue::new(SECTION, format!("cannot be written out: {e}")))?;
        Ok((description, table))
    }
}

impl Resolved {
    /// Every device as one description, for a simulator to serve; the Modbus devices must
    /// have unit ids that differ, since a simulator serves them all on one bus.
    pub fn station_description(&self) -> Result<StationDescription, ConfigError> {
        let units = ModbusUnits {
            motor_azimuth: self.motor_azimuth.0.unit(),
            motor_elevation: self.motor_elevation.0.unit(),
            encoder_azimuth: self.encoder_azimuth.0.unit(),
            encoder_elevation: self.encoder_elevation.0.unit(),
            inclinometer: self.inclinometer_modbus.as_ref().map(ModbusAt::unit),
        };
        let named = units.named();
        let mut issues = Issues::under(SECTION);
        for (i, (device, unit)) in named.iter().enumerate() {
            if let Some((other, _)) = named[..i].iter().find(|(_, u)| u == unit) {
                issues.push(
                    *device,
                    format!(
                        "unit {unit} is also devices.{other}'s: a simulator serves every Modbus \
                         device on one bus, so their unit ids must differ"
                    ),
                );
            }
        }
        issues.into_result()?;
        let rtu_bus = [
            &self.motor_azimuth.0,
            &self.motor_elevation.0,
            &self.encoder_azimuth.0,
            &self.encoder_elevation.0,
        ]
        .into_iter()
        .find_map(|at| match at {
            ModbusAt::Rtu { bus, .. } => self.buses.get(bus).map(|b| b.settings),
            ModbusAt::Tcp { .. } => None,
        })
        .unwrap_or_default();
        Ok(StationDescription {
            rtu_bus,
            motors: [self.motor_azimuth.1.clone(), self.motor_elevation.1.clone()],
            encoders: [
                self.encoder_azimuth.1.clone(),
                self.encoder_elevation.1.clone(),
            ],
            inclinometer: self.inclinometer.clone(),
            fluxgate: self.fluxgate.clone(),
            voltmeter: self.fluxgate_at.voltmeter.clone(),
            mark: self.mark_detector.clone().unwrap_or_default(),
            scalar: self.scalar.clone().unwrap_or_default(),
            units,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INDUSTRIAL: &str = include_str!("../../../../config/simulated-industrial.toml");

    fn industrial() -> DevicesConfig {
        DevicesConfig::from_toml_section(INDUSTRIAL).unwrap()
    }

    #[test]
    fn the_industrial_station_resolves_into_one_description() {
        let c = industrial();
        let (d, table) = c.for_simulator().unwrap();
        assert_eq!(
            d.motors[0],
            diflux_protocol::drive::DriveDescription::cia402()
        );
        assert_eq!(d.units.inclinometer, Some(21));
        assert!(d.inclinometer.registers.is_some());
        let e = &d.encoders[1];
        assert_eq!((e.position.address, e.status.address), (0x10, 0x18));
        assert!(e.valid_active_low && e.counts_per_rev_readback.is_none());
        let v = d.voltmeter.as_ref().expect("a SCPI voltmeter");
        assert_eq!(d.fluxgate.sample_rate_hz, v.sample_rate_hz());
        assert_eq!(DevicesConfig::from_table(table).unwrap(), c);
    }

    #[test]
    fn served_at_points_every_device_at_the_simulator_and_keeps_the_rest() {
        let c = industrial();
        let served = ServedAt {
            endpoints: Endpoints {
                rs485: "/tmp/sim/rs485".into(),
                tcp: "127.0.0.1:40001".parse().unwrap(),
                inclinometer: "/tmp/sim/inclinometer".into(),
                fluxgate: "/tmp/sim/fluxgate".into(),
                mark: "/tmp/sim/mark".into(),
                scalar: "/tmp/sim/scalar".into(),
                units: [1, 2, 11, 12],
            },
            scpi: Some("127.0.0.1:40002".parse().unwrap()),
        };
        let tcp = c
            .served_at(&served, 20.0, ModbusVia::Tcp)
            .resolve()
            .unwrap();
        assert_eq!(tcp.time_scale, 20.0);
        for (at, unit) in [
            (&tcp.motor_azimuth.0, 1),
            (&tcp.encoder_elevation.0, 12),
            (tcp.inclinometer_modbus.as_ref().unwrap(), 21),
        ] {
            assert_eq!(
                *at,
                ModbusAt::Tcp {
                    addr: served.endpoints.tcp,
                    unit
                }
            );
        }
        assert_eq!(
            tcp.fluxgate_at.link,
            LineAt::Tcp {
                addr: served.scpi.unwrap(),
                backoff: BackoffConfig::default()
            }
        );
        assert_eq!(tcp.motor_azimuth.1, c.resolve().unwrap().motor_azimuth.1);
        let rtu = c
            .served_at(&served, 20.0, ModbusVia::Rtu)
            .resolve()
            .unwrap();
        assert_eq!(rtu.buses[ENDPOINT_BUS].port, served.endpoints.rs485);
        assert_eq!(
            rtu.inclinometer_modbus,
            Some(ModbusAt::Rtu {
                bus: ENDPOINT_BUS.into(),
                unit: 21
            })
        );
        assert_eq!(
            rtu.mark_detector,
            c.resolve().unwrap().mark_detector,
            "profiles unchanged"
        );
    }

    #[test]
    fn a_simulator_needs_distinct_unit_ids() {
        // Two buses may reuse a unit id; one simulated bus cannot.
        let text = INDUSTRIAL
            .replace(
                "[devices.buses.rs485]",
                "[devices.buses.second]\nport = \"/tmp/second\"\n\n[devices.buses.rs485]",
            )
            .replace(
                "rtu = { bus = \"rs485\", unit = 21 }",
                "rtu = { bus = \"second\", unit = 1 }",
            );
        let c = DevicesConfig::from_toml_section(&text).unwrap();
        let e = c.for_simulator().unwrap_err();
        assert_eq!(e.paths(), ["devices.inclinometer"]);
        assert!(
            e.issues[0]
                .reason
                .starts_with("unit 1 is also devices.motor_azimuth's"),
            "{e}"
        );
    }

    #[test]
    fn a_modbus_inclinometer_map_is_checked_by_key() {
        let problems = |edit: (&str, &str)| -> Vec<String> {
            let text = INDUSTRIAL.replace(edit.0, edit.1);
            DevicesConfig::from_toml_section(&text)
                .unwrap_err()
                .issues
                .iter()
                .map(|i| format!("{}: {}", i.path, i.reason))
                .collect()
        };
        let key = "devices.inclinometer.profile.registers";
        let p = problems((
            "y = { table = \"input\", address = 0x0002",
            "y = { table = \"input\", address = 0x0001",
        ));
        assert_eq!(
            p,
            [format!(
                "{key}.y: registers 0x0001..=0x0002 overlap x (0x0000..=0x0001)"
            )]
        );
        let p = problems((
            "y_out_of_range = { bit = 1 }",
            "y_out_of_range = { bit = 0 }",
        ));
        assert_eq!(
            p,
            [format!(
                "{key}.y_out_of_range: bit 0 is also used by x_out_of_range"
            )]
        );
        let p = problems(("status = { table = \"input\", address = 0x0006 }\n", ""));
        assert_eq!(
            p,
            [format!(
                "{key}.x_out_of_range: a status flag needs a `status` register"
            )]
        );
        let start = INDUSTRIAL
            .find("[devices.inclinometer.profile.registers]")
            .unwrap();
        let end = INDUSTRIAL[start..].find("\n\n").unwrap() + start;
        let p = problems((&INDUSTRIAL[start..end], ""));
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(
            p[0].starts_with(&format!("{key}: a Modbus inclinometer needs")),
            "{p:?}"
        );
    }
}
