//! The scalar magnetometer's protocol: the instrument streams one line per sample, unasked,
//! and the line is described by template (`line::LineProtocol`'s `stream`).
//!
//! The built-in description ([`default_line`]) is the GSM-90-style line
//! `YYYYMMDD HHMMSS.S FFFFF.FF QQ\r\n` (31 bytes): the UTC date and time of the sample (to a
//! tenth of a second), the total field in nT (`%8.2f`) and the signal quality 00..=99 (99
//! best). Lines carry no checksum.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{ProtocolError, garbled};
use crate::line::{
    Conversion, Framing, LineCodec, LineProtocol, NumberFormat, Stream, TemplateError,
};
use crate::serial::SerialSettings;

/// The length of a built-in line without CR LF.
pub const LINE_LEN: usize = 29;

/// The stream fields a scalar magnetometer's line must have: the sample time and the field.
pub const STREAM_FIELDS: &[&str] = &["time", "field"];

/// The settings of the scalar magnetometer's stream and the range of plausible values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScalarProfile {
    /// Serial line.
    pub serial: SerialSettings,
    /// Seconds between samples (the instrument's cycle, set on the instrument).
    pub interval_s: f64,
    /// Lowest plausible field (nT).
    pub min_nt: f64,
    /// Highest plausible field (nT).
    pub max_nt: f64,
    /// Lowest signal quality of a usable sample.
    pub min_quality: u8,
    /// The line protocol: a `stream` with the fields `time` (a `datetime`, or a
    /// `time_of_day` beside a field `date` that is a `date`), `field` (nT after conversion)
    /// and optionally `quality` (0..=99).
    pub line: LineProtocol,
}

impl Default for ScalarProfile {
    fn default() -> Self {
        Self {
            serial: SerialSettings::ascii(),
            interval_s: 1.0,
            min_nt: 15_000.0,
            max_nt: 80_000.0,
            min_quality: 50,
            line: default_line(),
        }
    }
}

/// Returns the GSM-90-style stream as a line description.
pub fn default_line() -> LineProtocol {
    LineProtocol {
        framing: Framing::default(),
        stream: Some(Stream {
            // The field is right-aligned in 8 characters: spaces, then digits; a space among
            // the digits is refused by the decimal reading.
            reply: r"^(?P<date>[0-9]{8}) (?P<time>[0-9]{6}\.[0-9]) (?P<field>[ 0-9]{4}[0-9]\.[0-9]{2}) (?P<quality>[0-9]{2})$".into(),
            reply_format: Some("{date} {time} {field:8.2} {quality:02}".into()),
        }),
        fields: BTreeMap::from([
            (
                "date".to_string(),
                Conversion::time(NumberFormat::Date, "%Y%m%d"),
            ),
            (
                "time".to_string(),
                Conversion::time(NumberFormat::TimeOfDay, "%H%M%S.%1f"),
            ),
            (
                "quality".to_string(),
                Conversion::plain(NumberFormat::Integer),
            ),
        ]),
        ..LineProtocol::default()
    }
}

impl ScalarProfile {
    /// Compiles the line description and checks it has what a scalar magnetometer needs.
    pub fn stream(&self) -> Result<ScalarStream, TemplateError> {
        ScalarStream::new(self)
    }
}

/// One sample of the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarSample {
    /// Sample time, Unix milliseconds (UTC).
    pub unix_ms: i64,
    /// Total field (nT).
    pub field_nt: f64,
    /// Signal quality 0..=99, if the line carries one.
    pub quality: Option<u8>,
}

impl ScalarSample {
    /// Returns this sample, or an error if its signal quality is below the profile's minimum.
    pub fn checked(self, profile: &ScalarProfile) -> Result<Self, ProtocolError> {
        match self.quality {
            Some(q) if q < profile.min_quality => Err(ProtocolError::OutOfRange {
                quantity: "scalar signal quality",
                value: f64::from(q),
                min: f64::from(profile.min_quality),
                max: 99.0,
            }),
            _ => Ok(self),
        }
    }
}

/// A scalar magnetometer's stream description, checked and compiled, with its profile's
/// plausible range: decodes the lines (client side) and writes them (device side).
#[derive(Debug, Clone)]
pub struct ScalarStream {
    codec: LineCodec,
    profile: ScalarProfile,
    /// Whether the sample time is a time of day added to a date field.
    time_of_day: bool,
}

impl ScalarStream {
    /// Compiles the profile's line description and checks the fields a scalar magnetometer
    /// needs; the error names the key within the description.
    pub fn new(profile: &ScalarProfile) -> Result<Self, TemplateError> {
        let codec = profile.line.compile()?;
        codec.require_stream(STREAM_FIELDS)?;
        let bad = |key: &str, reason: &str| Err(TemplateError::new(key, reason));
        let time_of_day = match codec.conversion("time").number {
            NumberFormat::DateTime => false,
            NumberFormat::TimeOfDay => {
                codec.require_stream(&["date"])?;
                if codec.conversion("date").number != NumberFormat::Date {
                    return bad(
                        "fields.date.number",
                        "must be \"date\": the time field is a time of day",
                    );
                }
                true
            }
            _ => {
                return bad(
                    "fields.time.number",
                    "the sample time must be a \"datetime\", or a \"time_of_day\" beside a \"date\" field",
                );
            }
        };
        for name in ["field", "quality"] {
            if codec.conversion(name).number.is_time() {
                return bad(
                    &format!("fields.{name}.number"),
                    "must be a number (decimal, integer or hex)",
                );
            }
        }
        Ok(Self {
            codec,
            profile: profile.clone(),
            time_of_day,
        })
    }

    /// Returns the compiled line description.
    pub fn codec(&self) -> &LineCodec {
        &self.codec
    }

    /// Returns the profile the stream was compiled from.
    pub fn profile(&self) -> &ScalarProfile {
        &self.profile
    }

    /// Decodes one line: `Truncated` for a line cut short, `Garbled` for one not in the
    /// described layout or naming no time, `OutOfRange` for a field outside the profile's
    /// plausible range or a quality beyond 0..=99 (a quality below the minimum is refused by
    /// [`ScalarSample::checked`]).
    pub fn decode(&self, line: &[u8]) -> Result<ScalarSample, ProtocolError> {
        let reply = self.codec.stream_line(line)?;
        let time = |name: &str| {
            reply
                .time_ms(name)?
                .ok_or_else(|| garbled("stream line", format!("no field {name}")))
        };
        let mut unix_ms = time("time")?;
        if self.time_of_day {
            unix_ms += time("date")?;
        }
        let field_nt = crate::ascii::in_range(
            "scalar field (nT)",
            reply.required("field")?,
            self.profile.min_nt,
            self.profile.max_nt,
        )?;
        let quality = match reply.number("quality")? {
            None => None,
            Some(q) => {
                crate::ascii::in_range("scalar signal quality", q, 0.0, 99.0)?;
                Some(q.round() as u8)
            }
        };
        Ok(ScalarSample {
            unix_ms,
            field_nt,
            quality,
        })
    }

    /// Device side: the line of a sample, written as the description's `stream.reply_format`
    /// says (a sample without a quality is written with 99).
    pub fn encode(&self, sample: &ScalarSample) -> Result<Vec<u8>, ProtocolError> {
        let t = sample.unix_ms as f64;
        let fields = [
            ("date", t),
            ("time", t),
            ("field", sample.field_nt),
            ("quality", f64::from(sample.quality.unwrap_or(99).min(99))),
        ];
        self.codec.write_stream(&fields).ok_or_else(|| {
            garbled(
                "scalar line",
                format!(
                    "the description cannot write F = {} nT (no stream.reply_format, or a line it writes does not match stream.reply)",
                    sample.field_nt
                ),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const T: i64 = 1_797_063_330_500; // 2026-12-12 08:15:30.5

    /// The fixed GSM-90 layout as it was written by hand before the stream was described by
    /// template: the reference the built-in description must equal, byte for byte.
    fn reference_encode(s: &ScalarSample) -> String {
        let t = crate::civil::utc_datetime(s.unix_ms);
        format!(
            "{:04}{:02}{:02} {:02}{:02}{:02}.{} {:8.2} {:02}\r\n",
            t.year(),
            t.month(),
            t.day(),
            t.hour(),
            t.minute(),
            t.second(),
            t.millisecond() / 100,
            s.field_nt,
            s.quality.unwrap_or(99).min(99)
        )
    }

    /// The hand-written parser of the fixed layout, as it was: the reference of the errors.
    fn reference_parse(
        line: &[u8],
        profile: &ScalarProfile,
    ) -> Result<ScalarSample, ProtocolError> {
        const WHAT: &str = "scalar line";
        let truncated = ProtocolError::Truncated {
            what: WHAT,
            needed: LINE_LEN + 2,
            got: line.len(),
        };
        let Some(body) = line.strip_suffix(b"\r\n") else {
            return Err(truncated);
        };
        if body.len() < LINE_LEN {
            return Err(truncated);
        }
        let text = std::str::from_utf8(body)
            .ok()
            .filter(|t| t.len() == LINE_LEN && t.is_ascii())
            .ok_or_else(|| garbled(WHAT, "length"))?;
        let b = text.as_bytes();
        let digits = |r: std::ops::Range<usize>| -> Result<u32, ProtocolError> {
            let s = &text[r];
            if s.bytes().all(|c| c.is_ascii_digit()) {
                Ok(s.parse().expect("digits"))
            } else {
                Err(garbled(WHAT, "digits"))
            }
        };
        if b[8] != b' ' || b[15] != b'.' || b[17] != b' ' || b[26] != b' ' {
            return Err(garbled(WHAT, "separators"));
        }
        let unix_ms = crate::civil::unix_ms_of_fields(
            digits(0..4)?,
            digits(4..6)?,
            digits(6..8)?,
            digits(9..11)?,
            digits(11..13)?,
            digits(13..15)?,
            digits(16..17)? * 100,
        )
        .ok_or_else(|| garbled(WHAT, "no such time"))?;
        let f = text[18..26].trim_start();
        let ok = f.len() >= 4
            && f.as_bytes()[f.len() - 3] == b'.'
            && f.bytes().filter(|c| *c != b'.').all(|c| c.is_ascii_digit());
        if !ok {
            return Err(garbled(WHAT, "field"));
        }
        let field_nt: f64 = f.parse().map_err(|_| garbled(WHAT, "field"))?;
        crate::ascii::in_range(
            "scalar field (nT)",
            field_nt,
            profile.min_nt,
            profile.max_nt,
        )?;
        let quality = digits(27..29)? as u8;
        Ok(ScalarSample {
            unix_ms,
            field_nt,
            quality: Some(quality),
        })
    }

    fn same_kind(
        a: &Result<ScalarSample, ProtocolError>,
        b: &Result<ScalarSample, ProtocolError>,
    ) -> bool {
        match (a, b) {
            (Ok(x), Ok(y)) => x == y,
            (Err(x), Err(y)) => std::mem::discriminant(x) == std::mem::discriminant(y),
            _ => false,
        }
    }

    fn stream() -> ScalarStream {
        ScalarProfile::default().stream().unwrap()
    }

    #[test]
    fn exact_line() {
        let st = stream();
        let s = ScalarSample {
            unix_ms: T,
            field_nt: 50012.345,
            quality: Some(99),
        };
        let line = st.encode(&s).unwrap();
        assert_eq!(line, b"20261212 081530.5 50012.35 99\r\n");
        assert_eq!(line.len(), LINE_LEN + 2);
        let back = st.decode(&line).unwrap();
        assert_eq!(back.unix_ms, T);
        assert_eq!(back.field_nt, 50012.35);
        assert_eq!(back.quality, Some(99));
        let low = ScalarSample {
            field_nt: 9876.5,
            ..s
        };
        assert_eq!(
            st.encode(&low).unwrap(),
            b"20261212 081530.5  9876.50 99\r\n"
        );
    }

    #[test]
    fn rejections() {
        let p = ScalarProfile::default();
        let st = stream();
        let bad = |l: &str| st.decode(l.as_bytes());
        type Expected = fn(&ProtocolError) -> bool;
        let cases: &[(&str, Expected)] = &[
            ("20261212 081530.5 50012.35 99", |e| {
                matches!(e, ProtocolError::Truncated { .. })
            }),
            ("20261212 081530.5 50012\r\n", |e| {
                matches!(e, ProtocolError::Truncated { .. })
            }),
            ("20261212 081530.5 50012.35 999\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261312 081530.5 50012.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20250229 081530.5 50012.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212 081560.5 50012.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212-081530.5 50012.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212 081530.5 5001x.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212 081530.5 500123.5 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212 081530.5 -5001.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212 081530.5 5 012.35 99\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("20261212 081530.5  9876.50 99\r\n", |e| {
                matches!(e, ProtocolError::OutOfRange { .. })
            }),
            ("20261212 081530.5 50012.35 9x\r\n", |e| {
                matches!(e, ProtocolError::Garbled { .. })
            }),
            ("\u{1}\u{2}garbage\r\n", |e| {
                matches!(e, ProtocolError::Truncated { .. })
            }),
        ];
        for (line, expected) in cases {
            let got = bad(line);
            assert!(matches!(&got, Err(e) if expected(e)), "{line:?}: {got:?}");
            assert!(
                same_kind(&got, &reference_parse(line.as_bytes(), &p)),
                "{line:?}"
            );
        }
        let poor = bad("20261212 081530.5 50012.35 12\r\n").unwrap();
        assert!(poor.checked(&p).is_err());
    }

    proptest! {
        #[test]
        fn the_built_in_description_writes_and_reads_as_the_fixed_layout_did(
            ms in 946_684_800_000i64..4_102_444_800_000,
            field in 0.0f64..99_999.99,
            quality in 0u8..=99,
        ) {
            let st = stream();
            let s = ScalarSample { unix_ms: ms / 100 * 100, field_nt: field, quality: Some(quality) };
            let line = st.encode(&s).unwrap();
            prop_assert_eq!(String::from_utf8(line.clone()).unwrap(), reference_encode(&s));
            let p = ScalarProfile::default();
            let got = st.decode(&line);
            prop_assert!(same_kind(&got, &reference_parse(&line, &p)), "{:?}", got);
        }

        #[test]
        fn a_damaged_line_is_refused_as_the_fixed_layout_refused_it(
            ms in 946_684_800_000i64..4_102_444_800_000,
            field in 15_000.0f64..80_000.0,
            at in 0usize..31,
            byte in prop_oneof![Just(b' '), Just(b'.'), Just(b'-'), Just(b'+'), Just(b'\r'), 0x30u8..0x3a, any::<u8>()],
            damage in 0u8..4,
        ) {
            let st = stream();
            let s = ScalarSample { unix_ms: ms / 100 * 100, field_nt: field, quality: Some(77) };
            let mut line = st.encode(&s).unwrap();
            match damage {
                0 => line[at] = byte,
                1 => { line.remove(at); }
                2 => line.insert(at, byte),
                _ => line.truncate(at),
            }
            let p = ScalarProfile::default();
            let got = st.decode(&line);
            let want = reference_parse(&line, &p);
            let body = line.strip_suffix(b"\r\n").unwrap_or(&line);
            if body.iter().any(|b| b.is_ascii_control()) {
                // The one difference: the fixed parser took a leading control character of
                // the field for padding (then refused the small value as implausible); a
                // control character is no part of any described line.
                prop_assert!(
                    matches!(got, Err(ProtocolError::Garbled { .. } | ProtocolError::Truncated { .. })) && want.is_err(),
                    "{:?}: {:?} vs {:?}", String::from_utf8_lossy(&line), got, want
                );
            } else {
                prop_assert!(same_kind(&got, &want), "{:?}: {:?} vs {:?}", String::from_utf8_lossy(&line), got, want);
            }
        }
    }

    #[test]
    fn another_magnetometer_described_by_configuration() {
        // A magnetometer streaming an ISO date and time (a `T` between them), then the field
        // in pT, no quality, and an XOR checksum.
        let p: ScalarProfile = toml::from_str(
            r#"
            interval_s = 5.0
            [line]
            framing = { prefix = "", checksum = "xor_hex", checksum_separator = "*", terminator = "\n" }
            [line.stream]
            reply = '^(?P<time>\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}) F=(?P<field>[0-9.]+)$'
            reply_format = "{time} F={field:.3}"
            [line.fields.time]
            number = "datetime"
            format = "%Y-%m-%dT%H:%M:%S.%3f"
            [line.fields.field]
            scale = 0.001
            "#,
        )
        .unwrap();
        let st = p.stream().unwrap();
        let s = ScalarSample {
            unix_ms: T,
            field_nt: 50012.345,
            quality: None,
        };
        let line = st.encode(&s).unwrap();
        let body = "2026-12-12T08:15:30.500 F=50012345.000";
        assert_eq!(
            String::from_utf8(line.clone()).unwrap(),
            format!(
                "{body}*{:02X}\n",
                crate::line::Checksum::XorHex.compute(body.as_bytes())
            )
        );
        let back = st.decode(&line).unwrap();
        assert_eq!(back.unix_ms, T);
        assert!((back.field_nt - 50012.345).abs() < 1e-9);
        assert_eq!(back.quality, None);
        assert!(back.checked(&p).is_ok());
        let mut corrupt = line.clone();
        corrupt[30] = b'9';
        assert!(matches!(
            st.decode(&corrupt),
            Err(ProtocolError::BadChecksum { .. })
        ));
    }

    #[test]
    fn what_a_scalar_stream_needs_is_checked_by_key() {
        let with = |edit: &dyn Fn(&mut LineProtocol)| {
            let mut p = ScalarProfile::default();
            edit(&mut p.line);
            p.stream().unwrap_err()
        };
        let e = with(&|l| l.stream = None);
        assert_eq!(e.key, "stream");
        let e = with(&|l| {
            let stream = l.stream.as_mut().unwrap();
            stream.reply = "^(?P<date>.{8}) (?P<time>.*)$".into();
            stream.reply_format = None;
        });
        assert_eq!(e.key, "stream.reply");
        assert!(e.reason.contains("`field`"), "{e}");
        let e = with(&|l| {
            l.fields
                .insert("time".into(), Conversion::plain(NumberFormat::Decimal));
        });
        assert_eq!(e.key, "fields.time.number");
        let e = with(&|l| {
            l.fields.insert(
                "date".into(),
                Conversion::time(NumberFormat::DateTime, "%Y%m%dT%H%M%S"),
            );
        });
        assert_eq!(e.key, "fields.date.number");
        let e = with(&|l| {
            l.fields.insert(
                "time".into(),
                Conversion::time(NumberFormat::TimeOfDay, "%H%M"),
            );
        });
        assert_eq!(e.key, "fields.time.format");
        assert!(e.reason.contains("no %S"), "{e}");
        let e = with(&|l| {
            l.fields.insert(
                "quality".into(),
                Conversion::time(NumberFormat::Date, "%Y%m%d"),
            );
            l.stream.as_mut().unwrap().reply_format = None;
        });
        assert_eq!(e.key, "fields.quality.number");
        let e = with(&|l| {
            l.stream.as_mut().unwrap().reply_format = Some("{date} {time:8} {field}".into());
        });
        assert_eq!(e.key, "stream.reply_format");
        assert!(e.reason.contains("layout"), "{e}");
    }

    /// The TOML blocks of `docs/devices.md` that follow `after`, each as the profile table
    /// `[devices.scalar.profile]`.
    fn documented_profile(after: &str) -> toml::Table {
        let doc = include_str!("../../../docs/devices.md");
        let from = doc.find(after).expect("the passage is in docs/devices.md");
        let block = doc[from..].split("```toml\n").nth(1).unwrap();
        let block = &block[..block.find("```").unwrap()];
        let table: toml::Table = toml::from_str(block).unwrap();
        table["devices"]["scalar"]["profile"]
            .as_table()
            .unwrap()
            .clone()
    }

    #[test]
    fn the_documented_descriptions_are_the_built_in_one_and_a_working_one() {
        let built_in = documented_profile("The stream is the built-in line description");
        let line: LineProtocol = built_in["line"].clone().try_into().unwrap();
        assert_eq!(line, default_line());
        let other: ScalarProfile = documented_profile("Datasheet of an example: every 2 s")
            .try_into()
            .unwrap();
        let body = "F=50012.345 2026-12-12T08:15:30.50 Q=97";
        let cs = crate::line::Checksum::XorHex.compute(body.as_bytes());
        let line = format!("{body}*{cs:02X}\r\n");
        let s = other.stream().unwrap().decode(line.as_bytes()).unwrap();
        assert_eq!((s.unix_ms, s.field_nt, s.quality), (T, 50012.345, Some(97)));
        assert_eq!(other.interval_s, 2.0);
    }
}
