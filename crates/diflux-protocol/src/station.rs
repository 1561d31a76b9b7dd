//! Every device of a station as one resolved description: what the drivers speak and what the
//! simulator serves, so that a simulated station presents its devices exactly as the station's
//! configuration describes them.

use crate::drive::DriveDescription;
use crate::encoder::EncoderProfile;
use crate::fluxgate::FluxgateProfile;
use crate::inclinometer::InclinometerProfile;
use crate::mark::MarkProfile;
use crate::profiles::{
    DeviceProfiles, RtuBus, UNIT_ENCODER_AZIMUTH, UNIT_ENCODER_ELEVATION, UNIT_MOTOR_AZIMUTH,
    UNIT_MOTOR_ELEVATION,
};
use crate::scalar::ScalarProfile;
use crate::scpi::ScpiVoltmeter;

/// The Modbus unit ids of a station's devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModbusUnits {
    /// The azimuth motor.
    pub motor_azimuth: u8,
    /// The elevation motor.
    pub motor_elevation: u8,
    /// The azimuth encoder.
    pub encoder_azimuth: u8,
    /// The elevation encoder.
    pub encoder_elevation: u8,
    /// The inclinometer, when it is a Modbus device.
    pub inclinometer: Option<u8>,
}

impl Default for ModbusUnits {
    fn default() -> Self {
        Self {
            motor_azimuth: UNIT_MOTOR_AZIMUTH,
            motor_elevation: UNIT_MOTOR_ELEVATION,
            encoder_azimuth: UNIT_ENCODER_AZIMUTH,
            encoder_elevation: UNIT_ENCODER_ELEVATION,
            inclinometer: None,
        }
    }
}

impl ModbusUnits {
    /// Returns every unit id with the name of its device, in configuration order.
    pub fn named(&self) -> Vec<(&'static str, u8)> {
        let mut out = vec![
            ("motor_azimuth", self.motor_azimuth),
            ("motor_elevation", self.motor_elevation),
            ("encoder_azimuth", self.encoder_azimuth),
            ("encoder_elevation", self.encoder_elevation),
        ];
        out.extend(self.inclinometer.map(|u| ("inclinometer", u)));
        out
    }
}

/// Every device of a station, resolved: the drive and encoder of each axis (azimuth first),
/// the inclinometer (a line device, or a Modbus one when its profile has `registers`), the
/// fluxgate electronics (read through a SCPI voltmeter when there is one), the mark detector,
/// the scalar magnetometer, the RS-485 bus settings and the Modbus unit ids.
#[derive(Debug, Clone, PartialEq)]
pub struct StationDescription {
    /// The serial settings of the RS-485 bus.
    pub rtu_bus: RtuBus,
    /// The motor drives: azimuth, elevation.
    pub motors: [DriveDescription; 2],
    /// The circle encoders: azimuth, elevation.
    pub encoders: [EncoderProfile; 2],
    /// The inclinometer.
    pub inclinometer: InclinometerProfile,
    /// The fluxgate electronics (for a voltmeter, the sampling it gives).
    pub fluxgate: FluxgateProfile,
    /// The SCPI voltmeter that reads the fluxgate's analog output, if there is one.
    pub voltmeter: Option<ScpiVoltmeter>,
    /// The laser mark detector.
    pub mark: MarkProfile,
    /// The scalar magnetometer.
    pub scalar: ScalarProfile,
    /// The Modbus unit ids.
    pub units: ModbusUnits,
}

impl StationDescription {
    /// Describes the station of a set of profiles: the same drive and encoder on both axes,
    /// the line devices of the profiles, no voltmeter.
    pub fn from_profiles(p: &DeviceProfiles, units: ModbusUnits) -> Self {
        let drive = p.motor.description();
        Self {
            rtu_bus: p.rtu_bus,
            motors: [drive.clone(), drive],
            encoders: [p.encoder.clone(), p.encoder.clone()],
            inclinometer: p.inclinometer.clone(),
            fluxgate: p.fluxgate.clone(),
            voltmeter: None,
            mark: p.mark.clone(),
            scalar: p.scalar.clone(),
            units,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_profiles_describe_the_built_in_station() {
        let d =
            StationDescription::from_profiles(&DeviceProfiles::default(), ModbusUnits::default());
        assert_eq!(
            d.motors[1],
            crate::motor::MotorProfile::default().description()
        );
        assert_eq!(d.encoders[0], EncoderProfile::default());
        assert_eq!(
            d.units.named(),
            [
                ("motor_azimuth", 1),
                ("motor_elevation", 2),
                ("encoder_azimuth", 11),
                ("encoder_elevation", 12)
            ]
        );
        assert!(d.voltmeter.is_none() && d.inclinometer.registers.is_none());
    }
}
