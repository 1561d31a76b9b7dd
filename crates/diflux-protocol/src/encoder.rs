//! The absolute circle encoder of one axis as a Modbus slave: register map, status bits and
//! scaling.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;
use crate::modbus::{RegRef, Request, WordOrder};
use crate::motor::two;
use crate::regmap::{ByteOrder, Direction, Quantity, StatusBit, StatusField, ValueType};

/// Register map and scaling of an absolute encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderProfile {
    /// Order of the two registers of every 32-bit value.
    pub word_order: WordOrder,
    /// Counts per revolution (2^24 by default: 0.077″ per count).
    pub counts_per_rev: u32,
    /// First register of the position in counts, [0, counts_per_rev).
    pub position: RegRef,
    /// How the position registers are read (u16, u32, i32, BCD or Gray code).
    pub position_type: ValueType,
    /// Order of the bytes within each position register.
    pub byte_order: ByteOrder,
    /// Whether the count runs with the angle or against it.
    pub direction: Direction,
    /// Register of the status word.
    pub status: RegRef,
    /// Register (two, 32-bit unsigned) where the device reports its counts per revolution,
    /// or `"none"`: then `counts_per_rev` stands for it and is not checked.
    #[serde(with = "crate::regmap::optional_register")]
    pub counts_per_rev_readback: Option<RegRef>,
    /// Register of the model number, or `"none"`.
    #[serde(with = "crate::regmap::optional_register")]
    pub model: Option<RegRef>,
    /// Register of the firmware version, or `"none"`.
    #[serde(with = "crate::regmap::optional_register")]
    pub firmware: Option<RegRef>,
    /// Status bit (0..=15) set while the position is valid.
    pub bit_valid: u8,
    /// Status bit set on a read-head or signal error.
    pub bit_error: u8,
    /// The position is valid while `bit_valid` is clear (an inverted "not valid" bit).
    pub valid_active_low: bool,
    /// The error is flagged while `bit_error` is clear (an inverted "signal ok" bit).
    pub error_active_low: bool,
    /// A multi-bit state field of the status word; when given, it alone tells whether the
    /// position is valid (`bit_valid` and `bit_error` are not read).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub state: Option<StatusField>,
    /// The names of `state`'s values in which the position is valid.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub valid_states: Vec<String>,
}

impl Default for EncoderProfile {
    fn default() -> Self {
        Self {
            word_order: WordOrder::HighFirst,
            counts_per_rev: 1 << 24,
            position: RegRef::input(0x0000),
            position_type: ValueType::U32,
            byte_order: ByteOrder::HighFirst,
            direction: Direction::Forward,
            status: RegRef::input(0x0002),
            counts_per_rev_readback: Some(RegRef::input(0x0003)),
            model: Some(RegRef::input(0x0100)),
            firmware: Some(RegRef::input(0x0101)),
            bit_valid: 0,
            bit_error: 1,
            valid_active_low: false,
            error_active_low: false,
            state: None,
            valid_states: Vec::new(),
        }
    }
}

/// A decoded encoder status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncoderStatus {
    /// The position is valid.
    pub valid: bool,
    /// Read-head or signal error.
    pub error: bool,
}

impl EncoderProfile {
    /// Resolution in seconds of arc per count.
    pub fn resolution_arcsec(&self) -> f64 {
        1_296_000.0 / f64::from(self.counts_per_rev)
    }

    /// Describes the position registers as a typed quantity (raw counts).
    pub fn position_quantity(&self) -> Quantity {
        Quantity {
            word_order: self.word_order,
            byte_order: self.byte_order,
            ..Quantity::new(self.position, self.position_type)
        }
    }

    /// The read request for the position registers.
    pub fn read_position(&self) -> Request {
        self.position_quantity().read()
    }

    /// Encodes a position (counts) into its registers, as the device would report it.
    pub fn encode_position(&self, counts: u32) -> Result<Vec<u16>, ProtocolError> {
        let raw = match self.direction {
            Direction::Forward => counts,
            Direction::Reverse => {
                (self.counts_per_rev - counts % self.counts_per_rev) % self.counts_per_rev
            }
        };
        self.position_quantity().encode_raw(f64::from(raw))
    }

    /// Decodes the position registers into counts along the angle, rejecting raw values
    /// outside [0, counts_per_rev).
    pub fn decode_position(&self, regs: &[u16]) -> Result<u32, ProtocolError> {
        let raw = self.position_quantity().decode_raw(regs)?;
        if !(0.0..f64::from(self.counts_per_rev)).contains(&raw) {
            return Err(ProtocolError::OutOfRange {
                quantity: "encoder position (counts)",
                value: raw,
                min: 0.0,
                max: f64::from(self.counts_per_rev - 1),
            });
        }
        let raw = raw as u32;
        Ok(match self.direction {
            Direction::Forward => raw,
            Direction::Reverse => (self.counts_per_rev - raw) % self.counts_per_rev,
        })
    }

    /// The angle (radians, [0, 2π)) of a position in counts.
    pub fn counts_to_angle(&self, counts: u32) -> f64 {
        f64::from(counts) / f64::from(self.counts_per_rev) * TAU
    }

    /// The position in counts that an angle (radians) reads as, truncated toward zero as a
    /// real encoder's count is (the count changes when the edge is crossed).
    pub fn angle_to_counts(&self, rad: f64) -> u32 {
        let c = (rad.rem_euclid(TAU) / TAU * f64::from(self.counts_per_rev)).floor() as u64;
        (c % u64::from(self.counts_per_rev)) as u32
    }

    /// Decodes the two registers of the counts-per-revolution readback and checks it matches
    /// the profile.
    pub fn check_counts_per_rev(&self, regs: &[u16]) -> Result<u32, ProtocolError> {
        let c = self
            .word_order
            .join(two(regs, "encoder counts per revolution")?);
        if c != self.counts_per_rev {
            return Err(ProtocolError::Mismatch(format!(
                "encoder reports {c} counts per revolution, profile says {}",
                self.counts_per_rev
            )));
        }
        Ok(c)
    }

    /// Returns the status flag "position valid" as a bit with its polarity.
    pub fn valid_flag(&self) -> StatusBit {
        StatusBit {
            bit: self.bit_valid,
            active_low: self.valid_active_low,
        }
    }

    /// Returns the status flag "read-head or signal error" as a bit with its polarity.
    pub fn error_flag(&self) -> StatusBit {
        StatusBit {
            bit: self.bit_error,
            active_low: self.error_active_low,
        }
    }

    /// Decodes a status word.
    pub fn decode_status(&self, word: u16) -> EncoderStatus {
        match &self.state {
            Some(field) => EncoderStatus {
                valid: field
                    .name(word)
                    .is_some_and(|n| self.valid_states.iter().any(|v| v == n)),
                error: false,
            },
            None => EncoderStatus {
                valid: self.valid_flag().get(word),
                error: self.error_flag().get(word),
            },
        }
    }

    /// Describes the state field's reading of a status word, for an error message: its
    /// name, or its raw value when the table does not name it; `None` without a field.
    pub fn describe_state(&self, word: u16) -> Option<String> {
        let field = self.state.as_ref()?;
        Some(match field.name(word) {
            Some(name) => format!("state {name} ({})", field.raw(word)),
            None => format!("state {} (not named in the profile)", field.raw(word)),
        })
    }

    /// Encodes a status word: with a state field, its first valid state (or, for an invalid
    /// or faulty position, the first state that is not valid).
    pub fn encode_status(&self, s: &EncoderStatus) -> u16 {
        if let Some(field) = &self.state {
            let ok = s.valid && !s.error;
            let value = field
                .values
                .iter()
                .find(|(name, _)| self.valid_states.contains(name) == ok)
                .map_or(0, |(_, v)| *v);
            return value << field.shift.min(15);
        }
        let w = self.valid_flag().put(0, s.valid);
        self.error_flag().put(w, s.error)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_and_scaling() {
        let p = EncoderProfile::default();
        assert!((p.resolution_arcsec() - 0.0772476).abs() < 1e-6);
        assert_eq!(p.angle_to_counts(std::f64::consts::PI), 1 << 23);
        assert_eq!(p.angle_to_counts(-1e-12), (1 << 24) - 1);
        let c = p.angle_to_counts(1.0);
        assert!((p.counts_to_angle(c) - 1.0).abs() < TAU / f64::from(1u32 << 24));
        assert!(p.counts_to_angle(c) <= 1.0);
    }

    #[test]
    fn position_round_trip_and_range() {
        let p = EncoderProfile::default();
        let regs = p.encode_position(0x00AB_CDEF).unwrap();
        assert_eq!(regs, [0x00AB, 0xCDEF]);
        assert_eq!(p.decode_position(&regs).unwrap(), 0x00AB_CDEF);
        assert!(matches!(
            p.decode_position(&[0x0100, 0x0000]),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            p.decode_position(&[1, 2, 3]),
            Err(ProtocolError::Mismatch(_))
        ));
        let low = EncoderProfile {
            word_order: WordOrder::LowFirst,
            ..EncoderProfile::default()
        };
        assert_eq!(low.encode_position(0x00AB_CDEF).unwrap(), [0xCDEF, 0x00AB]);
    }

    #[test]
    fn typed_positions_and_direction() {
        let gray = EncoderProfile {
            counts_per_rev: 1 << 13,
            position_type: ValueType::Gray16,
            direction: Direction::Reverse,
            ..EncoderProfile::default()
        };
        // 1 count along the angle is raw 8191 against it, Gray code 0x1000.
        assert_eq!(gray.encode_position(1).unwrap(), [0x1000]);
        assert_eq!(gray.decode_position(&[0x1000]).unwrap(), 1);
        assert_eq!(gray.decode_position(&[0]).unwrap(), 0);
        let signed = EncoderProfile {
            position_type: ValueType::I32,
            ..EncoderProfile::default()
        };
        assert!(matches!(
            signed.decode_position(&[0xFFFF, 0xFFFF]),
            Err(ProtocolError::OutOfRange { .. })
        ));
        let bcd = EncoderProfile {
            counts_per_rev: 3600,
            position_type: ValueType::Bcd16,
            ..EncoderProfile::default()
        };
        assert_eq!(bcd.decode_position(&[0x1799]).unwrap(), 1799);
        assert!(bcd.decode_position(&[0x3600]).is_err());
    }

    #[test]
    fn counts_per_rev_check() {
        let p = EncoderProfile::default();
        assert_eq!(p.check_counts_per_rev(&[0x0100, 0]).unwrap(), 1 << 24);
        assert!(matches!(
            p.check_counts_per_rev(&[0x0004, 0]),
            Err(ProtocolError::Mismatch(_))
        ));
    }

    #[test]
    fn status_bits() {
        let p = EncoderProfile::default();
        let s = EncoderStatus {
            valid: true,
            error: false,
        };
        assert_eq!(p.encode_status(&s), 1);
        assert_eq!(p.decode_status(1), s);
        assert_eq!(
            p.decode_status(2),
            EncoderStatus {
                valid: false,
                error: true
            }
        );
    }

    #[test]
    fn inverted_status_bits() {
        let p = EncoderProfile {
            bit_valid: 3,
            valid_active_low: true,
            ..EncoderProfile::default()
        };
        let ok = EncoderStatus {
            valid: true,
            error: false,
        };
        // Valid while bit 3 is clear.
        assert_eq!(p.encode_status(&ok), 0);
        assert_eq!(p.decode_status(0), ok);
        assert!(!p.decode_status(0b1000).valid);
        let p: EncoderProfile = toml::from_str("error_active_low = true\n").unwrap();
        assert!(p.decode_status(0b01).error, "error while bit 1 is clear");
        assert!(!p.decode_status(0b11).error);
    }

    #[test]
    fn a_multi_bit_state_field() {
        let p: EncoderProfile = toml::from_str(
            "valid_states = [\"ok\", \"warning\"]\n\
             [state]\nshift = 12\nwidth = 3\n\
             values = { ok = 0, warning = 1, signal_low = 2, no_signal = 3 }\n",
        )
        .unwrap();
        assert!(p.decode_status(0x1000).valid, "warning: still valid");
        assert!(!p.decode_status(0x2000).valid);
        assert!(
            !p.decode_status(0x7000).valid,
            "a value the table does not name"
        );
        assert_eq!(p.describe_state(0x2000).unwrap(), "state signal_low (2)");
        assert_eq!(
            p.describe_state(0x7000).unwrap(),
            "state 7 (not named in the profile)"
        );
        let ok = EncoderStatus {
            valid: true,
            error: false,
        };
        assert!(p.decode_status(p.encode_status(&ok)).valid);
        let bad = EncoderStatus {
            valid: false,
            error: true,
        };
        assert!(!p.decode_status(p.encode_status(&bad)).valid);
        assert_eq!(EncoderProfile::default().describe_state(0), None);
    }

    #[test]
    fn toml_override() {
        let p: EncoderProfile = toml::from_str("counts_per_rev = 8388608\n").unwrap();
        assert_eq!(p.counts_per_rev, 1 << 23);
        let p: EncoderProfile = toml::from_str(
            "model = \"none\"\nposition_type = \"i32\"\n\
             counts_per_rev_readback = { table = \"holding\", address = 9 }\n",
        )
        .unwrap();
        assert_eq!(p.model, None);
        assert_eq!(p.firmware, Some(RegRef::input(0x0101)));
        assert_eq!(p.counts_per_rev_readback, Some(RegRef::holding(9)));
        // Through a TOML table and back, as profiles are merged.
        let table = toml::Table::try_from(&p).unwrap();
        assert_eq!(table["model"].as_str(), Some("none"));
        assert_eq!(
            toml::Value::Table(table)
                .try_into::<EncoderProfile>()
                .unwrap(),
            p
        );
        let e = toml::from_str::<EncoderProfile>("model = \"nothing\"\n").unwrap_err();
        assert!(e.to_string().contains("\"none\""), "{e}");
        assert!(toml::from_str::<EncoderProfile>("cpr = 1\n").is_err());
    }
}
