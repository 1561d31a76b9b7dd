//! The line framing shared by the ASCII devices (inclinometer, fluxgate electronics, mark
//! detector): `$BODY*HH\r\n`, HH the XOR of the body's bytes in two upper-case hex digits,
//! plus the identity query and the error reply every ASCII device understands.

use crate::error::{ProtocolError, garbled};

/// Device error code: the command is unknown.
pub const ERR_UNKNOWN_COMMAND: u8 = 1;
/// Device error code: an argument is missing or out of range.
pub const ERR_BAD_ARGUMENT: u8 = 2;
/// Device error code: the device is busy (an acquisition is running).
pub const ERR_BUSY: u8 = 3;
/// Device error code: hardware fault.
pub const ERR_HARDWARE: u8 = 4;
/// Device error code: the request's checksum was wrong.
pub const ERR_CHECKSUM: u8 = 5;

/// Longest line (bytes, terminator included) any ASCII device sends or accepts.
pub const MAX_LINE: usize = 128;

/// The meaning of a device error code.
pub fn device_error_text(code: u8) -> &'static str {
    match code {
        ERR_UNKNOWN_COMMAND => "unknown command",
        ERR_BAD_ARGUMENT => "bad argument",
        ERR_BUSY => "busy",
        ERR_HARDWARE => "hardware fault",
        ERR_CHECKSUM => "request checksum wrong",
        _ => "undocumented code",
    }
}

/// XOR of all bytes.
pub fn checksum(body: &[u8]) -> u8 {
    body.iter().fold(0, |a, b| a ^ b)
}

/// Frames a body: `$BODY*HH\r\n`.
pub fn frame(body: &str) -> String {
    format!("${body}*{:02X}\r\n", checksum(body.as_bytes()))
}

/// Checks a line's framing and checksum and returns its body.
pub fn unframe(line: &[u8]) -> Result<&str, ProtocolError> {
    const WHAT: &str = "ASCII line";
    if line.len() > MAX_LINE {
        return Err(garbled(
            WHAT,
            format!("{} bytes, longest is {MAX_LINE}", line.len()),
        ));
    }
    let Some(rest) = line.strip_suffix(b"\r\n") else {
        if line.ends_with(b"\n") {
            return Err(garbled(WHAT, "terminated by LF without CR"));
        }
        return Err(ProtocolError::Truncated {
            what: WHAT,
            needed: line.len() + 2,
            got: line.len(),
        });
    };
    let Some(rest) = rest.strip_prefix(b"$") else {
        return Err(garbled(
            WHAT,
            format!("does not start with '$': {}", show(line)),
        ));
    };
    let Some(star) = rest.iter().rposition(|&b| b == b'*') else {
        return Err(garbled(
            WHAT,
            format!("no '*' before the checksum: {}", show(line)),
        ));
    };
    let (body, cs) = (&rest[..star], &rest[star + 1..]);
    if cs.len() != 2 {
        return Err(garbled(
            WHAT,
            format!("checksum of {} characters: {}", cs.len(), show(line)),
        ));
    }
    let got = std::str::from_utf8(cs)
        .ok()
        .filter(|s| {
            s.bytes()
                .all(|b| b.is_ascii_digit() || (b'A'..=b'F').contains(&b))
        })
        .and_then(|s| u8::from_str_radix(s, 16).ok())
        .ok_or_else(|| {
            garbled(
                WHAT,
                format!("checksum not two upper-case hex digits: {}", show(line)),
            )
        })?;
    if let Some(&b) = body
        .iter()
        .find(|&&b| !(0x20..0x7F).contains(&b) || b == b'$' || b == b'*')
    {
        return Err(garbled(
            WHAT,
            format!("byte {b:#04x} in the body: {}", show(line)),
        ));
    }
    let computed = checksum(body);
    if got != computed {
        return Err(ProtocolError::BadChecksum {
            got: got.into(),
            computed: computed.into(),
        });
    }
    // The body is printable ASCII, checked above.
    Ok(std::str::from_utf8(body).expect("ASCII body"))
}

/// Unframes a reply and splits it into fields after checking its tag (the first field);
/// `$ERR,<code>` becomes `ProtocolError::DeviceError`.
pub fn reply_fields<'a>(
    line: &'a [u8],
    tag: &str,
    count: usize,
) -> Result<Vec<&'a str>, ProtocolError> {
    let body = unframe(line)?;
    let fields: Vec<&str> = body.split(',').collect();
    if fields[0] == "ERR" {
        return match fields.as_slice() {
            [_, code] => Err(ProtocolError::DeviceError {
                code: parse_num("error code", code)?,
            }),
            _ => Err(garbled("error reply", body.to_string())),
        };
    }
    if fields[0] != tag {
        return Err(ProtocolError::Mismatch(format!(
            "reply '{}' to a '{tag}' request",
            fields[0]
        )));
    }
    if fields.len() != count + 1 {
        return Err(garbled(
            "reply",
            format!("'{body}' has {} fields, expected {count}", fields.len() - 1),
        ));
    }
    Ok(fields[1..].to_vec())
}

/// The error reply line `$ERR,<code>*HH\r\n`.
pub fn encode_error(code: u8) -> String {
    frame(&format!("ERR,{code}"))
}

/// Device identity, answered to `$IDN?`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Model name.
    pub model: String,
    /// Firmware version.
    pub firmware: String,
    /// Serial number.
    pub serial: String,
}

/// The identity query `$IDN?*7C\r\n`.
pub fn encode_identity_query() -> String {
    frame("IDN?")
}

impl Identity {
    /// The identity reply `$IDN,<model>,<firmware>,<serial>*HH\r\n`.
    pub fn encode(&self) -> String {
        frame(&format!(
            "IDN,{},{},{}",
            self.model, self.firmware, self.serial
        ))
    }

    /// Parses an identity reply.
    pub fn parse(line: &[u8]) -> Result<Self, ProtocolError> {
        let f = reply_fields(line, "IDN", 3)?;
        if f.iter().any(|s| s.is_empty()) {
            return Err(garbled("identity reply", "empty field"));
        }
        Ok(Self {
            model: f[0].to_string(),
            firmware: f[1].to_string(),
            serial: f[2].to_string(),
        })
    }
}

/// Parses a number field, naming it in the error.
pub(crate) fn parse_num<T: std::str::FromStr>(
    what: &'static str,
    s: &str,
) -> Result<T, ProtocolError> {
    // Rust's parsers accept forms like "inf" or "+nan" that no device sends; insist on digits.
    let ok = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_digit() || b == b'.' || b == b'+' || b == b'-')
        && s.bytes().any(|b| b.is_ascii_digit());
    ok.then(|| s.parse().ok())
        .flatten()
        .ok_or_else(|| garbled(what, format!("not a number: '{s}'")))
}

/// Parses a two-digit upper-case hex status byte.
pub(crate) fn parse_hex2(what: &'static str, s: &str) -> Result<u8, ProtocolError> {
    if s.len() != 2
        || !s
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'A'..=b'F').contains(&b))
    {
        return Err(garbled(what, format!("not two hex digits: '{s}'")));
    }
    u8::from_str_radix(s, 16).map_err(|_| garbled(what, s.to_string()))
}

/// Returns `v` if it is within [min, max], else an out-of-range error naming `quantity`.
pub fn in_range(quantity: &'static str, v: f64, min: f64, max: f64) -> Result<f64, ProtocolError> {
    if (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(ProtocolError::OutOfRange {
            quantity,
            value: v,
            min,
            max,
        })
    }
}

/// Parses a request line (device side) into its command and arguments.
pub fn parse_request(line: &[u8]) -> Result<(String, Vec<String>), ProtocolError> {
    let body = unframe(line)?;
    let mut it = body.split(',');
    let cmd = it.next().unwrap_or_default().to_string();
    if cmd.is_empty() {
        return Err(garbled("request", "empty command"));
    }
    Ok((cmd, it.map(str::to_string).collect()))
}

fn show(line: &[u8]) -> String {
    String::from_utf8_lossy(line).escape_debug().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_examples() {
        assert_eq!(frame("TLT?"), "$TLT?*73\r\n");
        assert_eq!(encode_identity_query(), "$IDN?*7C\r\n");
        assert_eq!(unframe(b"$TLT?*73\r\n").unwrap(), "TLT?");
    }

    #[test]
    fn unframe_rejections() {
        assert!(matches!(
            unframe(b"$TLT?*73"),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            unframe(b"$TLT?*7"),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            unframe(b"$TLT?*73\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            unframe(b"TLT?*73\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            unframe(b"$TLT?73\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            unframe(b"$TLT?*7\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            unframe(b"$TLT?*7g\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            unframe(b"$TLT?*7f\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            unframe(b"$T\x01T?*73\r\n"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert_eq!(
            unframe(b"$TLT?*74\r\n"),
            Err(ProtocolError::BadChecksum {
                got: 0x74,
                computed: 0x73
            })
        );
        let long = frame(&"A".repeat(200));
        assert!(matches!(
            unframe(long.as_bytes()),
            Err(ProtocolError::Garbled { .. })
        ));
    }

    #[test]
    fn reply_fields_and_errors() {
        assert_eq!(
            reply_fields(frame("X,1,2").as_bytes(), "X", 2).unwrap(),
            vec!["1", "2"]
        );
        assert_eq!(
            reply_fields(encode_error(ERR_BUSY).as_bytes(), "X", 2),
            Err(ProtocolError::DeviceError { code: ERR_BUSY })
        );
        assert!(matches!(
            reply_fields(frame("ERR").as_bytes(), "X", 2),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            reply_fields(frame("Y,1,2").as_bytes(), "X", 2),
            Err(ProtocolError::Mismatch(_))
        ));
        assert!(matches!(
            reply_fields(frame("X,1").as_bytes(), "X", 2),
            Err(ProtocolError::Garbled { .. })
        ));
    }

    #[test]
    fn identity_round_trip() {
        let id = Identity {
            model: "DFX-TLT2".into(),
            firmware: "1.03".into(),
            serial: "0001".into(),
        };
        assert_eq!(id.encode(), frame("IDN,DFX-TLT2,1.03,0001"));
        assert_eq!(Identity::parse(id.encode().as_bytes()).unwrap(), id);
        assert!(Identity::parse(frame("IDN,a,,c").as_bytes()).is_err());
    }

    #[test]
    fn numbers_are_strict() {
        assert_eq!(parse_num::<f64>("x", "+12.5").unwrap(), 12.5);
        assert!(parse_num::<f64>("x", "inf").is_err());
        assert!(parse_num::<f64>("x", "nan").is_err());
        assert!(parse_num::<f64>("x", "").is_err());
        assert!(parse_num::<f64>("x", "1e3").is_err());
        assert!(parse_num::<u16>("x", "70000").is_err());
        assert_eq!(parse_hex2("s", "0A").unwrap(), 10);
        assert!(parse_hex2("s", "a").is_err());
        assert!(parse_hex2("s", "0a").is_err());
    }

    #[test]
    fn requests_parse() {
        assert_eq!(
            parse_request(frame("AVG,50").as_bytes()).unwrap(),
            ("AVG".to_string(), vec!["50".to_string()])
        );
        assert!(parse_request(frame("").as_bytes()).is_err());
    }
}
