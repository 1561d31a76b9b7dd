//! Line protocols described by template: a serial or TCP device that exchanges text lines is
//! described by its framing (prefix, checksum, terminator), a request template per command
//! with `{placeholder}`s, a reply pattern per command (a regular expression with named
//! fields), the conversion of each field to a number, an error reply pattern and timing.
//!
//! [`LineProtocol`] is the description as it is written in a profile (plain serde data);
//! [`LineCodec`] is the description checked and compiled, which encodes requests and decodes
//! replies on the client side and decodes requests and encodes replies on the device side.
//! The project's own `$BODY*HH` devices are instances of it (`dollar_star`), byte for byte.
//!
//! A device that sends lines on its own (a streaming scalar magnetometer) has a `stream`
//! pattern instead of, or beside, its commands; its fields may be a date, a time of day or
//! both (`NumberFormat::Date`, `TimeOfDay`, `DateTime`), read by a layout into Unix
//! milliseconds through `civil`.

mod time;

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use regex::Regex;
use serde::{Deserialize, Serialize};

use crate::error::{ProtocolError, garbled};
use time::{TimeKind, TimeLayout};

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
    /// The reply body as a device writes it, `{name}` standing for a field (`{name:8.2}`
    /// with a width and precision, see [`LineCodec::write_reply`]); only a device (the
    /// simulator) needs it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply_format: Option<String>,
}

/// The line a streaming device sends on its own, with no request (a scalar magnetometer's
/// sample); how often is the device kind's setting.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stream {
    /// The line body's pattern, a regular expression matched against the whole body; its
    /// named groups are the line's fields.
    pub reply: String,
    /// The line body as the device writes it, `{name}` standing for a field; only a device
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
    /// A calendar date (UTC) in the field's `format` (`"%Y%m%d"`); its value is the Unix time
    /// in milliseconds of the day's 00:00 UTC.
    Date,
    /// A time of day (UTC) in the field's `format` (`"%H%M%S.%1f"`); its value is the
    /// milliseconds since midnight.
    TimeOfDay,
    /// A date and time (UTC) in the field's `format` (`"%Y-%m-%dT%H:%M:%S.%fZ"`); its value
    /// is the Unix time in milliseconds.
    #[serde(rename = "datetime")]
    DateTime,
}

impl NumberFormat {
    fn time_kind(self) -> Option<TimeKind> {
        match self {
            Self::Date => Some(TimeKind::Date),
            Self::TimeOfDay => Some(TimeKind::TimeOfDay),
            Self::DateTime => Some(TimeKind::DateTime),
            Self::Decimal | Self::Integer | Self::Hex => None,
        }
    }

    /// Returns whether the field is a date, a time of day or both, rather than a number.
    pub fn is_time(self) -> bool {
        self.time_kind().is_some()
    }
}

/// The conversion of one reply field: physical = number × scale + offset, or a time read by
/// its layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Conversion {
    /// How the text is read.
    pub number: NumberFormat,
    /// Factor applied to the number.
    pub scale: f64,
    /// Added after scaling.
    pub offset: f64,
    /// The layout of a date or time field: `%Y` (4 digits), `%m`, `%d`, `%H`, `%M`, `%S`
    /// (2 digits each), `%f` (fraction of a second; `%1f`..`%9f` exactly that many digits),
    /// `%%`, and literal text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
}

impl Default for Conversion {
    fn default() -> Self {
        Self {
            number: NumberFormat::Decimal,
            scale: 1.0,
            offset: 0.0,
            format: None,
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

    /// Returns the conversion of a date or time field (`kind` one of `Date`, `TimeOfDay`,
    /// `DateTime`) written in `layout`.
    pub fn time(kind: NumberFormat, layout: &str) -> Self {
        Self {
            number: kind,
            format: Some(layout.into()),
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
    /// The line the device sends on its own, if it streams.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stream: Option<Stream>,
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
            stream: None,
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
        let fields = Arc::new(self.compile_fields()?);
        let mut commands = BTreeMap::new();
        for (name, ex) in &self.commands {
            commands.insert(
                name.clone(),
                CompiledExchange::new(&format!("commands.{name}"), ex, &fields)?,
            );
        }
        let identify = match &self.identify {
            Some(ex) => Some(CompiledExchange::new("identify", ex, &fields)?),
            None => None,
        };
        let stream = match &self.stream {
            Some(st) => Some(CompiledReply::new(
                "stream",
                &st.reply,
                st.reply_format.as_deref(),
                &fields,
            )?),
            None => None,
        };
        let error_reply = match &self.error_reply {
            Some(p) => {
                let re = compile_pattern("error_reply", p)?;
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
        Ok(LineCodec {
            protocol: self.clone(),
            commands,
            identify,
            stream,
            error_reply,
            fields,
        })
    }

    /// Checks each field's conversion and reads the layouts of the time fields.
    fn compile_fields(&self) -> Result<BTreeMap<String, Field>, TemplateError> {
        let mut out = BTreeMap::new();
        for (name, c) in &self.fields {
            let key = |k: &str| format!("fields.{name}.{k}");
            let layout = match (c.number.time_kind(), &c.format) {
                (Some(kind), Some(layout)) => Some(
                    TimeLayout::new(kind, layout)
                        .map_err(|reason| TemplateError::new(key("format"), reason))?,
                ),
                (Some(_), None) => {
                    return Err(TemplateError::new(
                        key("format"),
                        format!(
                            "a {} field needs its layout, e.g. format = \"{}\"",
                            c.number,
                            match c.number {
                                NumberFormat::Date => "%Y%m%d",
                                NumberFormat::TimeOfDay => "%H%M%S.%1f",
                                _ => "%Y-%m-%dT%H:%M:%S.%fZ",
                            }
                        ),
                    ));
                }
                (None, Some(_)) => {
                    return Err(TemplateError::new(
                        key("format"),
                        format!(
                            "only a date, time_of_day or datetime field has a layout; this is a {}",
                            c.number
                        ),
                    ));
                }
                (None, None) => None,
            };
            if layout.is_some() && (c.scale != 1.0 || c.offset != 0.0) {
                return Err(TemplateError::new(
                    key(if c.scale != 1.0 { "scale" } else { "offset" }),
                    "a time field is read by its layout alone: no scale or offset",
                ));
            }
            if !(c.scale.is_finite() && c.scale != 0.0) {
                return Err(TemplateError::new(
                    key("scale"),
                    "must be a finite non-zero number",
                ));
            }
            if !c.offset.is_finite() {
                return Err(TemplateError::new(key("offset"), "must be finite"));
            }
            out.insert(
                name.clone(),
                Field {
                    conversion: c.clone(),
                    layout,
                },
            );
        }
        Ok(out)
    }
}

fn compile_pattern(key: impl Into<String>, pattern: &str) -> Result<Regex, TemplateError> {
    Regex::new(pattern).map_err(|e| TemplateError::new(key, regex_message(&e)))
}

/// Checks that a reply pattern has every field of `required`.
fn check_fields(reply: &CompiledReply, required: &[&str]) -> Result<(), TemplateError> {
    let names: Vec<&str> = reply.pattern.capture_names().flatten().collect();
    match required.iter().find(|r| !names.contains(r)) {
        None => Ok(()),
        Some(missing) => Err(TemplateError::new(
            format!("{}.reply", reply.key),
            format!(
                "the pattern has no named field `{missing}` (write (?P<{missing}>…); it has: {})",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ),
        )),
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
    /// Returns the problem `reason` of the description's key `key`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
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

/// How a device writes a number into a reply: `{name:+08.3}` is an explicit sign, zeros
/// padding to 8 characters, 3 decimals (the decimals only for a decimal field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Spec {
    plus: bool,
    zero: bool,
    width: usize,
    precision: Option<usize>,
}

/// A piece of a request or reply template.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Piece {
    Text(String),
    Value(String, Option<Spec>),
}

/// Reads a placeholder's spec, the text after its `:`.
fn parse_spec(spec: &str) -> Option<Spec> {
    let (plus, rest) = match spec.strip_prefix('+') {
        Some(r) => (true, r),
        None => (false, spec),
    };
    let (zero, rest) = match rest.strip_prefix('0') {
        Some(r) => (true, r),
        None => (false, rest),
    };
    let (width, precision) = match rest.split_once('.') {
        Some((w, p)) => (w, Some(p)),
        None => (rest, None),
    };
    let number = |t: &str, max: usize| {
        (t.bytes().all(|b| b.is_ascii_digit()) && t.len() <= 2)
            .then(|| t.parse::<usize>().unwrap_or(0))
            .filter(|n| *n <= max)
    };
    Some(Spec {
        plus,
        zero,
        width: if width.is_empty() {
            0
        } else {
            number(width, 64)?
        },
        precision: match precision {
            Some(p) if !p.is_empty() => Some(number(p, 17)?),
            Some(_) => return None,
            None => None,
        },
    })
}

/// Reads one placeholder, the text between its braces: a name, then optionally `:` and a
/// number format.
fn parse_placeholder(key: &str, template: &str, inner: &str) -> Result<Piece, TemplateError> {
    let (name, spec) = match inner.split_once(':') {
        Some((name, spec)) => {
            let parsed = parse_spec(spec).ok_or_else(|| {
                TemplateError::new(
                    key,
                    format!(
                        "placeholder {{{inner}}} of \"{template}\": \"{spec}\" is no number format (write [+][0][width][.precision], e.g. {{{name}:8.2}})"
                    ),
                )
            })?;
            (name, Some(parsed))
        }
        None => (inner, None),
    };
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        return Err(TemplateError::new(
            key,
            format!(
                "character '{c}' in placeholder {{{inner}}} of \"{template}\" (names are letters, digits, _)"
            ),
        ));
    }
    if name.is_empty() {
        return Err(TemplateError::new(
            key,
            format!("empty placeholder {{{inner}}} in \"{template}\""),
        ));
    }
    Ok(Piece::Value(name.to_string(), spec))
}

/// Splits a template into literal text and `{name}` placeholders (`{name:spec}` with how a
/// device writes the number).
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
                let mut inner = String::new();
                loop {
                    match chars.next() {
                        Some('}') => break,
                        Some(c) => inner.push(c),
                        None => {
                            return Err(TemplateError::new(
                                key,
                                format!("unclosed placeholder {{{inner} in \"{template}\""),
                            ));
                        }
                    }
                }
                let placeholder = parse_placeholder(key, template, &inner)?;
                if !text.is_empty() {
                    pieces.push(Piece::Text(std::mem::take(&mut text)));
                }
                pieces.push(placeholder);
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
        Piece::Value(n, _) => Some(n.as_str()),
        Piece::Text(_) => None,
    })
}

fn fill(pieces: &[Piece], values: &[(&str, String)]) -> Result<String, ProtocolError> {
    let mut out = String::new();
    for p in pieces {
        match p {
            Piece::Text(t) => out.push_str(t),
            Piece::Value(name, _) => {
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

/// A field's conversion with the layout of a time field.
#[derive(Debug, Clone, PartialEq)]
struct Field {
    conversion: Conversion,
    layout: Option<TimeLayout>,
}

/// A reply pattern with the reply as a device writes it, compiled.
#[derive(Debug, Clone)]
struct CompiledReply {
    /// The key of the description this reply belongs to (`commands.read`, `stream`).
    key: String,
    pattern: Regex,
    format: Option<Vec<Piece>>,
    /// The fewest bytes a body matching the pattern has.
    shortest: usize,
}

impl CompiledReply {
    fn new(
        key: &str,
        pattern: &str,
        format: Option<&str>,
        fields: &BTreeMap<String, Field>,
    ) -> Result<Self, TemplateError> {
        let reply_key = format!("{key}.reply");
        let compiled = compile_pattern(&reply_key, pattern)?;
        // The pattern compiled, so the parser (the regex crate's own) reads it too.
        let shortest = regex_syntax::Parser::new()
            .parse(pattern)
            .ok()
            .and_then(|hir| hir.properties().minimum_len())
            .unwrap_or(0);
        let format = match format {
            Some(f) => {
                let format_key = format!("{key}.reply_format");
                let pieces = parse_template(&format_key, f)?;
                let names: Vec<&str> = compiled.capture_names().flatten().collect();
                for piece in &pieces {
                    let Piece::Value(n, spec) = piece else {
                        continue;
                    };
                    if !names.contains(&n.as_str()) {
                        return Err(TemplateError::new(
                            format_key,
                            format!("{{{n}}} is not a field of the reply pattern"),
                        ));
                    }
                    let number = fields
                        .get(n)
                        .map_or(NumberFormat::Decimal, |f| f.conversion.number);
                    let problem = match spec {
                        Some(_) if number.is_time() => {
                            Some("a time field is written by its layout and takes no number format")
                        }
                        Some(Spec {
                            precision: Some(_), ..
                        }) if number != NumberFormat::Decimal => {
                            Some("a precision is for a decimal field only")
                        }
                        _ => None,
                    };
                    if let Some(problem) = problem {
                        return Err(TemplateError::new(
                            format_key,
                            format!("{{{n}}}: {problem}"),
                        ));
                    }
                }
                Some(pieces)
            }
            None => None,
        };
        Ok(Self {
            key: key.to_string(),
            pattern: compiled,
            format,
            shortest,
        })
    }

    fn fields(&self, body: &str) -> Option<BTreeMap<String, String>> {
        let caps = self.pattern.captures(body)?;
        Some(
            self.pattern
                .capture_names()
                .flatten()
                .filter_map(|n| {
                    caps.name(n)
                        .map(|m| (n.to_string(), m.as_str().to_string()))
                })
                .collect(),
        )
    }
}

#[derive(Debug, Clone)]
struct CompiledExchange {
    request: Vec<Piece>,
    /// The request template as a pattern, for the device side.
    request_pattern: Regex,
    reply: CompiledReply,
}

impl CompiledExchange {
    fn new(
        key: &str,
        ex: &Exchange,
        fields: &BTreeMap<String, Field>,
    ) -> Result<Self, TemplateError> {
        let request_key = format!("{key}.request");
        let request = parse_template(&request_key, &ex.request)?;
        let mut pattern = String::from("^");
        for p in &request {
            match p {
                Piece::Text(t) => pattern.push_str(&regex::escape(t)),
                Piece::Value(n, None) => pattern.push_str(&format!("(?P<{n}>.*?)")),
                Piece::Value(n, Some(_)) => {
                    return Err(TemplateError::new(
                        request_key,
                        format!(
                            "{{{n}}}: a request's value is written by the driver and takes no number format"
                        ),
                    ));
                }
            }
        }
        pattern.push('$');
        let request_pattern = Regex::new(&pattern).map_err(|_| {
            TemplateError::new(&request_key, "a placeholder is used twice".to_string())
        })?;
        let reply = CompiledReply::new(key, &ex.reply, ex.reply_format.as_deref(), fields)?;
        Ok(Self {
            request,
            request_pattern,
            reply,
        })
    }
}

/// A checked, compiled line protocol: encodes and decodes the lines of one device.
#[derive(Debug, Clone)]
pub struct LineCodec {
    protocol: LineProtocol,
    commands: BTreeMap<String, CompiledExchange>,
    identify: Option<CompiledExchange>,
    stream: Option<CompiledReply>,
    error_reply: Option<Regex>,
    fields: Arc<BTreeMap<String, Field>>,
}

/// The fields of one decoded reply, by name, as text.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    fields: BTreeMap<String, String>,
    conversions: Arc<BTreeMap<String, Field>>,
}

impl Reply {
    /// Returns the text of a field, if the reply has it (an optional group that did not take
    /// part in the match is absent).
    pub fn text(&self, name: &str) -> Option<&str> {
        self.fields.get(name).map(String::as_str)
    }

    /// Returns the physical value of a numeric field (of a time field, its milliseconds), or
    /// `None` if the reply has no such field.
    pub fn number(&self, name: &str) -> Result<Option<f64>, ProtocolError> {
        let Some(text) = self.text(name) else {
            return Ok(None);
        };
        let field = self.conversions.get(name);
        if field.is_some_and(|f| f.layout.is_some()) {
            return Ok(self.time_ms(name)?.map(|ms| ms as f64));
        }
        let c = field.map(|f| f.conversion.clone()).unwrap_or_default();
        let raw = parse_number(c.number, text.trim()).ok_or_else(|| {
            garbled(
                "reply field",
                format!("{name} = '{text}' is not a {}", c.number),
            )
        })?;
        Ok(Some(raw * c.scale + c.offset))
    }

    /// Returns the value of a date or time field, exactly: the Unix ms of a date's 00:00 UTC,
    /// the ms since midnight of a time of day, the Unix ms of a date and time; `None` if the
    /// reply has no such field. A text not in the field's layout, or naming no time, is
    /// `Garbled`.
    pub fn time_ms(&self, name: &str) -> Result<Option<i64>, ProtocolError> {
        let Some(text) = self.text(name) else {
            return Ok(None);
        };
        let field = self.conversions.get(name);
        let Some((layout, c)) = field.and_then(|f| Some((f.layout.as_ref()?, &f.conversion)))
        else {
            return Err(garbled(
                "reply field",
                format!("{name} is not a date or time field"),
            ));
        };
        layout.read(text).map(Some).ok_or_else(|| {
            garbled(
                "reply field",
                format!(
                    "{name} = '{text}' is no {} in the layout \"{}\"",
                    c.number,
                    c.format.as_deref().unwrap_or_default()
                ),
            )
        })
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
            Self::Date => "date",
            Self::TimeOfDay => "time of day",
            Self::DateTime => "date and time",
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
        NumberFormat::Date | NumberFormat::TimeOfDay | NumberFormat::DateTime => None,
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
        check_fields(&ex.reply, required)?;
        if let Some(p) = placeholders(&ex.request).find(|p| !allowed.contains(p)) {
            return Err(TemplateError::new(
                format!("{}.request", ex.reply.key),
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
        self.device_error(body)?;
        let fields = ex.reply.fields(body).ok_or_else(|| {
            ProtocolError::Mismatch(format!(
                "reply '{body}' does not match {}.reply `{}`",
                ex.reply.key,
                ex.reply.pattern.as_str()
            ))
        })?;
        Ok(self.reply_of(fields))
    }

    fn reply_of(&self, fields: BTreeMap<String, String>) -> Reply {
        Reply {
            fields,
            conversions: self.fields.clone(),
        }
    }

    /// A body matching the error pattern is the device reporting an error.
    fn device_error(&self, body: &str) -> Result<(), ProtocolError> {
        if let Some(err) = &self.error_reply
            && let Some(caps) = err.captures(body)
        {
            let code = caps
                .name("code")
                .and_then(|m| m.as_str().parse::<u8>().ok())
                .ok_or_else(|| garbled("error reply", body.to_string()))?;
            return Err(ProtocolError::DeviceError { code });
        }
        Ok(())
    }

    /// Returns whether the description has a stream.
    pub fn has_stream(&self) -> bool {
        self.stream.is_some()
    }

    /// Checks that the description has a stream whose pattern has every field of
    /// `required`; a streaming device kind calls this.
    pub fn require_stream(&self, required: &[&str]) -> Result<(), TemplateError> {
        let stream = self.stream.as_ref().ok_or_else(|| {
            TemplateError::new(
                "stream",
                "missing (this device sends its lines unasked: describe them with stream.reply)",
            )
        })?;
        check_fields(stream, required)
    }

    /// Returns the conversion of a field as described (a field not listed is a plain
    /// decimal).
    pub fn conversion(&self, name: &str) -> Conversion {
        self.fields
            .get(name)
            .map(|f| f.conversion.clone())
            .unwrap_or_default()
    }

    /// Decodes a line the device sent on its own. A line without its terminator, or shorter
    /// than any line the stream pattern accepts (part of it lost, as the first line read
    /// after opening a port often is) and no error reply, is `Truncated`; a body that does
    /// not match the pattern is `Garbled` (a stream has no other reply it could be);
    /// framing, checksum and the error pattern are checked as for replies.
    pub fn stream_line(&self, line: &[u8]) -> Result<Reply, ProtocolError> {
        const WHAT: &str = "stream line";
        let stream = self
            .stream
            .as_ref()
            .ok_or_else(|| garbled("line template", "no stream described"))?;
        let f = &self.protocol.framing;
        let checksum = match f.checksum {
            Checksum::None => 0,
            c => f.checksum_separator.len() + c.digits(),
        };
        let shortest = f.prefix.len() + stream.shortest + checksum + f.terminator.len();
        let terminated = line.ends_with(f.terminator.as_bytes());
        if !terminated || line.len() < shortest {
            // An error reply may be shorter than any sample.
            if terminated && let Ok(body) = self.unframe(line) {
                self.device_error(body)?;
            }
            let needed = if terminated {
                shortest
            } else {
                shortest.max(line.len() + f.terminator.len())
            };
            return Err(ProtocolError::Truncated {
                what: WHAT,
                needed,
                got: line.len(),
            });
        }
        let body = self.unframe(line)?;
        self.device_error(body)?;
        let fields = stream.fields(body).ok_or_else(|| {
            garbled(
                WHAT,
                format!(
                    "'{body}' does not match stream.reply `{}`",
                    stream.pattern.as_str()
                ),
            )
        })?;
        Ok(self.reply_of(fields))
    }

    /// Device side: the framed reply to `command` with its fields' physical values (each
    /// written as its conversion reads it back: a time field, the value an instant in Unix
    /// ms, in its layout; a number by the placeholder's number format, `{name:+08.3}`), so
    /// that the description's own reply pattern reads it back: a field without a number format is tried with an explicit sign, then
    /// without. `None` when the command has no `reply_format`, a field has no value, or no
    /// writing matches the pattern.
    pub fn write_reply(&self, command: &str, fields: &[(&str, f64)]) -> Option<Vec<u8>> {
        let ex = self.commands.get(command)?;
        self.write_matching(&ex.reply, fields, |line| self.decode(ex, line).is_ok())
    }

    /// Device side: the framed stream line with its fields' physical values, as
    /// [`LineCodec::write_reply`] writes a reply.
    pub fn write_stream(&self, fields: &[(&str, f64)]) -> Option<Vec<u8>> {
        let stream = self.stream.as_ref()?;
        self.write_matching(stream, fields, |line| self.stream_line(line).is_ok())
    }

    fn write_matching(
        &self,
        reply: &CompiledReply,
        fields: &[(&str, f64)],
        reads_back: impl Fn(&[u8]) -> bool,
    ) -> Option<Vec<u8>> {
        let pieces = reply.format.as_ref()?;
        for signed in [true, false] {
            let mut body = String::new();
            for piece in pieces {
                match piece {
                    Piece::Text(t) => body.push_str(t),
                    Piece::Value(name, spec) => {
                        let (_, value) = fields.iter().find(|(n, _)| n == name)?;
                        body.push_str(&self.write_field(name, *spec, *value, signed));
                    }
                }
            }
            let line = self.frame(&body);
            if reads_back(&line) {
                return Some(line);
            }
        }
        None
    }

    /// Device side: writes a field's physical value as the text its conversion reads back:
    /// a time field (the value an instant in Unix ms) in its layout; a number converted back
    /// (raw = (physical − offset) / scale) and written by the placeholder's number format
    /// (`{name:+08.3}`: sign, zero padding, width, decimals), or without one as four decimals,
    /// a whole number (with a sign if `signed`) or two hex digits.
    fn write_field(&self, name: &str, spec: Option<Spec>, physical: f64, signed: bool) -> String {
        let field = self.fields.get(name);
        if let Some(layout) = field.and_then(|f| f.layout.as_ref()) {
            return layout.write(physical.round() as i64);
        }
        let c = field.map(|f| f.conversion.clone()).unwrap_or_default();
        let raw = (physical - c.offset) / c.scale;
        let Some(spec) = spec else {
            return match (c.number, signed) {
                (NumberFormat::Decimal, true) => format!("{raw:+.4}"),
                (NumberFormat::Decimal, false) => format!("{raw:.4}"),
                (NumberFormat::Integer, true) => format!("{:+}", raw.round() as i64),
                (NumberFormat::Integer, false) => format!("{}", raw.round() as i64),
                _ => format!("{:02X}", raw.round().max(0.0) as u64),
            };
        };
        let mut text = match c.number {
            NumberFormat::Decimal => format!("{raw:.*}", spec.precision.unwrap_or(4)),
            NumberFormat::Integer => format!("{}", raw.round() as i64),
            _ => format!("{:X}", raw.round().max(0.0) as u64),
        };
        if spec.plus && !text.starts_with('-') {
            text.insert(0, '+');
        }
        let pad = spec.width.saturating_sub(text.len());
        if spec.zero {
            let at = usize::from(text.starts_with(['+', '-']));
            text.insert_str(at, &"0".repeat(pad));
        } else {
            text.insert_str(0, &" ".repeat(pad));
        }
        text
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
        let format = ex.reply.format.as_ref().ok_or_else(|| {
            garbled(
                "line template",
                format!("{}.reply_format is not described", ex.reply.key),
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
                    format: None,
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
    fn number_formats_write_as_rust_formats_them() {
        let p = LineProtocol {
            commands: BTreeMap::from([(
                "read".to_string(),
                Exchange {
                    request: "R".into(),
                    reply: r"^(?P<a>.*);(?P<b>.*);(?P<c>.*);(?P<d>.*)$".into(),
                    reply_format: Some("{a:8.2};{b:+09.3};{c:03};{d:04}".into()),
                },
            )]),
            fields: BTreeMap::from([
                ("c".to_string(), Conversion::plain(NumberFormat::Integer)),
                ("d".to_string(), Conversion::plain(NumberFormat::Hex)),
            ]),
            ..LineProtocol::default()
        };
        let c = p.compile().unwrap();
        let line = c
            .write_reply(
                "read",
                &[("a", 9876.5), ("b", -1.5), ("c", 7.0), ("d", 10.0)],
            )
            .unwrap();
        assert_eq!(
            String::from_utf8(line).unwrap(),
            format!("{:8.2};{:+09.3};{:03};{:04X}\r\n", 9876.5, -1.5, 7, 10)
        );
        assert_eq!(
            c.write_reply("read", &[("a", 1.0)]),
            None,
            "a field without value"
        );
        for (bad, why) in [
            ("{a:8.2.1}", "no number format"),
            ("{a:x}", "no number format"),
            ("{a:8.}", "no number format"),
            ("{c:5.1}", "precision is for a decimal"),
        ] {
            let mut q = p.clone();
            q.commands.get_mut("read").unwrap().reply_format = Some(bad.into());
            let e = q.compile().unwrap_err();
            assert_eq!(e.key, "commands.read.reply_format", "{bad}");
            assert!(e.reason.contains(why), "{bad}: {e}");
        }
        let mut q = p.clone();
        q.commands.get_mut("read").unwrap().request = "R{n:3}".into();
        assert_eq!(q.compile().unwrap_err().key, "commands.read.request");
    }

    #[test]
    fn a_stream_is_read_and_written_without_a_request() {
        let p: LineProtocol = toml::from_str(
            r#"
            framing = { terminator = "\n", checksum = "crc16_xmodem_hex", checksum_separator = "," }
            error_reply = '^ERR (?P<code>[0-9]+)$'
            [stream]
            reply = '^(?P<at>\S{19}) (?P<v>[-+][0-9]+\.[0-9])$'
            reply_format = "{at} {v:+.1}"
            [fields.at]
            number = "datetime"
            format = "%Y-%m-%dT%H:%M:%S"
            "#,
        )
        .unwrap();
        let c = p.compile().unwrap();
        assert!(c.has_stream() && c.require_stream(&["at", "v"]).is_ok());
        assert_eq!(c.require_stream(&["w"]).unwrap_err().key, "stream.reply");
        let line = c
            .write_stream(&[("at", 1_797_063_330_000.0), ("v", 2.25)])
            .unwrap();
        let body = "2026-12-12T08:15:30 +2.2";
        assert_eq!(line, c.frame(body));
        let r = c.stream_line(&line).unwrap();
        assert_eq!(r.time_ms("at").unwrap(), Some(1_797_063_330_000));
        assert_eq!(r.number("at").unwrap(), Some(1_797_063_330_000.0));
        assert_eq!(r.required("v").unwrap(), 2.2);
        assert!(matches!(r.time_ms("v"), Err(ProtocolError::Garbled { .. })));
        // Shorter than any line the pattern accepts: part of it was lost.
        assert!(matches!(
            c.stream_line(&c.frame("12:15:30 +2.2")),
            Err(ProtocolError::Truncated { needed: 30, .. })
        ));
        assert!(matches!(
            c.stream_line(&c.frame("2026-12-12T08:15:30 2.25")),
            Err(ProtocolError::Garbled { .. })
        ));
        let r = c.stream_line(&c.frame("2026-13-12T08:15:30 +2.2")).unwrap();
        assert!(matches!(
            r.time_ms("at"),
            Err(ProtocolError::Garbled { .. })
        ));
        assert_eq!(
            c.stream_line(&c.frame("ERR 7")),
            Err(ProtocolError::DeviceError { code: 7 })
        );
        let no_stream = tilt_protocol().compile().unwrap();
        assert_eq!(no_stream.require_stream(&[]).unwrap_err().key, "stream");
        assert!(no_stream.stream_line(b"x\r\n").is_err());
    }

    #[test]
    fn time_fields_are_checked_by_key() {
        let with = |c: Conversion| {
            let mut p = tilt_protocol();
            p.fields.insert("x".into(), c);
            p.compile().unwrap_err()
        };
        let e = with(Conversion::plain(NumberFormat::Date));
        assert_eq!(e.key, "fields.x.format");
        assert!(e.reason.contains("%Y%m%d"), "{e}");
        let e = with(Conversion::time(NumberFormat::TimeOfDay, "%H:%M:%Q"));
        assert_eq!(e.key, "fields.x.format");
        assert!(e.reason.contains("unknown directive %Q"), "{e}");
        let e = with(Conversion {
            format: Some("%Y".into()),
            ..Conversion::default()
        });
        assert_eq!(e.key, "fields.x.format");
        assert!(e.reason.contains("only a date"), "{e}");
        let e = with(Conversion {
            scale: 1000.0,
            ..Conversion::time(NumberFormat::Date, "%Y%m%d")
        });
        assert_eq!(e.key, "fields.x.scale");
        let e = with(Conversion {
            offset: 1.0,
            ..Conversion::time(NumberFormat::Date, "%Y%m%d")
        });
        assert_eq!(e.key, "fields.x.offset");
        assert!(
            toml::from_str::<LineProtocol>("[stream]\nreply = \"x\"\nrequest = \"y\"").is_err(),
            "a stream has no request"
        );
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
