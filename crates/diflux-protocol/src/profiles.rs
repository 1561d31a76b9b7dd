//! All device profiles of a station in one overridable struct.

use serde::{Deserialize, Serialize};

use crate::encoder::EncoderProfile;
use crate::fluxgate::FluxgateProfile;
use crate::inclinometer::InclinometerProfile;
use crate::mark::MarkProfile;
use crate::motor::MotorProfile;
use crate::scalar::ScalarProfile;
use crate::serial::SerialSettings;

/// Default unit ID of the azimuth (vertical-axis) motor controller on the RS-485 bus.
pub const UNIT_MOTOR_AZIMUTH: u8 = 1;
/// Default unit ID of the elevation (horizontal-axis) motor controller.
pub const UNIT_MOTOR_ELEVATION: u8 = 2;
/// Default unit ID of the azimuth (vertical-axis, φ) encoder.
pub const UNIT_ENCODER_AZIMUTH: u8 = 11;
/// Default unit ID of the elevation (horizontal-axis, β) encoder.
pub const UNIT_ENCODER_ELEVATION: u8 = 12;

/// The protocol profiles of every device kind; each field defaults to the built-in profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct DeviceProfiles {
    /// Serial settings of the Modbus RTU (RS-485) bus.
    pub rtu_bus: RtuBus,
    /// Motor controllers (both axes).
    pub motor: MotorProfile,
    /// Absolute encoders (both axes).
    pub encoder: EncoderProfile,
    /// Inclinometer.
    pub inclinometer: InclinometerProfile,
    /// Fluxgate electronics.
    pub fluxgate: FluxgateProfile,
    /// Laser mark detector.
    pub mark: MarkProfile,
    /// Scalar magnetometer.
    pub scalar: ScalarProfile,
}

/// Serial settings of the RS-485 bus (defaults to 19200 8E1, the Modbus serial default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RtuBus {
    /// Baud rate.
    pub baud: u32,
    /// Data bits.
    pub data_bits: u8,
    /// Parity.
    pub parity: crate::serial::Parity,
    /// Stop bits.
    pub stop_bits: u8,
}

impl RtuBus {
    /// As serial line settings.
    pub fn settings(&self) -> SerialSettings {
        SerialSettings {
            baud: self.baud,
            data_bits: self.data_bits,
            parity: self.parity,
            stop_bits: self.stop_bits,
        }
    }
}

impl Default for RtuBus {
    fn default() -> Self {
        let s = SerialSettings::modbus_rtu();
        Self {
            baud: s.baud,
            data_bits: s.data_bits,
            parity: s.parity,
            stop_bits: s.stop_bits,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_toml_keeps_defaults_and_typos_fail() {
        let p: DeviceProfiles = toml::from_str(
            "[motor]\ntarget_position = 16\n[encoder]\ncounts_per_rev = 1048576\n[rtu_bus]\nbaud = 38400\n",
        )
        .unwrap();
        assert_eq!(p.motor.target_position, 16);
        assert_eq!(p.encoder.counts_per_rev, 1 << 20);
        assert_eq!(p.rtu_bus.baud, 38400);
        assert_eq!(p.rtu_bus.parity, crate::serial::Parity::Even);
        assert_eq!(p.fluxgate, FluxgateProfile::default());
        let e = toml::from_str::<DeviceProfiles>("[motors]\n").unwrap_err();
        assert!(e.to_string().contains("motors"), "{e}");
        let e = toml::from_str::<DeviceProfiles>("[fluxgate]\nrange = 5\n").unwrap_err();
        assert!(e.to_string().contains("range"), "{e}");
        assert_eq!(
            toml::from_str::<DeviceProfiles>("").unwrap(),
            DeviceProfiles::default()
        );
    }
}
