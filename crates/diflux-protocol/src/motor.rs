//! The motor controller of one axis as a Modbus slave: the default register map, commands,
//! status bits and scaling.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;
use crate::modbus::{RegRef, Request, WordOrder};

/// Register map and scaling of a motor controller (default: the built-in profile of
/// `docs/devices.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorProfile {
    /// Order of the two registers of every 32-bit value.
    pub word_order: WordOrder,
    /// Motor counts per revolution of the axis.
    pub counts_per_rev: u32,
    /// Holding register (two, 32-bit signed) of the target position in counts.
    pub target_position: u16,
    /// Holding register of the speed.
    pub speed: u16,
    /// Holding register of the acceleration.
    pub acceleration: u16,
    /// Holding register of the command.
    pub command: u16,
    /// Register (two, 32-bit signed) of the actual position in counts.
    pub actual_position: RegRef,
    /// Register of the status word.
    pub status: RegRef,
    /// Register of the fault code.
    pub fault_code: RegRef,
    /// Register of the model number.
    pub model: RegRef,
    /// Register of the firmware version.
    pub firmware: RegRef,
    /// Degrees per second per speed LSB.
    pub speed_unit_deg_s: f64,
    /// Degrees per second² per acceleration LSB.
    pub accel_unit_deg_s2: f64,
    /// Command value: move to the target position.
    pub cmd_move_absolute: u16,
    /// Command value: decelerate and stop.
    pub cmd_stop: u16,
    /// Command value: run the homing sequence.
    pub cmd_home: u16,
    /// Command value: clear a fault or stall.
    pub cmd_reset: u16,
    /// Status bits (bit numbers 0..=15).
    pub bits: MotorStatusBits,
}

/// Bit numbers of the motor status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorStatusBits {
    /// Set while the axis moves or settles.
    pub moving: u8,
    /// Set when stopped at the target position.
    pub in_position: u8,
    /// Set on a drive fault (see the fault code register).
    pub fault: u8,
    /// Set when the motor stalled.
    pub stall: u8,
    /// Set once homing has completed.
    pub homed: u8,
}

impl Default for MotorStatusBits {
    fn default() -> Self {
        Self {
            moving: 0,
            in_position: 1,
            fault: 2,
            stall: 3,
            homed: 4,
        }
    }
}

impl Default for MotorProfile {
    fn default() -> Self {
        Self {
            word_order: WordOrder::HighFirst,
            counts_per_rev: 4_608_000,
            target_position: 0x0000,
            speed: 0x0002,
            acceleration: 0x0003,
            command: 0x0004,
            actual_position: RegRef::input(0x0000),
            status: RegRef::input(0x0002),
            fault_code: RegRef::input(0x0003),
            model: RegRef::input(0x0100),
            firmware: RegRef::input(0x0101),
            speed_unit_deg_s: 0.01,
            accel_unit_deg_s2: 0.01,
            cmd_move_absolute: 1,
            cmd_stop: 2,
            cmd_home: 3,
            cmd_reset: 4,
            bits: MotorStatusBits::default(),
        }
    }
}

/// A decoded motor status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MotorStatus {
    /// Moving or settling.
    pub moving: bool,
    /// Stopped at the target.
    pub in_position: bool,
    /// Drive fault.
    pub fault: bool,
    /// Stall.
    pub stall: bool,
    /// Homed.
    pub homed: bool,
}

/// A command written to the command register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorCommand {
    /// Move to the target position.
    MoveAbsolute,
    /// Stop.
    Stop,
    /// Home.
    Home,
    /// Clear fault or stall.
    Reset,
}

/// Fault codes of the fault code register (0 = none).
pub mod fault_code {
    /// No fault.
    pub const NONE: u16 = 0;
    /// The motor stalled (lost steps or blocked axis).
    pub const STALL: u16 = 1;
    /// Drive fault (over-temperature, over-current).
    pub const DRIVE: u16 = 2;
}

impl MotorProfile {
    /// Decodes a status word.
    pub fn decode_status(&self, word: u16) -> MotorStatus {
        let bit = |n: u8| n < 16 && word & (1 << n) != 0;
        MotorStatus {
            moving: bit(self.bits.moving),
            in_position: bit(self.bits.in_position),
            fault: bit(self.bits.fault),
            stall: bit(self.bits.stall),
            homed: bit(self.bits.homed),
        }
    }

    /// Encodes a status word.
    pub fn encode_status(&self, s: &MotorStatus) -> u16 {
        let mut w = 0u16;
        for (on, n) in [
            (s.moving, self.bits.moving),
            (s.in_position, self.bits.in_position),
            (s.fault, self.bits.fault),
            (s.stall, self.bits.stall),
            (s.homed, self.bits.homed),
        ] {
            if on && n < 16 {
                w |= 1 << n;
            }
        }
        w
    }

    /// The register value of a command.
    pub fn command_value(&self, c: MotorCommand) -> u16 {
        match c {
            MotorCommand::MoveAbsolute => self.cmd_move_absolute,
            MotorCommand::Stop => self.cmd_stop,
            MotorCommand::Home => self.cmd_home,
            MotorCommand::Reset => self.cmd_reset,
        }
    }

    /// The command a register value means, if any.
    pub fn decode_command(&self, v: u16) -> Option<MotorCommand> {
        [
            MotorCommand::MoveAbsolute,
            MotorCommand::Stop,
            MotorCommand::Home,
            MotorCommand::Reset,
        ]
        .into_iter()
        .find(|&c| self.command_value(c) == v)
    }

    /// Counts for an axis angle (radians), wrapped into [0, counts_per_rev).
    pub fn angle_to_counts(&self, rad: f64) -> i32 {
        angle_to_counts(rad, self.counts_per_rev) as i32
    }

    /// The axis angle (radians, [0, 2π)) of a position in counts; counts outside
    /// [0, counts_per_rev) are rejected.
    pub fn counts_to_angle(&self, counts: i32) -> Result<f64, ProtocolError> {
        if counts < 0 || counts as u32 >= self.counts_per_rev {
            return Err(ProtocolError::OutOfRange {
                quantity: "motor position (counts)",
                value: f64::from(counts),
                min: 0.0,
                max: f64::from(self.counts_per_rev - 1),
            });
        }
        Ok(f64::from(counts) / f64::from(self.counts_per_rev) * TAU)
    }

    /// The write request that sets the target position.
    pub fn write_target(&self, counts: i32) -> Request {
        Request::WriteMultiple {
            address: self.target_position,
            values: self.word_order.split_i32(counts).to_vec(),
        }
    }

    /// The write request that issues a command.
    pub fn write_command(&self, c: MotorCommand) -> Request {
        Request::WriteSingle {
            address: self.command,
            value: self.command_value(c),
        }
    }

    /// The write request that sets the speed (degrees per second), rejecting unrepresentable
    /// speeds.
    pub fn write_speed(&self, deg_s: f64) -> Result<Request, ProtocolError> {
        Ok(Request::WriteSingle {
            address: self.speed,
            value: scaled_u16("motor speed (deg/s)", deg_s, self.speed_unit_deg_s)?,
        })
    }

    /// The write request that sets the acceleration (degrees per second²).
    pub fn write_acceleration(&self, deg_s2: f64) -> Result<Request, ProtocolError> {
        Ok(Request::WriteSingle {
            address: self.acceleration,
            value: scaled_u16(
                "motor acceleration (deg/s2)",
                deg_s2,
                self.accel_unit_deg_s2,
            )?,
        })
    }

    /// The read request for the actual position (two registers).
    pub fn read_actual_position(&self) -> Request {
        self.actual_position.read(2)
    }

    /// Decodes the two registers of a 32-bit position.
    pub fn decode_position(&self, regs: &[u16]) -> Result<i32, ProtocolError> {
        Ok(self.word_order.join_i32(two(regs, "motor position")?))
    }
}

/// Counts for an angle on a circle of `cpr` counts, rounded and wrapped into [0, cpr).
pub fn angle_to_counts(rad: f64, cpr: u32) -> u32 {
    let c = (rad.rem_euclid(TAU) / TAU * f64::from(cpr)).round() as u64;
    (c % u64::from(cpr)) as u32
}

/// A physical value as a u16 register of `unit` per LSB.
pub(crate) fn scaled_u16(quantity: &'static str, v: f64, unit: f64) -> Result<u16, ProtocolError> {
    let raw = (v / unit).round();
    if !raw.is_finite() || !(1.0..=65535.0).contains(&raw) {
        return Err(ProtocolError::OutOfRange {
            quantity,
            value: v,
            min: unit,
            max: 65535.0 * unit,
        });
    }
    Ok(raw as u16)
}

pub(crate) fn two(regs: &[u16], what: &'static str) -> Result<[u16; 2], ProtocolError> {
    match regs {
        [a, b] => Ok([*a, *b]),
        _ => Err(ProtocolError::Mismatch(format!(
            "{what}: {} registers, expected 2",
            regs.len()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_round_trips_and_uses_default_bits() {
        let p = MotorProfile::default();
        let s = MotorStatus {
            moving: false,
            in_position: true,
            fault: false,
            stall: false,
            homed: true,
        };
        assert_eq!(p.encode_status(&s), 0b1_0010);
        assert_eq!(p.decode_status(0b1_0010), s);
        let all = MotorStatus {
            moving: true,
            in_position: true,
            fault: true,
            stall: true,
            homed: true,
        };
        assert_eq!(p.decode_status(p.encode_status(&all)), all);
        assert!(p.decode_status(0b1100).fault);
        assert!(p.decode_status(0b1100).stall);
    }

    #[test]
    fn commands_round_trip() {
        let p = MotorProfile::default();
        for c in [
            MotorCommand::MoveAbsolute,
            MotorCommand::Stop,
            MotorCommand::Home,
            MotorCommand::Reset,
        ] {
            assert_eq!(p.decode_command(p.command_value(c)), Some(c));
        }
        assert_eq!(p.decode_command(99), None);
        assert_eq!(
            p.write_command(MotorCommand::MoveAbsolute),
            Request::WriteSingle {
                address: 4,
                value: 1
            }
        );
    }

    #[test]
    fn angles_and_counts() {
        let p = MotorProfile::default();
        assert_eq!(p.angle_to_counts(std::f64::consts::PI), 2_304_000);
        assert_eq!(p.angle_to_counts(-TAU / 4.0), 3_456_000);
        assert_eq!(p.angle_to_counts(TAU - 1e-12), 0);
        assert!((p.counts_to_angle(1_152_000).unwrap() - TAU / 4.0).abs() < 1e-15);
        assert!(p.counts_to_angle(-1).is_err());
        assert!(matches!(
            p.counts_to_angle(4_608_000),
            Err(ProtocolError::OutOfRange { .. })
        ));
        // 90° target, high word first: 1_152_000 = 0x0011_9400.
        assert_eq!(
            p.write_target(1_152_000),
            Request::WriteMultiple {
                address: 0,
                values: vec![0x0011, 0x9400]
            }
        );
        assert_eq!(p.decode_position(&[0x0011, 0x9400]).unwrap(), 1_152_000);
        assert!(p.decode_position(&[1]).is_err());
    }

    #[test]
    fn speed_scaling() {
        let p = MotorProfile::default();
        assert_eq!(
            p.write_speed(10.0).unwrap(),
            Request::WriteSingle {
                address: 2,
                value: 1000
            }
        );
        assert_eq!(
            p.write_acceleration(5.0).unwrap(),
            Request::WriteSingle {
                address: 3,
                value: 500
            }
        );
        assert!(p.write_speed(0.0).is_err());
        assert!(p.write_speed(1000.0).is_err());
        assert!(p.write_speed(f64::NAN).is_err());
    }

    #[test]
    fn toml_overrides_one_field_and_rejects_typos() {
        let p: MotorProfile = toml::from_str(
            "target_position = 0x20\nword_order = \"low_first\"\n\
             status = { table = \"holding\", address = 7 }\n[bits]\nstall = 9\n",
        )
        .unwrap();
        assert_eq!(p.target_position, 0x20);
        assert_eq!(p.word_order, WordOrder::LowFirst);
        assert_eq!(p.status, RegRef::holding(7));
        assert_eq!(p.bits.stall, 9);
        assert_eq!(p.bits.fault, 2);
        assert_eq!(p.speed, MotorProfile::default().speed);
        let err = toml::from_str::<MotorProfile>("target_postion = 3\n").unwrap_err();
        assert!(err.to_string().contains("target_postion"), "{err}");
        assert!(
            toml::from_str::<MotorProfile>("status = { table = \"coil\", address = 1 }").is_err()
        );
    }
}
