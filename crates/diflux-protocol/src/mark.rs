//! The laser mark detector: ASCII query of the laser return signal level.
//!
//! Query `$MRK?*HH\r\n`; reply `$MRK,<level>,<status>*HH\r\n` with level an integer
//! 0..=full scale (ADC counts, proportional to the returned light) and status two hex digits.

use serde::{Deserialize, Serialize};

use crate::ascii::{frame, in_range, parse_hex2, parse_num, reply_fields};
use crate::error::ProtocolError;
use crate::line::{Exchange, LineCodec, LineProtocol, NumberFormat, TemplateError};
use crate::serial::SerialSettings;

/// Status bit: laser fault (no emission).
pub const STATUS_LASER_FAULT: u8 = 0x01;
/// Status bit: detector saturated (the level is clipped at full scale).
pub const STATUS_SATURATED: u8 = 0x02;

/// Scale and line settings of the mark detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MarkProfile {
    /// Serial line.
    pub serial: SerialSettings,
    /// Full-scale level (ADC counts).
    pub full_scale: u16,
    /// The line protocol: command `read` (no placeholders) with reply field `level` (ADC
    /// counts after conversion) and optionally `status` (`STATUS_*` bits).
    pub line: LineProtocol,
}

/// The command that reads the return signal.
pub const READ: &str = "read";

/// The reply fields `read` must have.
pub const READ_FIELDS: &[&str] = &["level"];

/// Returns the `$MRK?` protocol as a line description.
pub fn default_line() -> LineProtocol {
    LineProtocol::dollar_star(
        READ,
        Exchange {
            request: "MRK?".into(),
            reply: "^MRK,(?P<level>[^,]*),(?P<status>[^,]*)$".into(),
            reply_format: Some("MRK,{level},{status}".into()),
        },
        &[
            ("level", NumberFormat::Integer),
            ("status", NumberFormat::Hex),
        ],
    )
}

impl MarkProfile {
    /// Compiles the line description and checks it has what a mark detector needs.
    pub fn codec(&self) -> Result<LineCodec, TemplateError> {
        let codec = self.line.compile()?;
        codec.require(READ, READ_FIELDS, &[])?;
        Ok(codec)
    }
}

impl Default for MarkProfile {
    fn default() -> Self {
        Self {
            serial: SerialSettings::ascii(),
            full_scale: 4095,
            line: default_line(),
        }
    }
}

/// The level query line.
pub fn encode_query() -> String {
    frame("MRK?")
}

/// One reading of the return signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MarkReading {
    /// Return signal level (ADC counts).
    pub level: u16,
    /// Status byte (`STATUS_*` bits).
    pub status: u8,
}

impl MarkReading {
    /// The reply line.
    pub fn encode(&self) -> String {
        frame(&format!("MRK,{},{:02X}", self.level, self.status))
    }

    /// Parses a reply line, rejecting levels above full scale.
    pub fn parse(line: &[u8], profile: &MarkProfile) -> Result<Self, ProtocolError> {
        let f = reply_fields(line, "MRK", 2)?;
        let level: u32 = parse_num("mark level", f[0])?;
        in_range(
            "mark level",
            f64::from(level),
            0.0,
            f64::from(profile.full_scale),
        )?;
        Ok(Self {
            level: level as u16,
            status: parse_hex2("mark status", f[1])?,
        })
    }

    /// This reading, or an error if the laser is flagged faulty.
    pub fn checked(self) -> Result<Self, ProtocolError> {
        if self.status & STATUS_LASER_FAULT != 0 {
            return Err(ProtocolError::DeviceError {
                code: crate::ascii::ERR_HARDWARE,
            });
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_lines() {
        assert_eq!(encode_query(), "$MRK?*6B\r\n");
        let r = MarkReading {
            level: 3012,
            status: 0,
        };
        assert_eq!(r.encode(), frame("MRK,3012,00"));
        assert_eq!(
            MarkReading::parse(r.encode().as_bytes(), &MarkProfile::default()).unwrap(),
            r
        );
    }

    #[test]
    fn the_described_protocol_is_the_documented_one() {
        let codec = MarkProfile::default().codec().unwrap();
        assert_eq!(codec.request(READ, &[]).unwrap(), encode_query().as_bytes());
        let r = MarkReading {
            level: 4095,
            status: STATUS_SATURATED,
        };
        let reply = codec.reply(READ, r.encode().as_bytes()).unwrap();
        assert_eq!(reply.required("level").unwrap(), 4095.0);
        assert_eq!(reply.required("status").unwrap(), 2.0);
    }

    #[test]
    fn rejections() {
        let p = MarkProfile::default();
        assert!(matches!(
            MarkReading::parse(frame("MRK,4096,00").as_bytes(), &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            MarkReading::parse(frame("MRK,-1,00").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            MarkReading::parse(frame("MRK,12").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            MarkReading::parse(b"$MRK,12,00*00\r\n", &p),
            Err(ProtocolError::BadChecksum { .. })
        ));
        assert!(matches!(
            MarkReading::parse(b"$MRK,12,0", &p),
            Err(ProtocolError::Truncated { .. })
        ));
        let f = MarkReading {
            level: 0,
            status: STATUS_LASER_FAULT,
        };
        assert!(f.checked().is_err());
        assert!(
            MarkReading {
                level: 0,
                status: STATUS_SATURATED
            }
            .checked()
            .is_ok()
        );
    }
}
