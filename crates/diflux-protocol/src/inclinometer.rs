//! The two-axis inclinometer on the alidade: ASCII query/response with checksum.
//!
//! Query `$TLT?*73\r\n`; reply `$TLT,<x>,<y>,<temp>,<status>*HH\r\n` with x (along the sensor
//! azimuth) and y (across) in seconds of arc, `%+08.2f`, temperature in °C `%+05.1f`, status
//! two hex digits.

use serde::{Deserialize, Serialize};

use crate::ascii::{frame, in_range, parse_hex2, parse_num, reply_fields};
use crate::error::ProtocolError;
use crate::line::{Exchange, LineCodec, LineProtocol, NumberFormat, TemplateError};
use crate::modbus::RegRef;
use crate::regmap::{MapEntry, Quantity, StatusBit};
use crate::serial::SerialSettings;

/// Status bit: x beyond the measuring range (the value is clamped to the range).
pub const STATUS_X_RANGE: u8 = 0x01;
/// Status bit: y beyond the measuring range.
pub const STATUS_Y_RANGE: u8 = 0x02;
/// Status bit: sensor fault.
pub const STATUS_FAULT: u8 = 0x04;

/// Range and line settings of the inclinometer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InclinometerProfile {
    /// Serial line.
    pub serial: SerialSettings,
    /// Measuring range ± (seconds of arc) of each axis.
    pub range_arcsec: f64,
    /// Plausible sensor temperature range (°C).
    pub temperature_min_c: f64,
    /// Plausible sensor temperature range (°C).
    pub temperature_max_c: f64,
    /// The line protocol: command `read` (no placeholders) with reply fields `x` and `y`
    /// (arcsec after conversion), optionally `temperature` (°C) and `status` (`STATUS_*` bits).
    pub line: LineProtocol,
    /// The register map of an inclinometer reached over Modbus (`rtu` or `tcp`); a serial
    /// inclinometer speaks `line` instead.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub registers: Option<TiltRegisters>,
}

/// The register map of a Modbus inclinometer: both axes as typed quantities (arcsec after
/// scale and offset), an optional temperature (°C), and an optional status word whose flags
/// are bits with a polarity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltRegisters {
    /// Dip along the sensor azimuth, arcsec after conversion.
    pub x: Quantity,
    /// Dip across, arcsec after conversion.
    pub y: Quantity,
    /// Sensor temperature, °C after conversion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<Quantity>,
    /// The status word, or `"none"`.
    #[serde(default, with = "crate::regmap::optional_register")]
    pub status: Option<RegRef>,
    /// Status flag: x beyond the measuring range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_out_of_range: Option<StatusBit>,
    /// Status flag: y beyond the measuring range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_out_of_range: Option<StatusBit>,
    /// Status flag: sensor fault.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<StatusBit>,
    /// The model number register, or `"none"`.
    #[serde(default, with = "crate::regmap::optional_register")]
    pub model: Option<RegRef>,
    /// The firmware version register, or `"none"`.
    #[serde(default, with = "crate::regmap::optional_register")]
    pub firmware: Option<RegRef>,
}

impl TiltRegisters {
    /// Every entry of the map with its key and register count, for the layout check.
    pub fn entries(&self) -> Vec<MapEntry> {
        let mut out = Vec::new();
        let mut push = |key: &str, at: RegRef, registers| {
            out.push(MapEntry {
                key: key.to_string(),
                at,
                registers,
            })
        };
        push("x", self.x.at(), self.x.registers());
        push("y", self.y.at(), self.y.registers());
        if let Some(t) = &self.temperature {
            push("temperature", t.at(), t.registers());
        }
        for (key, r) in [
            ("status", self.status),
            ("model", self.model),
            ("firmware", self.firmware),
        ] {
            if let Some(r) = r {
                push(key, r, 1);
            }
        }
        out
    }

    /// The status flags with their keys.
    pub fn flags(&self) -> [(&'static str, Option<StatusBit>); 3] {
        [
            ("x_out_of_range", self.x_out_of_range),
            ("y_out_of_range", self.y_out_of_range),
            ("fault", self.fault),
        ]
    }

    /// Decodes a status word into the `STATUS_*` bits of a [`TiltReading`].
    pub fn decode_status(&self, word: u16) -> u8 {
        let mut status = 0;
        for (flag, bit) in [
            (self.x_out_of_range, STATUS_X_RANGE),
            (self.y_out_of_range, STATUS_Y_RANGE),
            (self.fault, STATUS_FAULT),
        ] {
            if flag.is_some_and(|f| f.get(word)) {
                status |= bit;
            }
        }
        status
    }

    /// Encodes the `STATUS_*` bits of a reading into a status word, as the device reports it.
    pub fn encode_status(&self, status: u8) -> u16 {
        let mut word = 0;
        for (flag, bit) in [
            (self.x_out_of_range, STATUS_X_RANGE),
            (self.y_out_of_range, STATUS_Y_RANGE),
            (self.fault, STATUS_FAULT),
        ] {
            if let Some(f) = flag {
                word = f.put(word, status & bit != 0);
            }
        }
        word
    }
}

/// The command that reads the tilt.
pub const READ: &str = "read";

/// The reply fields `read` must have.
pub const READ_FIELDS: &[&str] = &["x", "y"];

/// Returns the `$TLT?` protocol as a line description.
pub fn default_line() -> LineProtocol {
    LineProtocol::dollar_star(
        READ,
        Exchange {
            request: "TLT?".into(),
            reply: "^TLT,(?P<x>[^,]*),(?P<y>[^,]*),(?P<temperature>[^,]*),(?P<status>[^,]*)$"
                .into(),
            reply_format: Some("TLT,{x},{y},{temperature},{status}".into()),
        },
        &[("status", NumberFormat::Hex)],
    )
}

impl InclinometerProfile {
    /// Compiles the line description and checks it has what an inclinometer needs.
    pub fn codec(&self) -> Result<LineCodec, TemplateError> {
        let codec = self.line.compile()?;
        codec.require(READ, READ_FIELDS, &[])?;
        Ok(codec)
    }
}

impl Default for InclinometerProfile {
    fn default() -> Self {
        Self {
            serial: SerialSettings::ascii(),
            range_arcsec: 1800.0,
            temperature_min_c: -40.0,
            temperature_max_c: 85.0,
            line: default_line(),
            registers: None,
        }
    }
}

/// One inclinometer reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltReading {
    /// Dip along the sensor azimuth (alidade x axis), positive when the x end is down (arcsec).
    pub x_arcsec: f64,
    /// Dip across (alidade y axis), positive when the y end is down (arcsec).
    pub y_arcsec: f64,
    /// Sensor temperature (°C).
    pub temperature_c: f64,
    /// Status byte (`STATUS_*` bits).
    pub status: u8,
}

/// The tilt query line.
pub fn encode_query() -> String {
    frame("TLT?")
}

impl TiltReading {
    /// The reply line.
    pub fn encode(&self) -> String {
        frame(&format!(
            "TLT,{:+08.2},{:+08.2},{:+05.1},{:02X}",
            self.x_arcsec, self.y_arcsec, self.temperature_c, self.status
        ))
    }

    /// Parses a reply line, rejecting garbled lines and values outside the profile's ranges.
    pub fn parse(line: &[u8], profile: &InclinometerProfile) -> Result<Self, ProtocolError> {
        let f = reply_fields(line, "TLT", 4)?;
        let r = profile.range_arcsec;
        Ok(Self {
            x_arcsec: in_range(
                "inclinometer x (arcsec)",
                parse_num("inclinometer x", f[0])?,
                -r,
                r,
            )?,
            y_arcsec: in_range(
                "inclinometer y (arcsec)",
                parse_num("inclinometer y", f[1])?,
                -r,
                r,
            )?,
            temperature_c: in_range(
                "inclinometer temperature (degC)",
                parse_num("inclinometer temperature", f[2])?,
                profile.temperature_min_c,
                profile.temperature_max_c,
            )?,
            status: parse_hex2("inclinometer status", f[3])?,
        })
    }

    /// This reading, or an error if its status flags an axis out of range or a fault.
    pub fn checked(self, profile: &InclinometerProfile) -> Result<Self, ProtocolError> {
        let r = profile.range_arcsec;
        if self.status & STATUS_X_RANGE != 0 {
            return Err(ProtocolError::OutOfRange {
                quantity: "inclinometer x (flagged)",
                value: self.x_arcsec,
                min: -r,
                max: r,
            });
        }
        if self.status & STATUS_Y_RANGE != 0 {
            return Err(ProtocolError::OutOfRange {
                quantity: "inclinometer y (flagged)",
                value: self.y_arcsec,
                min: -r,
                max: r,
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
    use crate::ascii::encode_error;

    #[test]
    fn a_register_map_in_toml_with_inverted_flags() {
        let p: InclinometerProfile = toml::from_str(
            "[registers]\n\
             x = { table = \"input\", address = 0, type = \"f32\", scale = 3600.0 }\n\
             y = { table = \"input\", address = 2, type = \"f32\", scale = 3600.0 }\n\
             status = { table = \"input\", address = 6 }\n\
             x_out_of_range = { bit = 0 }\n\
             fault = { bit = 7, active_low = true }\n",
        )
        .unwrap();
        let r = p.registers.as_ref().unwrap();
        assert_eq!((r.model, r.temperature), (None, None));
        // 0.01 deg = 36 arcsec.
        let regs = r.x.encode(36.0).unwrap();
        assert!((r.x.decode(&regs).unwrap() - 36.0).abs() < 1e-3);
        // Bit 7 clear means a fault.
        assert_eq!(r.decode_status(0), STATUS_FAULT);
        assert_eq!(r.decode_status(0x81), STATUS_X_RANGE);
        assert_eq!(r.encode_status(0), 0x80);
        assert_eq!(
            r.decode_status(r.encode_status(STATUS_X_RANGE)),
            STATUS_X_RANGE
        );
        let keys: Vec<String> = r.entries().into_iter().map(|e| e.key).collect();
        assert_eq!(keys, ["x", "y", "status"]);
        assert_eq!(InclinometerProfile::default().registers, None);
    }

    #[test]
    fn exact_lines() {
        assert_eq!(encode_query(), "$TLT?*73\r\n");
        let r = TiltReading {
            x_arcsec: 12.345,
            y_arcsec: -3.2,
            temperature_c: 21.5,
            status: 0,
        };
        let line = r.encode();
        assert!(
            line.starts_with("$TLT,+0012.35,-0003.20,+21.5,00*"),
            "{line}"
        );
        let back = TiltReading::parse(line.as_bytes(), &InclinometerProfile::default()).unwrap();
        assert_eq!(back.x_arcsec, 12.35);
        assert_eq!(back.y_arcsec, -3.2);
        assert_eq!(back.temperature_c, 21.5);
        assert_eq!(back.status, 0);
    }

    #[test]
    fn rejections() {
        let p = InclinometerProfile::default();
        let ok = TiltReading {
            x_arcsec: 1.0,
            y_arcsec: 2.0,
            temperature_c: 20.0,
            status: 0,
        }
        .encode();
        // Truncated (no terminator), bad checksum, garbled field, wrong count, out of range.
        assert!(matches!(
            TiltReading::parse(&ok.as_bytes()[..ok.len() - 2], &p),
            Err(ProtocolError::Truncated { .. })
        ));
        let mut bad = ok.clone().into_bytes();
        bad[6] = b'9';
        assert!(matches!(
            TiltReading::parse(&bad, &p),
            Err(ProtocolError::BadChecksum { .. })
        ));
        assert!(matches!(
            TiltReading::parse(frame("TLT,+1.0x,+2.0,+20.0,00").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            TiltReading::parse(frame("TLT,+1.0,+2.0,+20.0").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            TiltReading::parse(frame("TLT,+1900.00,+2.0,+20.0,00").as_bytes(), &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            TiltReading::parse(frame("TLT,+1.0,+2.0,+99.0,00").as_bytes(), &p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            TiltReading::parse(frame("TLT,+1.0,+2.0,+20.0,0G").as_bytes(), &p),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            TiltReading::parse(frame("FLX,+1.0,+2.0,+20.0,00").as_bytes(), &p),
            Err(ProtocolError::Mismatch(_))
        ));
        assert_eq!(
            TiltReading::parse(encode_error(3).as_bytes(), &p),
            Err(ProtocolError::DeviceError { code: 3 })
        );
    }

    #[test]
    fn flags_checked() {
        let p = InclinometerProfile::default();
        let r = TiltReading {
            x_arcsec: 1800.0,
            y_arcsec: 2.0,
            temperature_c: 20.0,
            status: STATUS_X_RANGE,
        };
        let parsed = TiltReading::parse(r.encode().as_bytes(), &p).unwrap();
        assert!(matches!(
            parsed.checked(&p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        let r = TiltReading {
            status: STATUS_Y_RANGE,
            ..r
        };
        assert!(matches!(
            r.checked(&p),
            Err(ProtocolError::OutOfRange { .. })
        ));
        let r = TiltReading {
            status: STATUS_FAULT,
            ..r
        };
        assert!(matches!(
            r.checked(&p),
            Err(ProtocolError::DeviceError { .. })
        ));
        let r = TiltReading { status: 0, ..r };
        assert!(r.checked(&p).is_ok());
    }

    #[test]
    fn the_described_protocol_is_the_documented_one() {
        let p = InclinometerProfile::default();
        let codec = p.codec().unwrap();
        assert_eq!(codec.request(READ, &[]).unwrap(), encode_query().as_bytes());
        let r = TiltReading {
            x_arcsec: -1234.5,
            y_arcsec: 0.25,
            temperature_c: -3.5,
            status: STATUS_Y_RANGE,
        };
        let reply = codec.reply(READ, r.encode().as_bytes()).unwrap();
        assert_eq!(reply.required("x").unwrap(), -1234.5);
        assert_eq!(reply.required("y").unwrap(), 0.25);
        assert_eq!(reply.required("temperature").unwrap(), -3.5);
        assert_eq!(reply.required("status").unwrap(), f64::from(STATUS_Y_RANGE));
        let fields: Vec<(&str, String)> = reply
            .fields()
            .iter()
            .map(|(k, v)| (k.as_str(), v.clone()))
            .collect();
        assert_eq!(
            codec.encode_reply(READ, &fields).unwrap(),
            r.encode().as_bytes()
        );
    }

    #[test]
    fn toml_override() {
        let p: InclinometerProfile =
            toml::from_str("range_arcsec = 3600.0\n[serial]\nbaud = 38400\n").unwrap();
        assert_eq!(p.range_arcsec, 3600.0);
        assert_eq!(p.serial.baud, 38400);
        assert!(toml::from_str::<InclinometerProfile>("range = 1.0\n").is_err());
    }
}
