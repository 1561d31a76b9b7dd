//! A motor drive described as data: its typed registers, its status flags, and each command
//! (move, stop, reset) as a sequence of register writes and waits for a status flag. The
//! built-in controller of `docs/devices.md` ([`MotorProfile`]) is one instance
//! ([`MotorProfile::description`]); a CiA 402 profile-position drive is another
//! ([`DriveDescription::cia402`]).

use serde::{Deserialize, Serialize};

use crate::modbus::{RegRef, Request};
use crate::motor::MotorProfile;
use crate::regmap::{Quantity, StatusBit, ValueType};

/// One step of a command sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "step", rename_all = "snake_case", deny_unknown_fields)]
pub enum Step {
    /// Write a constant to a holding register.
    Write {
        /// The holding register's address.
        register: u16,
        /// The value.
        value: u16,
    },
    /// Write the move's target (counts) to the target quantity.
    Target,
    /// Write the configured speed to the speed quantity.
    Speed,
    /// Write the configured acceleration to the acceleration quantity.
    Acceleration,
    /// Poll the status word until the flag reads `set`, within `timeout_ms` of wall clock.
    Wait {
        /// The status bit.
        bit: u8,
        /// The level to wait for (after the bit's polarity).
        #[serde(default = "yes")]
        set: bool,
        /// Longest wait, ms.
        #[serde(default = "default_wait_ms")]
        timeout_ms: u64,
    },
}

fn yes() -> bool {
    true
}

fn default_wait_ms() -> u64 {
    1000
}

/// The status flags of a drive, each a bit of its status word with a polarity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveFlags {
    /// Set while the axis moves; when absent, "not in position and no fault" stands for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moving: Option<StatusBit>,
    /// Set when stopped at the target (CiA 402: target reached).
    pub in_position: StatusBit,
    /// Set on a drive fault.
    pub fault: StatusBit,
    /// Set when the motor stalled or lost its position (CiA 402: following error).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stall: Option<StatusBit>,
    /// Set once homing has completed; when absent the drive's position is absolute.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub homed: Option<StatusBit>,
}

/// The decoded flags of one status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriveStatus {
    /// Moving or settling.
    pub moving: bool,
    /// Stopped at the target.
    pub in_position: bool,
    /// Drive fault.
    pub fault: bool,
    /// Stall or following error.
    pub stall: bool,
    /// Homed (or absolute).
    pub homed: bool,
}

impl DriveFlags {
    /// Decodes a status word.
    pub fn decode(&self, word: u16) -> DriveStatus {
        let in_position = self.in_position.get(word);
        let fault = self.fault.get(word);
        DriveStatus {
            moving: self.moving.map_or(!in_position && !fault, |b| b.get(word)),
            in_position,
            fault,
            stall: self.stall.is_some_and(|b| b.get(word)),
            homed: self.homed.is_none_or(|b| b.get(word)),
        }
    }
}

/// A motor drive: registers, flags and command sequences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveDescription {
    /// Counts per revolution of the axis.
    pub counts_per_rev: u32,
    /// The target position (counts), a holding quantity.
    pub target: Quantity,
    /// The actual position (counts).
    pub actual_position: Quantity,
    /// The speed; its scale is degrees per second per raw unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<Quantity>,
    /// The acceleration; its scale is degrees per second² per raw unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration: Option<Quantity>,
    /// The status word.
    pub status: RegRef,
    /// The fault code, or `"none"`.
    #[serde(with = "crate::regmap::optional_register")]
    pub fault_code: Option<RegRef>,
    /// The model number, or `"none"`.
    #[serde(with = "crate::regmap::optional_register")]
    pub model: Option<RegRef>,
    /// The firmware version, or `"none"`.
    #[serde(with = "crate::regmap::optional_register")]
    pub firmware: Option<RegRef>,
    /// The status flags.
    pub flags: DriveFlags,
    /// The steps that make the drive ready to move, run before the first move and before
    /// the first move after a reset.
    #[serde(default)]
    pub enable: Vec<Step>,
    /// The steps of a move to the target.
    pub move_to: Vec<Step>,
    /// The steps that stop the axis.
    pub stop: Vec<Step>,
    /// The steps that clear a fault and make the drive ready to move again.
    pub reset: Vec<Step>,
}

/// CiA 402 controlword values (object 0x6040).
pub mod controlword {
    /// Shutdown: to "ready to switch on".
    pub const SHUTDOWN: u16 = 0x0006;
    /// Switch on: to "switched on".
    pub const SWITCH_ON: u16 = 0x0007;
    /// Enable operation: to "operation enabled".
    pub const ENABLE_OPERATION: u16 = 0x000F;
    /// Enable operation with bit 4 set: a new set-point (profile position mode).
    pub const NEW_SET_POINT: u16 = 0x001F;
    /// Enable operation with bit 8 set: halt (decelerate and stop).
    pub const HALT: u16 = 0x010F;
    /// Bit 7 set: fault reset (acts on its rising edge).
    pub const FAULT_RESET: u16 = 0x0080;
    /// Quick stop: bit 1 (enable voltage) set, bit 2 (quick stop) clear. From "operation
    /// enabled" the drive decelerates in "quick stop active"; from "ready to switch on" and
    /// "switched on" it goes to "switch on disabled".
    pub const QUICK_STOP: u16 = 0x0002;
}

/// CiA 402 statusword states (object 0x6041): each state is its value under its mask.
pub mod statusword {
    /// The bits that tell the states apart, except "not ready to switch on" and
    /// "switch on disabled" (bits 0, 1, 2, 3, 5, 6).
    pub const MASK: u16 = 0x006F;
    /// The bits of "not ready to switch on" and "switch on disabled" (bits 0, 1, 2, 3, 6).
    pub const DISABLED_MASK: u16 = 0x004F;
    /// Switch on disabled (`x1xx 0000` under [`DISABLED_MASK`]).
    pub const SWITCH_ON_DISABLED: u16 = 0x0040;
    /// Ready to switch on (`x01x 0001`).
    pub const READY_TO_SWITCH_ON: u16 = 0x0021;
    /// Switched on (`x01x 0011`).
    pub const SWITCHED_ON: u16 = 0x0023;
    /// Operation enabled (`x01x 0111`).
    pub const OPERATION_ENABLED: u16 = 0x0027;
    /// Quick stop active (`x00x 0111`: bit 5, "quick stop", is low while it is active).
    pub const QUICK_STOP_ACTIVE: u16 = 0x0007;
    /// Fault (`x0xx 1000` under [`DISABLED_MASK`]).
    pub const FAULT: u16 = 0x0008;
    /// Bit 10, target reached: in profile position mode the target is reached, or with
    /// halt (controlword bit 8) the axis is still; also set once a quick stop that stays in
    /// "quick stop active" has stopped the axis.
    pub const TARGET_REACHED: u16 = 1 << 10;
    /// Bit 12 in profile position mode: set-point acknowledge.
    pub const SET_POINT_ACKNOWLEDGE: u16 = 1 << 12;
}

/// The Modbus holding registers of the CiA 402 base profile: a common mapping that puts the
/// standard's objects at consecutive registers (a drive's own numbers override them).
pub mod cia402_registers {
    /// 0x6040 controlword.
    pub const CONTROLWORD: u16 = 0x6040;
    /// 0x6041 statusword.
    pub const STATUSWORD: u16 = 0x6041;
    /// 0x603F error code.
    pub const ERROR_CODE: u16 = 0x603F;
    /// 0x605A quick stop option code (i16: 1 or 2 stop on the slow-down or quick-stop ramp
    /// and go to "switch on disabled", 5 or 6 stop and stay in "quick stop active").
    pub const QUICK_STOP_OPTION_CODE: u16 = 0x605A;
    /// 0x6060 modes of operation (1 = profile position).
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    /// 0x6064 position actual value (i32, two registers).
    pub const POSITION_ACTUAL: u16 = 0x6064;
    /// 0x607A target position (i32, two registers).
    pub const TARGET_POSITION: u16 = 0x607A;
    /// 0x6081 profile velocity (u32, two registers).
    pub const PROFILE_VELOCITY: u16 = 0x6081;
    /// 0x6083 profile acceleration (u32, two registers).
    pub const PROFILE_ACCELERATION: u16 = 0x6083;
}

impl DriveDescription {
    /// The CiA 402 profile-position base profile: objects at their index numbers as holding
    /// registers, positions i32 high word first, 4 608 000 counts per revolution, speeds in
    /// counts per second. A move enables the drive through its state machine, sets profile
    /// position mode, writes the target, toggles new set-point and waits for its
    /// acknowledgement; the axis then runs until target reached. Reset clears a fault by the
    /// rising edge of controlword bit 7 and enables the drive again.
    pub fn cia402() -> Self {
        use cia402_registers as r;
        use controlword as cw;
        let counts_per_rev = 4_608_000u32;
        let deg_per_count = 360.0 / f64::from(counts_per_rev);
        let write = |register, value| Step::Write { register, value };
        let wait = |bit, set| Step::Wait {
            bit,
            set,
            timeout_ms: default_wait_ms(),
        };
        let enable = vec![
            write(r::CONTROLWORD, cw::SHUTDOWN),
            write(r::CONTROLWORD, cw::SWITCH_ON),
            write(r::CONTROLWORD, cw::ENABLE_OPERATION),
            // Statusword bit 2: operation enabled.
            wait(2, true),
        ];
        let move_to = vec![
            write(r::MODES_OF_OPERATION, 1),
            Step::Speed,
            Step::Acceleration,
            Step::Target,
            write(r::CONTROLWORD, cw::NEW_SET_POINT),
            // Statusword bit 12: set-point acknowledge.
            wait(12, true),
            write(r::CONTROLWORD, cw::ENABLE_OPERATION),
        ];
        let reset = vec![
            write(r::CONTROLWORD, 0),
            write(r::CONTROLWORD, cw::FAULT_RESET),
            // Statusword bit 3: fault, cleared.
            wait(3, false),
        ];
        let speed = |address| Quantity {
            scale: deg_per_count,
            ..Quantity::new(RegRef::holding(address), ValueType::U32)
        };
        Self {
            counts_per_rev,
            target: Quantity::new(RegRef::holding(r::TARGET_POSITION), ValueType::I32),
            actual_position: Quantity::new(RegRef::holding(r::POSITION_ACTUAL), ValueType::I32),
            speed: Some(speed(r::PROFILE_VELOCITY)),
            acceleration: Some(speed(r::PROFILE_ACCELERATION)),
            status: RegRef::holding(r::STATUSWORD),
            fault_code: Some(RegRef::holding(r::ERROR_CODE)),
            model: None,
            firmware: None,
            flags: DriveFlags {
                moving: None,
                in_position: StatusBit::high(10),
                fault: StatusBit::high(3),
                stall: Some(StatusBit::high(13)),
                homed: None,
            },
            enable,
            move_to,
            stop: vec![write(r::CONTROLWORD, cw::HALT)],
            reset,
        }
    }

    /// The request that writes `value` (physical units) to a quantity: one register with
    /// 0x06, more with 0x10.
    pub fn write_request(quantity: &Quantity, value: f64) -> Result<Request, crate::ProtocolError> {
        let values = quantity.encode(value)?;
        Ok(match values.as_slice() {
            [one] => Request::WriteSingle {
                address: quantity.address,
                value: *one,
            },
            _ => Request::WriteMultiple {
                address: quantity.address,
                values,
            },
        })
    }
}

impl MotorProfile {
    /// The built-in controller as a drive description: the same registers, and a move that
    /// writes speed, acceleration, target and then the move command (the bytes of
    /// `docs/devices.md`).
    pub fn description(&self) -> DriveDescription {
        let counts = |at: RegRef| Quantity {
            word_order: self.word_order,
            ..Quantity::new(at, ValueType::I32)
        };
        let scaled = |address, scale| Quantity {
            scale,
            ..Quantity::new(RegRef::holding(address), ValueType::U16)
        };
        let command = |value| Step::Write {
            register: self.command,
            value,
        };
        let bit = |n| StatusBit::high(n);
        DriveDescription {
            counts_per_rev: self.counts_per_rev,
            target: counts(RegRef::holding(self.target_position)),
            actual_position: counts(self.actual_position),
            speed: Some(scaled(self.speed, self.speed_unit_deg_s)),
            acceleration: Some(scaled(self.acceleration, self.accel_unit_deg_s2)),
            status: self.status,
            fault_code: Some(self.fault_code),
            model: Some(self.model),
            firmware: Some(self.firmware),
            flags: DriveFlags {
                moving: Some(bit(self.bits.moving)),
                in_position: bit(self.bits.in_position),
                fault: bit(self.bits.fault),
                stall: Some(bit(self.bits.stall)),
                homed: Some(bit(self.bits.homed)),
            },
            enable: Vec::new(),
            move_to: vec![
                Step::Speed,
                Step::Acceleration,
                Step::Target,
                command(self.cmd_move_absolute),
            ],
            stop: vec![command(self.cmd_stop)],
            reset: vec![command(self.cmd_reset)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_controller_moves_with_the_documented_bytes() {
        let p = MotorProfile::default();
        let d = p.description();
        assert_eq!(
            DriveDescription::write_request(&d.target, 1_152_000.0).unwrap(),
            p.write_target(1_152_000)
        );
        assert_eq!(
            DriveDescription::write_request(d.speed.as_ref().unwrap(), 10.0).unwrap(),
            p.write_speed(10.0).unwrap()
        );
        assert_eq!(
            DriveDescription::write_request(d.acceleration.as_ref().unwrap(), 5.0).unwrap(),
            p.write_acceleration(5.0).unwrap()
        );
        assert_eq!(
            d.move_to.last(),
            Some(&Step::Write {
                register: 4,
                value: 1
            })
        );
        let s = d.flags.decode(0b1_0010);
        assert!(s.in_position && s.homed && !s.moving && !s.fault);
    }

    #[test]
    fn cia402_flags_and_sequences() {
        let d = DriveDescription::cia402();
        // Operation enabled (0x0027) and target reached (bit 10).
        let s = d.flags.decode(0x0427);
        assert!(s.in_position && !s.moving && !s.fault && s.homed);
        // Operation enabled, moving.
        assert!(d.flags.decode(0x0027).moving);
        // Fault (0x0008) is not moving.
        let f = d.flags.decode(0x0008);
        assert!(f.fault && !f.moving);
        assert_eq!(
            d.enable.first(),
            Some(&Step::Write {
                register: 0x6040,
                value: 0x0006
            })
        );
        assert!(d.reset.contains(&Step::Write {
            register: 0x6040,
            value: 0x0080
        }));
        // 10 deg/s at 4 608 000 counts per revolution: 128 000 counts/s, two registers.
        assert_eq!(
            DriveDescription::write_request(d.speed.as_ref().unwrap(), 10.0).unwrap(),
            Request::WriteMultiple {
                address: 0x6081,
                values: vec![0x0001, 0xF400]
            }
        );
    }

    #[test]
    fn a_description_round_trips_through_toml_and_names_bad_steps() {
        let d = DriveDescription::cia402();
        let text = toml::to_string(&d).unwrap();
        assert_eq!(toml::from_str::<DriveDescription>(&text).unwrap(), d);
        let e = toml::from_str::<Step>("step = \"jump\"\n").unwrap_err();
        assert!(e.to_string().contains("jump"), "{e}");
        let s: Step = toml::from_str("step = \"wait\"\nbit = 12\n").unwrap();
        assert_eq!(
            s,
            Step::Wait {
                bit: 12,
                set: true,
                timeout_ms: 1000
            }
        );
    }
}
