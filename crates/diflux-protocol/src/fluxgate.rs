//! The fluxgate electronics' protocol: an ASCII request for a reading averaged over n
//! samples, and its reply.
//!
//! The request is `$AVG,<n>*HH\r\n`. After n / sample rate seconds the reply
//! `$AVG,<mean>,<std>,<n>,<status>*HH\r\n` comes, with the mean as `%+.3f` nT, the standard
//! deviation as `%.3f` nT, n the sample count and the status as two hex digits.

use serde::{Deserialize, Serialize};

use crate::ascii::{frame, in_range, parse_hex2, parse_num, reply_fields};
use crate::error::{ProtocolError, garbled};
use crate::line::{Exchange, LineCodec, LineProtocol, NumberFormat, TemplateError};
use crate::serial::SerialSettings;

/// Status bit: at least one sample was beyond the linear range (the reading is not valid).
pub const STATUS_SATURATED: u8 = 0x01;
/// Status bit: the electronics report a fault.
pub const STATUS_FAULT: u8 = 0x02;

/// The range, sampling and line settings of the fluxgate electronics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FluxgateProfile {
    /// Serial line.
    pub serial: SerialSettings,
    /// Linear range ± (nT); beyond it the output saturates.
    pub range_nt: f64,
    /// Samples per second of the averaging.
    pub sample_rate_hz: f64,
    /// Largest n an `AVG` request may ask for.
    pub max_samples: u16,
    /// The line protocol: command `average` with placeholder `{samples}` and reply field
    /// `mean` (nT after conversion), optionally `std` (nT), `samples` (checked against the
    /// request) and `status` (`STATUS_*` bits).
    pub line: LineProtocol,
}

/// The command that averages samples.
pub const AVERAGE: &str = "average";

/// The reply fields `average` must have.
pub const AVERAGE_FIELDS: &[&str] = &["mean"];

/// The placeholders `average` may use.
pub const AVERAGE_PLACEHOLDERS: &[&str] = &["samples"];

/// Returns the `$AVG` protocol as a line description.
pub fn default_line() -> LineProtocol {
    LineProtocol::dollar_star(
        AVERAGE,
        Exchange {
            request: "AVG,{samples}".into(),
            reply: "^AVG,(?P<mean>[^,]*),(?P<std>[^,]*),(?P<samples>[^,]*),(?P<status>[^,]*)$"
                .into(),
            reply_format: Some("AVG,{mean},{std},{samples},{status}".into()),
        },
        &[
            ("samples", NumberFormat::Integer),
            ("status", NumberFormat::Hex),
        ],
    )
}

impl Default for FluxgateProfile {
    fn default() -> Self {
        Self {
            serial: SerialSettings::ascii(),
            range_nt: 2000.0,
            sample_rate_hz: 10.0,
            max_samples: 1000,
            line: default_line(),
        }
    }
}

impl FluxgateProfile {
    /// Compiles the line description and checks it has what fluxgate electronics need.
    pub fn codec(&self) -> Result<LineCodec, TemplateError> {
        let codec = self.line.compile()?;
        codec.require(AVERAGE, AVERAGE_FIELDS, AVERAGE_PLACEHOLDERS)?;
        Ok(codec)
    }

    /// Returns the seconds an average over `n` samples takes (what a driver's timeout must
    /// exceed).
    pub fn acquisition_s(&self, n: u16) -> f64 {
        f64::from(n) / self.sample_rate_hz
    }
}

/// A fluxgate request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FluxgateRequest {
    /// `$IDN?`
    Identify,
    /// `$AVG,<n>`: average n samples.
    Average(u16),
}

impl FluxgateRequest {
    /// Returns the request line.
    pub fn encode(&self) -> String {
        match self {
            Self::Identify => crate::ascii::encode_identity_query(),
            Self::Average(n) => frame(&format!("AVG,{n}")),
        }
    }

    /// Parses a request line (device side); n must be within 1..=max_samples.
    pub fn parse(line: &[u8], profile: &FluxgateProfile) -> Result<Self, ProtocolError> {
        let (cmd, args) = crate::ascii::parse_request(line)?;
        match (cmd.as_str(), args.as_slice()) {
            ("IDN?", []) => Ok(Self::Identify),
            ("AVG", [n]) => {
                let n: u16 = parse_num("sample count", n)?;
                in_range(
                    "sample count",
                    f64::from(n),
                    1.0,
                    f64::from(profile.max_samples),
                )?;
                Ok(Self::Average(n))
            }
            _ => Err(garbled("fluxgate request", format!("{cmd} {args:?}"))),
        }
    }
}

/// An averaged fluxgate reading: the electronics' reply to `$AVG`, and what a fluxgate driver
/// returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluxgateReading {
    /// Mean of the samples (nT).
    pub mean_nt: f64,
    /// Standard deviation of the samples (nT).
    pub std_nt: f64,
    /// Number of samples averaged.
    pub samples: u16,
    /// Status byte (`STATUS_*` bits).
    pub status: u8,
}

impl FluxgateReading {
    /// Returns the reply line.
    pub fn encode(&self) -> String {
        frame(&format!(
            "AVG,{:+.3},{:.3},{},{:02X}",
            self.mean_nt, self.std_nt, self.samples, self.status
        ))
    }

    /// Parses the reply to `$AVG,<requested>`, checking the sample count and ranges.
    pub fn parse(
        line: &[u8],
        requested: u16,
        profile: &FluxgateProfile,
    ) -> Result<Self, ProtocolError> {
        let f = reply_fields(line, "AVG", 4)?;
        let r = profile.range_nt;
        let reading = Self {
            mean_nt: in_range(
                "fluxgate mean (nT)",
                parse_num("fluxgate mean", f[0])?,
                -r,
                r,
            )?,
            std_nt: in_range(
                "fluxgate std (nT)",
                parse_num("fluxgate std", f[1])?,
                0.0,
                2.0 * r,
            )?,
            samples: parse_num("fluxgate sample count", f[2])?,
            status: parse_hex2("fluxgate status", f[3])?,
        };
        if reading.samples != requested {
            return Err(ProtocolError::Mismatch(format!(
                "fluxgate averaged {} samples, {requested} requested",
                reading.samples
            )));
        }
        Ok(reading)
    }

    /// Returns whether the electronics flagged saturation.
    pub fn saturated(&self) -> bool {
        self.status & STATUS_SATURATED != 0
    }

    /// Returns this reading, or an error if it is flagged saturated or faulty.
    pub fn checked(self, profile: &FluxgateProfile) -> Result<Self, ProtocolError> {
        if self.saturated() {
            return Err(ProtocolError::OutOfRange {
                quantity: "fluxgate field (saturated)",
                value: self.mean_nt,
                min: -profile.range_nt,
                max: profile.range_nt,
            });
        }
        if self.status & STATUS_FAULT != 0 {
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
    fn exact_lines_and_round_trip() {
        let p = FluxgateProfile::default();
        assert_eq!(FluxgateRequest::Average(50).encode(), "$AVG,50*79\r\n");
        assert_eq!(
            FluxgateRequest::parse(frame("AVG,50").as_bytes(), &p).unwrap(),
            FluxgateRequest::Average(50)
        );
        assert_eq!(
            FluxgateRequest::parse(b"$IDN?*7C\r\n", &p).unwrap(),
            FluxgateRequest::Identify
        );
        let r = FluxgateReading {
            mean_nt: -12.3456,
            std_nt: 0.1234,
            samples: 50,
            status: 0,
        };
        let line = r.encode();
        assert!(line.starts_with("$AVG,-12.346,0.123,50,00*"), "{line}");
        let back = FluxgateReading::parse(line.as_bytes(), 50, &p).unwrap();
        assert_eq!(back.mean_nt, -12.346);
        assert_eq!(back.samples, 50);
        assert!(back.checked(&p).is_ok());
        assert!((p.acquisition_s(50) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn the_described_protocol_is_the_documented_one() {
        let p = FluxgateProfile::default();
        let codec = p.codec().unwrap();
        assert_eq!(
            codec.request(AVERAGE, &[("samples", "50".into())]).unwrap(),
            FluxgateRequest::Average(50).encode().as_bytes()
        );
        let r = FluxgateReading {
            mean_nt: -12.3456,
            std_nt: 0.1234,
            samples: 50,
            status: STATUS_SATURATED,
        };
        let reply = codec.reply(AVERAGE, r.encode().as_bytes()).unwrap();
        assert_eq!(reply.required("mean").unwrap(), -12.346);
        assert_eq!(reply.required("std").unwrap(), 0.123);
        assert_eq!(reply.required("samples").unwrap(), 50.0);
        assert_eq!(reply.required("status").unwrap(), 1.0);
        let (cmd, values) = codec.parse_request(b"$AVG,50*79\r\n").unwrap();
        assert_eq!((cmd.as_str(), values["samples"].as_str()), (AVERAGE, "50"));
    }

    #[test]
    fn request_rejections() {
        let p = FluxgateProfile::default();
        assert!(matches!(
            FluxgateRequest::parse(frame("AVG,0").as_bytes(), &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            FluxgateRequest::parse(frame("AVG,1001").as_bytes(), &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            FluxgateRequest::parse(frame("AVG,x").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            FluxgateRequest::parse(frame("AVG").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            FluxgateRequest::parse(frame("FOO").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            FluxgateRequest::parse(b"$AVG,5*00\r\n", &p),
            Err(ProtocolError::BadChecksum { .. })
        ));
    }

    #[test]
    fn reply_rejections() {
        let p = FluxgateProfile::default();
        let ok = FluxgateReading {
            mean_nt: 1.0,
            std_nt: 0.1,
            samples: 10,
            status: 0,
        }
        .encode();
        assert!(matches!(
            FluxgateReading::parse(ok.as_bytes(), 20, &p),
            Err(ProtocolError::Mismatch(_))
        ));
        assert!(matches!(
            FluxgateReading::parse(&ok.as_bytes()[..10], 10, &p),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            FluxgateReading::parse(frame("AVG,+2500.000,0.1,10,00").as_bytes(), 10, &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            FluxgateReading::parse(frame("AVG,+1.000,-0.1,10,00").as_bytes(), 10, &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            FluxgateReading::parse(frame("AVG,+1.000,0.1,ten,00").as_bytes(), 10, &p),
            Err(ProtocolError::Garbled { .. })
        ));
        let mut bad = ok.into_bytes();
        bad[5] = b'7';
        assert!(matches!(
            FluxgateReading::parse(&bad, 10, &p),
            Err(ProtocolError::BadChecksum { .. })
        ));
    }

    #[test]
    fn saturation_flag() {
        let p = FluxgateProfile::default();
        let r = FluxgateReading {
            mean_nt: 2000.0,
            std_nt: 0.0,
            samples: 10,
            status: STATUS_SATURATED,
        };
        let back = FluxgateReading::parse(r.encode().as_bytes(), 10, &p).unwrap();
        assert!(back.saturated());
        assert!(matches!(
            back.checked(&p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        let f = FluxgateReading {
            status: STATUS_FAULT,
            ..r
        };
        assert!(matches!(
            f.checked(&p),
            Err(ProtocolError::DeviceError { .. })
        ));
    }
}
