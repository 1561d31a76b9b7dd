//! The scalar magnetometer's protocol (GSM-90 style): the instrument streams one ASCII line
//! per sample.
//!
//! Each line is `YYYYMMDD HHMMSS.S FFFFF.FF QQ\r\n` (31 bytes): the UTC date and time of the
//! sample (to a tenth of a second), the total field in nT (`%8.2f`) and the signal quality
//! 00..=99 (99 best). Lines carry no checksum.

use serde::{Deserialize, Serialize};

use crate::civil;
use crate::error::{ProtocolError, garbled};
use crate::serial::SerialSettings;

/// The length of a line without CR LF.
pub const LINE_LEN: usize = 29;

/// The settings of the scalar magnetometer's stream and the range of plausible values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScalarProfile {
    /// Serial line.
    pub serial: SerialSettings,
    /// Seconds between samples.
    pub interval_s: f64,
    /// Lowest plausible field (nT).
    pub min_nt: f64,
    /// Highest plausible field (nT).
    pub max_nt: f64,
    /// Lowest signal quality of a usable sample.
    pub min_quality: u8,
}

impl Default for ScalarProfile {
    fn default() -> Self {
        Self {
            serial: SerialSettings::ascii(),
            interval_s: 1.0,
            min_nt: 15_000.0,
            max_nt: 80_000.0,
            min_quality: 50,
        }
    }
}

/// One sample of the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarSample {
    /// Sample time, Unix milliseconds (UTC), multiple of 100.
    pub unix_ms: i64,
    /// Total field (nT).
    pub field_nt: f64,
    /// Signal quality 0..=99.
    pub quality: u8,
}

impl ScalarSample {
    /// Returns the line, CR LF included.
    pub fn encode(&self) -> String {
        let t = civil::utc_datetime(self.unix_ms);
        format!(
            "{:04}{:02}{:02} {:02}{:02}{:02}.{} {:8.2} {:02}\r\n",
            t.year(),
            t.month(),
            t.day(),
            t.hour(),
            t.minute(),
            t.second(),
            t.millisecond() / 100,
            self.field_nt,
            self.quality.min(99)
        )
    }

    /// Parses a line, rejecting anything not exactly in the documented layout and fields
    /// outside the profile's plausible range.
    pub fn parse(line: &[u8], profile: &ScalarProfile) -> Result<Self, ProtocolError> {
        const WHAT: &str = "scalar line";
        let Some(body) = line.strip_suffix(b"\r\n") else {
            return Err(ProtocolError::Truncated {
                what: WHAT,
                needed: LINE_LEN + 2,
                got: line.len(),
            });
        };
        if body.len() < LINE_LEN {
            return Err(ProtocolError::Truncated {
                what: WHAT,
                needed: LINE_LEN + 2,
                got: line.len(),
            });
        }
        let text = std::str::from_utf8(body)
            .ok()
            .filter(|t| t.len() == LINE_LEN && t.is_ascii())
            .ok_or_else(|| {
                garbled(
                    WHAT,
                    format!(
                        "{} bytes: {}",
                        body.len(),
                        String::from_utf8_lossy(body).escape_debug()
                    ),
                )
            })?;
        let b = text.as_bytes();
        let digits = |r: std::ops::Range<usize>| -> Result<u32, ProtocolError> {
            let s = &text[r];
            if s.bytes().all(|c| c.is_ascii_digit()) {
                Ok(s.parse().expect("digits"))
            } else {
                Err(garbled(WHAT, format!("'{s}' is not digits in {text:?}")))
            }
        };
        if b[8] != b' ' || b[15] != b'.' || b[17] != b' ' || b[26] != b' ' {
            return Err(garbled(WHAT, format!("separators misplaced in {text:?}")));
        }
        let unix_ms = civil::unix_ms_of_fields(
            digits(0..4)?,
            digits(4..6)?,
            digits(6..8)?,
            digits(9..11)?,
            digits(11..13)?,
            digits(13..15)?,
            digits(16..17)? * 100,
        )
        .ok_or_else(|| garbled(WHAT, format!("no such time in {text:?}")))?;
        let f = text[18..26].trim_start();
        let ok = f.len() >= 4
            && f.as_bytes()[f.len() - 3] == b'.'
            && f.bytes().filter(|c| *c != b'.').all(|c| c.is_ascii_digit());
        if !ok {
            return Err(garbled(WHAT, format!("field '{f}' in {text:?}")));
        }
        let field_nt: f64 = f
            .parse()
            .map_err(|_| garbled(WHAT, format!("field '{f}'")))?;
        crate::ascii::in_range(
            "scalar field (nT)",
            field_nt,
            profile.min_nt,
            profile.max_nt,
        )?;
        let quality = digits(27..29)? as u8;
        Ok(Self {
            unix_ms,
            field_nt,
            quality,
        })
    }

    /// Returns this sample, or an error if its signal quality is below the profile's minimum.
    pub fn checked(self, profile: &ScalarProfile) -> Result<Self, ProtocolError> {
        if self.quality < profile.min_quality {
            return Err(ProtocolError::OutOfRange {
                quantity: "scalar signal quality",
                value: f64::from(self.quality),
                min: f64::from(profile.min_quality),
                max: 99.0,
            });
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: i64 = 1_797_063_330_500; // 2026-12-12 08:15:30.5

    #[test]
    fn exact_line() {
        let s = ScalarSample {
            unix_ms: T,
            field_nt: 50012.345,
            quality: 99,
        };
        let line = s.encode();
        assert_eq!(line, "20261212 081530.5 50012.35 99\r\n");
        assert_eq!(line.len(), LINE_LEN + 2);
        let back = ScalarSample::parse(line.as_bytes(), &ScalarProfile::default()).unwrap();
        assert_eq!(back.unix_ms, T);
        assert_eq!(back.field_nt, 50012.35);
        assert_eq!(back.quality, 99);
        let low = ScalarSample {
            field_nt: 9876.5,
            ..s
        }
        .encode();
        assert_eq!(low, "20261212 081530.5  9876.50 99\r\n");
    }

    #[test]
    fn rejections() {
        let p = ScalarProfile::default();
        let bad = |l: &str| ScalarSample::parse(l.as_bytes(), &p);
        assert!(matches!(
            bad("20261212 081530.5 50012.35 99"),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5 50012\r\n"),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5 50012.35 999\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261312 081530.5 50012.35 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20250229 081530.5 50012.35 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261212 081560.5 50012.35 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261212-081530.5 50012.35 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5 5001x.35 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5 500123.5 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5 -5001.35 99\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5  9876.50 99\r\n"),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            bad("20261212 081530.5 50012.35 9x\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        let poor = bad("20261212 081530.5 50012.35 12\r\n").unwrap();
        assert!(poor.checked(&p).is_err());
    }
}
