//! Serial line settings of a device or an RS-485 bus (pure data; the drivers open the port).

use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;

/// Parity of a serial line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Parity {
    /// No parity bit.
    None,
    /// Even parity.
    Even,
    /// Odd parity.
    Odd,
}

/// Baud rate and character format of a serial line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SerialSettings {
    /// Baud rate.
    pub baud: u32,
    /// Data bits (7 or 8).
    pub data_bits: u8,
    /// Parity.
    pub parity: Parity,
    /// Stop bits (1 or 2).
    pub stop_bits: u8,
}

impl Default for SerialSettings {
    fn default() -> Self {
        Self::ascii()
    }
}

impl SerialSettings {
    /// The ASCII devices' default: 9600 baud, 8N1.
    pub const fn ascii() -> Self {
        Self {
            baud: 9600,
            data_bits: 8,
            parity: Parity::None,
            stop_bits: 1,
        }
    }

    /// The Modbus RTU bus default: 19200 baud, 8E1 (the Modbus serial line default).
    pub const fn modbus_rtu() -> Self {
        Self {
            baud: 19200,
            data_bits: 8,
            parity: Parity::Even,
            stop_bits: 1,
        }
    }

    /// Seconds one character takes on the line (start, data, parity, stop bits).
    pub fn char_time_s(&self) -> f64 {
        let bits = 1
            + u32::from(self.data_bits)
            + u32::from(self.parity != Parity::None)
            + u32::from(self.stop_bits);
        f64::from(bits) / f64::from(self.baud)
    }

    /// The Modbus RTU inter-frame silence (3.5 characters, at least 1.75 ms above 19200 baud).
    pub fn rtu_frame_gap_s(&self) -> f64 {
        if self.baud > 19200 {
            0.00175
        } else {
            3.5 * self.char_time_s()
        }
    }

    /// Rejects settings no UART supports, each called out of range with its bounds.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        let check = |quantity, value: u32, min: u32, max: u32| {
            if (min..=max).contains(&value) {
                Ok(())
            } else {
                Err(ProtocolError::OutOfRange {
                    quantity,
                    value: f64::from(value),
                    min: f64::from(min),
                    max: f64::from(max),
                })
            }
        };
        check("serial baud rate", self.baud, 300, 921_600)?;
        check("serial data bits", u32::from(self.data_bits), 7, 8)?;
        check("serial stop bits", u32::from(self.stop_bits), 1, 2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_and_validation() {
        let m = SerialSettings::modbus_rtu();
        assert!((m.char_time_s() - 11.0 / 19200.0).abs() < 1e-12);
        assert!((m.rtu_frame_gap_s() - 3.5 * 11.0 / 19200.0).abs() < 1e-12);
        let fast = SerialSettings { baud: 115_200, ..m };
        assert_eq!(fast.rtu_frame_gap_s(), 0.00175);
        assert!(m.validate().is_ok());
        assert_eq!(
            SerialSettings { baud: 5, ..m }
                .validate()
                .unwrap_err()
                .to_string(),
            "serial baud rate out of range: 5 not in [300, 921600]"
        );
        assert!(SerialSettings { data_bits: 9, ..m }.validate().is_err());
        assert!(SerialSettings { stop_bits: 0, ..m }.validate().is_err());
        let s: SerialSettings = toml::from_str("baud = 115200\nparity = \"odd\"\n").unwrap();
        assert_eq!(s.baud, 115_200);
        assert_eq!(s.parity, Parity::Odd);
        assert_eq!(s.data_bits, 8);
        assert!(toml::from_str::<SerialSettings>("parity = \"mark\"\n").is_err());
    }
}
