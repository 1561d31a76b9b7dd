//! The absolute circle encoder of one axis as a Modbus slave: register map, status bits and
//! scaling.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;
use crate::modbus::{RegRef, Request, WordOrder};
use crate::motor::two;

/// Register map and scaling of an absolute encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderProfile {
    /// Order of the two registers of every 32-bit value.
    pub word_order: WordOrder,
    /// Counts per revolution (2^24 by default: 0.077″ per count).
    pub counts_per_rev: u32,
    /// Register (two, 32-bit unsigned) of the position in counts, [0, counts_per_rev).
    pub position: RegRef,
    /// Register of the status word.
    pub status: RegRef,
    /// Register (two, 32-bit unsigned) where the device reports its counts per revolution.
    pub counts_per_rev_readback: RegRef,
    /// Register of the model number.
    pub model: RegRef,
    /// Register of the firmware version.
    pub firmware: RegRef,
    /// Status bit (0..=15) set while the position is valid.
    pub bit_valid: u8,
    /// Status bit set on a read-head or signal error.
    pub bit_error: u8,
}

impl Default for EncoderProfile {
    fn default() -> Self {
        Self {
            word_order: WordOrder::HighFirst,
            counts_per_rev: 1 << 24,
            position: RegRef::input(0x0000),
            status: RegRef::input(0x0002),
            counts_per_rev_readback: RegRef::input(0x0003),
            model: RegRef::input(0x0100),
            firmware: RegRef::input(0x0101),
            bit_valid: 0,
            bit_error: 1,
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

    /// The read request for the position (two registers).
    pub fn read_position(&self) -> Request {
        self.position.read(2)
    }

    /// Encodes a position (counts) into its two registers.
    pub fn encode_position(&self, counts: u32) -> [u16; 2] {
        self.word_order.split(counts)
    }

    /// Decodes the two position registers into counts, rejecting counts ≥ counts_per_rev.
    pub fn decode_position(&self, regs: &[u16]) -> Result<u32, ProtocolError> {
        let c = self.word_order.join(two(regs, "encoder position")?);
        if c >= self.counts_per_rev {
            return Err(ProtocolError::OutOfRange {
                quantity: "encoder position (counts)",
                value: f64::from(c),
                min: 0.0,
                max: f64::from(self.counts_per_rev - 1),
            });
        }
        Ok(c)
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

    /// Decodes a status word.
    pub fn decode_status(&self, word: u16) -> EncoderStatus {
        let bit = |n: u8| n < 16 && word & (1 << n) != 0;
        EncoderStatus {
            valid: bit(self.bit_valid),
            error: bit(self.bit_error),
        }
    }

    /// Encodes a status word.
    pub fn encode_status(&self, s: &EncoderStatus) -> u16 {
        let mut w = 0;
        if s.valid && self.bit_valid < 16 {
            w |= 1 << self.bit_valid;
        }
        if s.error && self.bit_error < 16 {
            w |= 1 << self.bit_error;
        }
        w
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
        let regs = p.encode_position(0x00AB_CDEF);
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
        assert_eq!(low.encode_position(0x00AB_CDEF), [0xCDEF, 0x00AB]);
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
    fn toml_override() {
        let p: EncoderProfile = toml::from_str("counts_per_rev = 8388608\n").unwrap();
        assert_eq!(p.counts_per_rev, 1 << 23);
        assert!(toml::from_str::<EncoderProfile>("cpr = 1\n").is_err());
    }
}
