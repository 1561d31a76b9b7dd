//! Line protocols described by template: a serial or TCP device that exchanges text lines is
//! described by its framing (prefix, checksum, terminator), a request template per command
//! with `{placeholder}`s, a reply pattern per command (a regular expression with named
//! fields), the conversion of each field to a number, an error reply pattern and timing.
//!
//! [`LineProtocol`] is the description as it is written in a profile (plain serde data);
//! [`LineCodec`] is the description checked and compiled, which encodes requests and decodes
//! replies on the client side and decodes requests and encodes replies on the device side.
//! The project's own `$BODY*HH` devices are instances of it (`dollar_star`), byte for byte.

use std::collections::BTreeMap;
use std::fmt;

use regex::Regex;
use serde::{Deserialize, Serialize};

use crate::error::{ProtocolError, garbled};

/// Longest line (bytes, terminator included) a described device may send.
pub const MAX_LINE: usize = 512;

/// How a line's integrity is checked: the checksum is computed over the body (the bytes
/// between the prefix and the checksum separator) and written in upper-case hex digits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Checksum {
    /// No checksum.
    None,
    /// XOR of the body's bytes, two hex digits (NMEA 0183 style).
    XorHex,
    /// Sum of the body's bytes modulo 256, two hex digits.
    SumHex,
    /// CRC-16/MODBUS of the body (polynomial 0x8005 reflected, initial value 0xFFFF), four hex
    /// digits.
    Crc16ModbusHex,
    /// CRC-16/XMODEM of the body (polynomial 0x1021, initial value 0, not reflected), four hex
    /// digits.
    Crc16XmodemHex,
}

impl Checksum {
    /// Returns the number of hex digits the checksum takes on the line.
    pub fn digits(self) -> usize {
        match self {
            Self::None => 0,
            Self::XorHex | Self::SumHex => 2,
            Self::Crc16ModbusHex | Self::Crc16XmodemHex => 4,
        }
    }

    /// Returns the checksum of `body`.
    pub fn compute(self, body: &[u8]) -> u16 {
        match self {
            Self::None => 0,
            Self::XorHex => u16::from(body.iter().fold(0u8, |a, b| a ^ b)),
            Self::SumHex => u16::from(body.iter().fold(0u8, |a, b| a.wrapping_add(*b))),
            Self::Crc16ModbusHex => crate::modbus::crc16(body),
            Self::Crc16XmodemHex => crc16_xmodem(body),
        }
    }

    fn text(self, body: &[u8]) -> String {
        match self.digits() {
            0 => String::new(),
            2 => format!("{:02X}", self.compute(body)),
            _ => format!("{:04X}", self.compute(body)),
        }
    }
}

/// Returns the CRC-16/XMODEM of `data` (check value 0x31C3 for "123456789").
pub fn crc16_xmodem(data: &[u8]) -> u16 {
    data.iter().fold(0u16, |mut crc, &b| {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
        crc
    })
}

/// The framing of every line of a device, requests and replies alike:
/// `{prefix}{body}{checksum_separator}{checksum}{terminator}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Framing {
    /// Text before the body (`"$"`; may be empty).
    pub prefix: String,
    /// The checksum over the body.
    pub checksum: Checksum,
    /// Text between the body and the checksum (`"*"`; may be empty).
    pub checksum_separator: String,
    /// The line terminator (`"\r\n"`, `"\n"`, `"\r"`).
    pub terminator: String,
}

impl Default for Framing {
    fn default() -> Self {
        Self {
            prefix: String::new(),
            checksum: Checksum::None,
            checksum_separator: String::new(),
            terminator: "\r\n".into(),
        }
    }
}

/// One command of a device: the request sent and the pattern its reply must match.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Exchange {
    /// The request body, `{name}` standing for a value the driver supplies (`{{` and `}}`
    /// for literal braces).
    pub request: String,
    /// The reply body's pattern, a regular expression matched against the whole body; its
    /// named groups `(?P<name>…)` are the reply's fields.
    pub reply: String,
    /// The reply body as a device writes it, `{name}` standing for a field; only a device
    /// (the simulator) needs it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply_format: Option<String>,
}

impl Default for Exchange {
    fn default() -> Self {
        Self {
            request: String::new(),
            reply: "^$".into(),
            reply_format: None,
        }
    }
}

/// How a field's text becomes a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NumberFormat {
    /// A decimal number: optional sign, digits with an optional fraction, optional exponent
    /// (`+12.35`, `-1.234E-03`); never `inf` or `nan`.
    Decimal,
    /// An integer with optional sign.
    Integer,
    /// Hexadecimal digits of either case, without a `0x` prefix.
    Hex,
}

/// The conversion of one reply field: physical = number × scale + offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Conversion {
    /// How the text is read.
    pub number: NumberFormat,
    /// Factor applied to the number.
    pub scale: f64,
    /// Added after scaling.
    pub offset: f64,
}

impl Default for Conversion {
    fn default() -> Self {
        Self {
            number: NumberFormat::Decimal,
            scale: 1.0,
            offset: 0.0,
        }
    }
}

impl Conversion {
    /// Returns a conversion of `number` text without scaling.
    pub fn plain(number: NumberFormat) -> Self {
        Self {
            number,
            ..Self::default()
        }
    }
}

/// A line protocol as a profile describes it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LineProtocol {
    /// The framing of requests and replies.
    pub framing: Framing,
    /// The identity query; its reply's fields `model`, `firmware` and `serial` (each
    /// optional) make the device's identity. Without it the device has no identity query.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identify: Option<Exchange>,
    /// The commands by name (which names a device kind needs is said by its profile).
    pub commands: BTreeMap<String, Exchange>,
    /// The pattern of the device's error reply, with a `code` field (an integer); a reply
    /// matching it is the device reporting an error, whatever was asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_reply: Option<String>,
    /// The conversion of each numeric field by name; a field not listed is a plain decimal.
    pub fields: BTreeMap<String, Conversion>,
    /// Silence the device needs after a reply before it accepts the next request, ms.
    pub gap_ms: u64,
}

/// The framing of the project's own ASCII devices: `$BODY*HH\r\n`, HH the XOR of the body.
pub fn dollar_star_framing() -> Framing {
    Framing {
        prefix: "$".into(),
        checksum: Checksum::XorHex,
        checksum_separator: "*".into(),
        terminator: "\r\n".into(),
    }
}

impl LineProtocol {
    /// Returns a description in the `$BODY*HH` framing with the `$IDN?` identity query and
    /// the `$ERR,<code>` error reply every one of the project's own ASCII devices has, and
    /// its one `command`, whose fields listed in `numbers` are read in the formats given
    /// (the others as plain decimals).
    pub fn dollar_star(
        command: &str,
        exchange: Exchange,
        numbers: &[(&str, NumberFormat)],
    ) -> Self {
        Self {
            framing: dollar_star_framing(),
            identify: Some(Exchange {
                request: "IDN?".into(),
                reply: "^IDN,(?P<model>[^,]+),(?P<firmware>[^,]+),(?P<serial>[^,]+)$".into(),
                reply_format: Some("IDN,{model},{firmware},{serial}".into()),
            }),
            commands: BTreeMap::from([(command.to_string(), exchange)]),
            error_reply: Some("^ERR,(?P<code>[0-9]+)$".into()),
            fields: numbers
                .iter()
                .map(|(name, format)| (name.to_string(), Conversion::plain(*format)))
                .collect(),
            gap_ms: 0,
        }
    }

    /// Checks the description and compiles its patterns; the error names the key (relative
    /// to the description) and the problem.
    pub fn compile(&self) -> Result<LineCodec, TemplateError> {
        if self.framing.terminator.is_empty() {
            return Err(TemplateError::new(
                "framing.terminator",
                "must not be empty",
            ));
        }
        if self.framing.checksum != Checksum::None
            && self.framing.checksum_separator.is_empty()
            && self.framing.terminator.is_empty()
        {
            return Err(TemplateError::new(
                "framing.checksum_separator",
                "a checksum needs a separator or a terminator to be found",
            ));
        }
        let compile = |key: String, pattern: &str| {
            Regex::new(pattern).map_err(|e| TemplateError::new(key, regex_message(&e)))
        };
        let mut commands = BTreeMap::new();
        for (name, ex) in &self.commands {
            commands.insert(
                name.clone(),
                CompiledExchange::new(&format!("commands.{name}"), ex, &compile)?,
            );
        }
        let identify = match &self.identify {
            Some(ex) => Some(CompiledExchange::new("identify", ex, &compile)?),
            None => None,
        };
        let error_reply = match &self.error_reply {
            Some(p) => {
                let re = compile("error_reply".into(), p)?;
                if !re.capture_names().flatten().any(|n| n == "code") {
                    return Err(TemplateError::new(
                        "error_reply",
                        "the pattern has no named field `code` (write (?P<code>…))",
                    ));
                }
                Some(re)
            }
            None => None,
        };
        for (name, c) in &self.fields {
            if !(c.scale.is_finite() && c.scale != 0.0) {
                return Err(TemplateError::new(
                    format!("fields.{name}.scale"),
                    "must be a finite non-zero number",
                ));
            }
            if !c.offset.is_finite() {
                return Err(TemplateError::new(
                    format!("fields.{name}.offset"),
                    "must be finite",
                ));
            }
        }
        Ok(LineCodec {
            protocol: self.clone(),
            commands,
            identify,
            error_reply,
        })
    }
}

fn regex_message(e: &regex::Error) -> String {
    // The regex crate's message spans several lines with a caret under the error.
    let text = e.to_string();
    let lines: Vec<&str> = text.lines().map(str::trim_end).collect();
    format!("invalid regular expression: {}", lines.join(" / "))
}

/// A problem of a line protocol description: the key within it, and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TemplateError {
    /// The key path within the description (`commands.read.reply`).
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

impl TemplateError {
    fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for TemplateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.reason)
    }
}

impl std::error::Error for TemplateError {}

/// A piece of a request or reply template.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Piece {
    Text(String),
    Value(String),
}

/// Splits a template into literal text and `{name}` placeholders.
fn parse_template(key: &str, template: &str) -> Result<Vec<Piece>, TemplateError> {
    let mut pieces = Vec::new();
    let mut text = String::new();
    let mut chars = template.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '{' if chars.peek() == Some(&'{') => {
                chars.next();
                text.push('{');
            }
            '}' if chars.peek() == Some(&'}') => {
                chars.next();
                text.push('}');
            }
            '{' => {
                let mut name = String::new();
                loop {
                    match chars.next() {
                        Some('}') => break,
                        Some(c) if c.is_ascii_alphanumeric() || c == '_' => name.push(c),
                        Some(c) => {
                            return Err(TemplateError::new(
                                key,
                                format!(
                                    "character '{c}' in placeholder {{{name}…}} of \"{template}\" (names are letters, digits, _)"
                                ),
                            ));
                        }
                        None => {
                            return Err(TemplateError::new(
                                key,
                                format!("unclosed placeholder {{{name} in \"{template}\""),
                            ));
                        }
                    }
                }
                if name.is_empty() {
                    return Err(TemplateError::new(
                        key,
                        format!("empty placeholder {{}} in \"{template}\""),
                    ));
                }
                if !text.is_empty() {
                    pieces.push(Piece::Text(std::mem::take(&mut text)));
                }
                pieces.push(Piece::Value(name));
            }
            '}' => {
                return Err(TemplateError::new(
                    key,
                    format!("unmatched '}}' in \"{template}\" (write }}}} for a literal one)"),
                ));
            }
            c => text.push(c),
        }
    }
    if !text.is_empty() {
        pieces.push(Piece::Text(text));
    }
    Ok(pieces)
}

fn placeholders(pieces: &[Piece]) -> impl Iterator<Item = &str> {
    pieces.iter().filter_map(|p| match p {
        Piece::Value(n) => Some(n.as_str()),
        Piece::Text(_) => None,
    })
}

fn fill(pieces: &[Piece], values: &[(&str, String)]) -> Result<String, ProtocolError> {
    let mut out = String::new();
    for p in pieces {
        match p {
            Piece::Text(t) => out.push_str(t),
            Piece::Value(name) => {
                let (_, v) = values
                    .iter()
                    .find(|(n, _)| n == name)
                    .ok_or_else(|| garbled("line template", format!("no value for {{{name}}}")))?;
                out.push_str(v);
            }
        }
    }
    Ok(out)
}

#[derive(Debug, Clone)]
struct CompiledExchange {
    key: String,
    request: Vec<Piece>,
    /// The request template as a pattern, for the device side.
    request_pattern: Regex,
    reply: Regex,
    reply_format: Option<Vec<Piece>>,
}

impl CompiledExchange {
    fn new(
        key: &str,
        ex: &Exchange,
        compile: &dyn Fn(String, &str) -> Result<Regex, TemplateError>,
    ) -> Result<Self, TemplateError> {
        let request = parse_template(&format!("{key}.request"), &ex.request)?;
        let mut pattern = String::from("^");
        for p in &request {
            match p {
                Piece::Text(t) => pattern.push_str(&regex::escape(t)),
                Piece::Value(n) => pattern.push_str(&format!("(?P<{n}>.*?)")),
            }
        }
        pattern.push('$');
        let request_pattern = Regex::new(&pattern).map_err(|_| {
            TemplateError::new(
                format!("{key}.request"),
                "a placeholder is used twice".to_string(),
            )
        })?;
        let reply = compile(format!("{key}.reply"), &ex.reply)?;
        let reply_format = match &ex.reply_format {
            Some(f) => {
                let pieces = parse_template(&format!("{key}.reply_format"), f)?;
                let names: Vec<&str> = reply.capture_names().flatten().collect();
                if let Some(n) = placeholders(&pieces).find(|n| !names.contains(n)) {
                    return Err(TemplateError::new(
                        format!("{key}.reply_format"),
                        format!("{{{n}}} is not a field of the reply pattern"),
                    ));
                }
                Some(pieces)
            }
            None => None,
        };
        Ok(Self {
            key: key.to_string(),
            request,
            request_pattern,
            reply,
            reply_format,
        })
    }
}

/// A checked, compiled line protocol: encodes and decodes the lines of one device.
#[derive(Debug, Clone)]
pub struct LineCodec {
    protocol: LineProtocol,
    commands: BTreeMap<String, CompiledExchange>,
    identify: Option<CompiledExchange>,
    error_reply: Option<Regex>,
}

/// The fields of one decoded reply, by name, as text.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    fields: BTreeMap<String, String>,
    conversions: BTreeMap<String, Conversion>,
}

impl Reply {
    /// Returns the text of a field, if the reply has it (an optional group that did not take
    /// part in the match is absent).
    pub fn text(&self, name: &str) -> Option<&str> {
        self.fields.get(name).map(String::as_str)
    }

    /// Returns the physical value of a numeric field, or `None` if the reply has no such field.
    pub fn number(&self, name: &str) -> Result<Option<f64>, ProtocolError> {
        let Some(text) = self.text(name) else {
            return Ok(None);
        };
        let c = self.conversions.get(name).copied().unwrap_or_default();
        let raw = parse_number(c.number, text.trim()).ok_or_else(|| {
            garbled(
                "reply field",
                format!("{name} = '{text}' is not a {}", c.number),
            )
        })?;
        Ok(Some(raw * c.scale + c.offset))
    }

    /// Returns the physical value of a field the reply must have.
    pub fn required(&self, name: &str) -> Result<f64, ProtocolError> {
        self.number(name)?
            .ok_or_else(|| garbled("reply", format!("no field {name}")))
    }

    /// Returns every field, by name.
    pub fn fields(&self) -> &BTreeMap<String, String> {
        &self.fields
    }
}

impl fmt::Display for NumberFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Decimal => "decimal number",
            Self::Integer => "integer",
            Self::Hex => "hex number",
        })
    }
}

/// Reads `text` strictly in `format`.
pub fn parse_number(format: NumberFormat, text: &str) -> Option<f64> {
    let unsigned = text.strip_prefix(['+', '-']).unwrap_or(text);
    match format {
        NumberFormat::Hex => {
            if text.is_empty() || text.len() > 8 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
                return None;
            }
            u32::from_str_radix(text, 16).ok().map(f64::from)
        }
        NumberFormat::Integer => {
            if unsigned.is_empty() || !unsigned.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            text.parse::<i64>().ok().map(|v| v as f64)
        }
        NumberFormat::Decimal => {
            let (mantissa, exponent) = match unsigned.find(['e', 'E']) {
                Some(i) => (&unsigned[..i], Some(&unsigned[i + 1..])),
                None => (unsigned, None),
            };
            let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
            let digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
            let exponent_ok = exponent.is_none_or(|e| {
                let e = e.strip_prefix(['+', '-']).unwrap_or(e);
                !e.is_empty() && digits(e)
            });
            let ok = !(int.is_empty() && frac.is_empty()) && digits(int) && digits(frac);
            if !(ok && exponent_ok) {
                return None;
            }
            text.parse::<f64>().ok().filter(|v| v.is_finite())
        }
    }
}

impl LineCodec {
    /// Returns the description this codec was compiled from.
    pub fn protocol(&self) -> &LineProtocol {
        &self.protocol
    }

    /// Returns whether the description has the named command.
    pub fn has_command(&self, command: &str) -> bool {
        self.commands.contains_key(command)
    }

    /// Returns whether the description has an identity query.
    pub fn has_identify(&self) -> bool {
        self.identify.is_some()
    }

    /// Checks that `command` exists, that its reply pattern has every field of `required`, and
    /// that its request uses only placeholders of `allowed`; a device kind calls this for each
    /// command it uses.
    pub fn require(
        &self,
        command: &str,
        required: &[&str],
        allowed: &[&str],
    ) -> Result<(), TemplateError> {
        let ex = self.commands.get(command).ok_or_else(|| {
            let known: Vec<&str> = self.commands.keys().map(String::as_str).collect();
            TemplateError::new(
                format!("commands.{command}"),
                format!(
                    "missing (this device needs it; described: {})",
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ),
            )
        })?;
        let names: Vec<&str> = ex.reply.capture_names().flatten().collect();
        if let Some(missing) = required.iter().find(|r| !names.contains(r)) {
            return Err(TemplateError::new(
                format!("{}.reply", ex.key),
                format!(
                    "the pattern has no named field `{missing}` (write (?P<{missing}>…); it has: {})",
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ),
            ));
        }
        if let Some(p) = placeholders(&ex.request).find(|p| !allowed.contains(p)) {
            return Err(TemplateError::new(
                format!("{}.request", ex.key),
                format!(
                    "unknown placeholder {{{p}}} (this command knows: {})",
                    if allowed.is_empty() {
                        "none".to_string()
                    } else {
                        allowed.join(", ")
                    }
                ),
            ));
        }
        Ok(())
    }

    /// Frames a body: prefix, body, separator and checksum, terminator.
    pub fn frame(&self, body: &str) -> Vec<u8> {
        let f = &self.protocol.framing;
        let cs = if f.checksum == Checksum::None {
            String::new()
        } else {
            format!(
                "{}{}",
                f.checksum_separator,
                f.checksum.text(body.as_bytes())
            )
        };
        format!("{}{body}{cs}{}", f.prefix, f.terminator).into_bytes()
    }

    /// Returns the framed request of `command`, its placeholders filled from `values`.
    pub fn request(
        &self,
        command: &str,
        values: &[(&str, String)],
    ) -> Result<Vec<u8>, ProtocolError> {
        let ex = self.exchange(command)?;
        Ok(self.frame(&fill(&ex.request, values)?))
    }

    /// Returns the framed identity query, if the description has one.
    pub fn identify_request(&self) -> Option<Vec<u8>> {
        let ex = self.identify.as_ref()?;
        fill(&ex.request, &[]).ok().map(|b| self.frame(&b))
    }

    /// Decodes the reply to `command`: checks framing and checksum, reports a reply matching
    /// the error pattern as the device's error, and returns the fields of the reply pattern.
    pub fn reply(&self, command: &str, line: &[u8]) -> Result<Reply, ProtocolError> {
        let ex = self.exchange(command)?;
        self.decode(ex, line)
    }

    /// Decodes the reply to the identity query.
    pub fn identify_reply(&self, line: &[u8]) -> Result<Reply, ProtocolError> {
        let ex = self
            .identify
            .as_ref()
            .ok_or_else(|| garbled("line template", "no identity query described"))?;
        self.decode(ex, line)
    }

    fn exchange(&self, command: &str) -> Result<&CompiledExchange, ProtocolError> {
        self.commands
            .get(command)
            .ok_or_else(|| garbled("line template", format!("no command {command} described")))
    }

    fn decode(&self, ex: &CompiledExchange, line: &[u8]) -> Result<Reply, ProtocolError> {
        let body = self.unframe(line)?;
        if let Some(err) = &self.error_reply
            && let Some(caps) = err.captures(body)
        {
            let code = caps
                .name("code")
                .and_then(|m| m.as_str().parse::<u8>().ok())
                .ok_or_else(|| garbled("error reply", body.to_string()))?;
            return Err(ProtocolError::DeviceError { code });
        }
        let caps = ex.reply.captures(body).ok_or_else(|| {
            ProtocolError::Mismatch(format!(
                "reply '{body}' does not match {}.reply `{}`",
                ex.key,
                ex.reply.as_str()
            ))
        })?;
        let fields = ex
            .reply
            .capture_names()
            .flatten()
            .filter_map(|n| {
                caps.name(n)
                    .map(|m| (n.to_string(), m.as_str().to_string()))
            })
            .collect();
        Ok(Reply {
            fields,
            conversions: self.protocol.fields.clone(),
        })
    }

    /// Checks a line's terminator, prefix and checksum and returns its body.
    pub fn unframe<'a>(&self, line: &'a [u8]) -> Result<&'a str, ProtocolError> {
        const WHAT: &str = "line";
        let f = &self.protocol.framing;
        if line.len() > MAX_LINE {
            return Err(garbled(
                WHAT,
                format!("{} bytes, longest is {MAX_LINE}", line.len()),
            ));
        }
        let Some(rest) = line.strip_suffix(f.terminator.as_bytes()) else {
            return Err(ProtocolError::Truncated {
                what: WHAT,
                needed: line.len() + f.terminator.len(),
                got: line.len(),
            });
        };
        let Some(rest) = rest.strip_prefix(f.prefix.as_bytes()) else {
            return Err(garbled(
                WHAT,
                format!("does not start with {:?}: {}", f.prefix, show(line)),
            ));
        };
        let body = if f.checksum == Checksum::None {
            rest
        } else {
            let digits = f.checksum.digits();
            let sep = f.checksum_separator.as_bytes();
            let cut = rest.len().checked_sub(digits + sep.len());
            let Some(cut) = cut.filter(|&c| rest[c..].starts_with(sep)) else {
                return Err(garbled(
                    WHAT,
                    format!(
                        "no {:?} and {digits} checksum digits before the terminator: {}",
                        f.checksum_separator,
                        show(line)
                    ),
                ));
            };
            let carried = std::str::from_utf8(&rest[cut + sep.len()..])
                .ok()
                .filter(|s| s.bytes().all(|b| b.is_ascii_hexdigit()))
                .and_then(|s| u16::from_str_radix(s, 16).ok())
                .ok_or_else(|| {
                    garbled(
                        WHAT,
                        format!("checksum not {digits} hex digits: {}", show(line)),
                    )
                })?;
            let body = &rest[..cut];
            let computed = f.checksum.compute(body);
            if carried != computed {
                return Err(ProtocolError::BadChecksum {
                    got: carried,
                    computed,
                });
            }
            body
        };
        std::str::from_utf8(body)
            .ok()
            .filter(|b| b.bytes().all(|c| (0x20..0x7F).contains(&c)))
            .ok_or_else(|| {
                garbled(
                    WHAT,
                    format!("non-printable byte in the body: {}", show(line)),
                )
            })
    }

    /// Device side: decodes a request line into its command name (`identify` for the
    /// identity query) and placeholder values.
    pub fn parse_request(
        &self,
        line: &[u8],
    ) -> Result<(String, BTreeMap<String, String>), ProtocolError> {
        let body = self.unframe(line)?;
        let candidates = self
            .identify
            .iter()
            .map(|ex| ("identify", ex))
            .chain(self.commands.iter().map(|(n, ex)| (n.as_str(), ex)));
        for (name, ex) in candidates {
            if let Some(caps) = ex.request_pattern.captures(body) {
                let values = placeholders(&ex.request)
                    .filter_map(|p| {
                        caps.name(p)
                            .map(|m| (p.to_string(), m.as_str().to_string()))
                    })
                    .collect();
                return Ok((name.to_string(), values));
            }
        }
        Err(garbled(
            "request",
            format!("'{body}' is no described command"),
        ))
    }

    /// Device side: the framed reply to `command` (`identify` for the identity query) from
    /// its `reply_format`, placeholders filled from `values`.
    pub fn encode_reply(
        &self,
        command: &str,
        values: &[(&str, String)],
    ) -> Result<Vec<u8>, ProtocolError> {
        let ex = if command == "identify" {
            self.identify
                .as_ref()
                .ok_or_else(|| garbled("line template", "no identity query described"))?
        } else {
            self.exchange(command)?
        };
        let format = ex.reply_format.as_ref().ok_or_else(|| {
            garbled(
                "line template",
                format!("{}.reply_format is not described", ex.key),
            )
        })?;
        Ok(self.frame(&fill(format, values)?))
    }
}

fn show(line: &[u8]) -> String {
    String::from_utf8_lossy(line).escape_debug().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilt_protocol() -> LineProtocol {
        LineProtocol::dollar_star(
            "read",
            Exchange {
                request: "TLT?".into(),
                reply: "^TLT,(?P<x>[^,]*),(?P<y>[^,]*),(?P<temperature>[^,]*),(?P<status>[^,]*)$"
                    .into(),
                reply_format: Some("TLT,{x},{y},{temperature},{status}".into()),
            },
            &[("status", NumberFormat::Hex)],
        )
    }

    #[test]
    fn checksums_match_their_check_values() {
        // The catalogue's check values for "123456789".
        assert_eq!(Checksum::Crc16ModbusHex.compute(b"123456789"), 0x4B37);
        assert_eq!(Checksum::Crc16XmodemHex.compute(b"123456789"), 0x31C3);
        assert_eq!(Checksum::XorHex.compute(b"TLT?"), 0x73);
        assert_eq!(Checksum::SumHex.compute(b"\x80\x80\x01"), 0x01);
    }

    #[test]
    fn dollar_star_lines_are_byte_for_byte_the_ascii_framing() {
        let c = tilt_protocol().compile().unwrap();
        assert_eq!(c.request("read", &[]).unwrap(), b"$TLT?*73\r\n");
        assert_eq!(c.identify_request().unwrap(), b"$IDN?*7C\r\n");
        let line = crate::ascii::frame("TLT,+0012.35,-0003.20,+21.5,0A");
        let r = c.reply("read", line.as_bytes()).unwrap();
        assert_eq!(r.required("x").unwrap(), 12.35);
        assert_eq!(r.required("y").unwrap(), -3.2);
        assert_eq!(r.required("status").unwrap(), 10.0);
        assert_eq!(r.number("absent").unwrap(), None);
        assert_eq!(
            c.reply("read", crate::ascii::encode_error(3).as_bytes()),
            Err(ProtocolError::DeviceError { code: 3 })
        );
        assert_eq!(
            c.encode_reply(
                "read",
                &[
                    ("x", "+0012.35".into()),
                    ("y", "-0003.20".into()),
                    ("temperature", "+21.5".into()),
                    ("status", "0A".into())
                ]
            )
            .unwrap(),
            line.as_bytes()
        );
        let (cmd, values) = c.parse_request(b"$TLT?*73\r\n").unwrap();
        assert_eq!((cmd.as_str(), values.len()), ("read", 0));
        assert_eq!(c.parse_request(b"$IDN?*7C\r\n").unwrap().0, "identify");
    }

    #[test]
    fn framing_faults_are_told_apart() {
        let c = tilt_protocol().compile().unwrap();
        let bad = |l: &[u8]| c.reply("read", l).unwrap_err();
        assert!(matches!(
            bad(b"$TLT,1,2,3,00*4A"),
            ProtocolError::Truncated { .. }
        ));
        assert!(matches!(
            bad(b"TLT,1,2,3,00*4A\r\n"),
            ProtocolError::Garbled { .. }
        ));
        assert!(matches!(
            bad(b"$TLT,1,2,3,00\r\n"),
            ProtocolError::Garbled { .. }
        ));
        assert!(matches!(
            bad(b"$TLT,1,2,3,00*ZZ\r\n"),
            ProtocolError::Garbled { .. }
        ));
        assert!(matches!(
            bad(b"$TLT,1,2,3,00*00\r\n"),
            ProtocolError::BadChecksum { .. }
        ));
        let other = crate::ascii::frame("MRK,12,00");
        assert!(matches!(bad(other.as_bytes()), ProtocolError::Mismatch(_)));
        let nan = crate::ascii::frame("TLT,nan,2,3,00");
        let r = c.reply("read", nan.as_bytes()).unwrap();
        assert!(matches!(
            r.required("x"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(r.required("status"), Ok(0.0)));
    }

    #[test]
    fn a_datasheet_example_frames_as_written() {
        // docs/devices.md, "An inclinometer with its own protocol".
        let framing = Framing {
            prefix: String::new(),
            checksum: Checksum::Crc16ModbusHex,
            checksum_separator: ";".into(),
            terminator: "\n".into(),
        };
        let c = LineProtocol {
            framing,
            ..LineProtocol::default()
        }
        .compile()
        .unwrap();
        assert_eq!(c.frame("GA"), b"GA;70F2\n");
        assert_eq!(
            c.unframe(b"A X=+001234 Y=-000056 T=+19.25;2EA7\n").unwrap(),
            "A X=+001234 Y=-000056 T=+19.25"
        );
    }

    #[test]
    fn other_framings_and_checksums() {
        let p = LineProtocol {
            framing: Framing {
                prefix: ":".into(),
                checksum: Checksum::Crc16XmodemHex,
                checksum_separator: ";".into(),
                terminator: "\n".into(),
            },
            commands: BTreeMap::from([(
                "read".to_string(),
                Exchange {
                    request: "A{axis}".into(),
                    reply: r"^A(?P<value>[-+0-9.Ee]+)$".into(),
                    reply_format: None,
                },
            )]),
            fields: BTreeMap::from([(
                "value".to_string(),
                Conversion {
                    number: NumberFormat::Decimal,
                    scale: 3600.0,
                    offset: 1.0,
                },
            )]),
            ..LineProtocol::default()
        };
        let c = p.compile().unwrap();
        let req = c.request("read", &[("axis", "X".into())]).unwrap();
        assert_eq!(
            req,
            format!(":AX;{:04X}\n", crc16_xmodem(b"AX")).into_bytes()
        );
        let reply = c.frame("A-0.5E-2");
        let r = c.reply("read", &reply).unwrap();
        assert!((r.required("value").unwrap() - (-0.005 * 3600.0 + 1.0)).abs() < 1e-9);
        assert_eq!(c.parse_request(&req).unwrap().1["axis"], "X");
        let sum = LineProtocol {
            framing: Framing {
                checksum: Checksum::SumHex,
                ..Framing::default()
            },
            ..p
        };
        // An empty separator: the checksum is the last two characters before the terminator.
        let c = sum.compile().unwrap();
        assert_eq!(c.frame("AB"), b"AB83\r\n");
        assert_eq!(c.unframe(b"AB83\r\n").unwrap(), "AB");
        assert!(matches!(
            c.unframe(b"AB84\r\n"),
            Err(ProtocolError::BadChecksum {
                got: 0x84,
                computed: 0x83
            })
        ));
    }

    #[test]
    fn bad_descriptions_name_their_key() {
        let mut p = tilt_protocol();
        p.commands.get_mut("read").unwrap().reply = "^TLT,(?P<x>[^,]*".into();
        let e = p.compile().unwrap_err();
        assert_eq!(e.key, "commands.read.reply");
        assert!(e.reason.starts_with("invalid regular expression"), "{e}");
        let mut p = tilt_protocol();
        p.commands.get_mut("read").unwrap().request = "TLT{n".into();
        assert_eq!(p.compile().unwrap_err().key, "commands.read.request");
        p.commands.get_mut("read").unwrap().request = "TLT}".into();
        assert!(p.compile().unwrap_err().reason.contains("unmatched"));
        p.commands.get_mut("read").unwrap().request = "TLT{}".into();
        assert!(
            p.compile()
                .unwrap_err()
                .reason
                .contains("empty placeholder")
        );
        let mut p = tilt_protocol();
        p.error_reply = Some("^ERR$".into());
        assert_eq!(p.compile().unwrap_err().key, "error_reply");
        let mut p = tilt_protocol();
        p.fields.insert(
            "x".into(),
            Conversion {
                scale: 0.0,
                ..Conversion::default()
            },
        );
        assert_eq!(p.compile().unwrap_err().key, "fields.x.scale");

        let c = tilt_protocol().compile().unwrap();
        assert!(c.require("read", &["x", "y"], &[]).is_ok());
        let e = c.require("read", &["x", "angle"], &[]).unwrap_err();
        assert_eq!(e.key, "commands.read.reply");
        assert!(e.reason.contains("`angle`"), "{e}");
        let e = c.require("average", &["mean"], &["samples"]).unwrap_err();
        assert_eq!(e.key, "commands.average");
        let mut p = tilt_protocol();
        p.commands.get_mut("read").unwrap().request = "TLT?{axis}".into();
        let e = p
            .compile()
            .unwrap()
            .require("read", &["x"], &[])
            .unwrap_err();
        assert!(e.reason.contains("{axis}"), "{e}");
    }

    #[test]
    fn numbers_are_strict() {
        use NumberFormat::*;
        assert_eq!(parse_number(Decimal, "+12.5"), Some(12.5));
        assert_eq!(parse_number(Decimal, "-1.5E+03"), Some(-1500.0));
        assert_eq!(parse_number(Decimal, ".5"), Some(0.5));
        for bad in ["", "inf", "nan", "1e", "1.2.3", "+", "1x", "0x10"] {
            assert_eq!(parse_number(Decimal, bad), None, "{bad}");
        }
        assert_eq!(parse_number(Integer, "-42"), Some(-42.0));
        assert_eq!(parse_number(Integer, "4.2"), None);
        assert_eq!(parse_number(Hex, "0a"), Some(10.0));
        assert_eq!(parse_number(Hex, "+0A"), None);
    }

    #[test]
    fn descriptions_read_from_toml() {
        let p: LineProtocol = toml::from_str(
            r##"
            framing = { prefix = "#", checksum = "crc16_modbus_hex", checksum_separator = "*", terminator = "\r" }
            gap_ms = 20
            [commands.read]
            request = "RD"
            reply = '^(?P<x>\S+) (?P<y>\S+)$'
            [fields.x]
            scale = 60.0
            "##,
        )
        .unwrap();
        assert_eq!(p.framing.checksum, Checksum::Crc16ModbusHex);
        assert_eq!(p.fields["x"].scale, 60.0);
        assert!(p.compile().is_ok());
        assert!(toml::from_str::<LineProtocol>("framing = { checksum = \"crc32\" }").is_err());
        assert!(toml::from_str::<LineProtocol>("[commands.read]\nrequets = \"x\"").is_err());
    }
}
