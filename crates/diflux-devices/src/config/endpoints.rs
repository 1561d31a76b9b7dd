//! A `[devices]` section for devices served at known endpoints (the simulator's).

use super::*;
use diflux_protocol::Endpoints;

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
