//! Raw exchanges for commissioning (`difluxd device raw`): one Modbus request to a configured
//! device, one line exchange with it, or the next line a streaming device sends, shown as the
//! bytes on the wire and decoded by the device's profile, so that a vendor's manual can be
//! read against what the device answers.
//!
//! A raw device is built from the `[devices]` configuration alone, with only its own link
//! started; it speaks through the same transports as the drivers (framing, checks, timeouts,
//! the late-reply guard), but sends exactly the one request it is given.

mod map;

use std::fmt;
use std::time::Duration;

use diflux_protocol::civil::utc_datetime;
use diflux_protocol::line::LineCodec;
use diflux_protocol::modbus::Table;
use diflux_protocol::scalar::ScalarStream;
use diflux_protocol::scpi::ScpiVoltmeter;

use crate::config::{ConfigError, DevicesConfig, ModbusAt, Resolved};
use crate::devices::{ModbusLinks, fluxgate_link, line, line_codec as codec};
use crate::error::LinkError;
use crate::traits::Location;
use crate::transport::LineLink;
use crate::transport::line::AsciiLine;
use crate::transport::modbus::{ModbusLink, ModbusReply, ModbusRequest};
use map::RegisterMap;
pub use map::{MapQuantity, Reading, StepMatch, table_name};

/// The configuration's names of the devices (their keys in `[devices]`), in its order.
pub const DEVICE_NAMES: [&str; 8] = [
    "motor_azimuth",
    "motor_elevation",
    "encoder_azimuth",
    "encoder_elevation",
    "inclinometer",
    "fluxgate",
    "mark_detector",
    "scalar",
];

/// Returns the names of the devices `config` has: every required one, and the mark detector
/// and scalar magnetometer when they are configured.
pub fn configured_devices(config: &DevicesConfig) -> Vec<&'static str> {
    DEVICE_NAMES
        .into_iter()
        .filter(|n| match *n {
            "mark_detector" => config.mark_detector.is_some(),
            "scalar" => config.scalar.is_some(),
            _ => true,
        })
        .collect()
}

/// Why a device cannot be opened for a raw exchange.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The configuration has no device of that name.
    #[error("no device \"{name}\" in the configuration; its devices are {}", known.join(", "))]
    Unknown {
        /// The name asked for.
        name: String,
        /// The names the configuration has.
        known: Vec<&'static str>,
    },
    /// The `[devices]` section does not resolve.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// What a raw device is asked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RawRequest {
    /// One Modbus request (a Modbus device).
    Modbus(ModbusRequest),
    /// A request body, framed as the device's line description says (prefix, checksum,
    /// terminator), or for a SCPI voltmeter followed by its terminator.
    Body(String),
    /// Bytes sent exactly as given (a line device).
    Bytes(Vec<u8>),
    /// The next line the device sends of itself (a streaming device).
    Listen,
}

/// How a line device's replies are read.
#[derive(Debug, Clone)]
enum LineReading {
    /// By its line description.
    Described(Box<LineCodec>),
    /// As a SCPI voltmeter's numbers (volts, turned into nT by its scale).
    Scpi(ScpiVoltmeter),
}

#[derive(Debug, Clone)]
enum RawLink {
    Modbus {
        link: ModbusLink,
        unit: u8,
        timeout: Duration,
        map: RegisterMap,
    },
    Line {
        link: LineLink,
        timeout: Duration,
        reading: LineReading,
    },
    Stream {
        line: AsciiLine,
        wait: Duration,
        stream: Box<ScalarStream>,
    },
}

/// One configured device, opened for raw exchanges.
#[derive(Debug, Clone)]
pub struct RawDevice {
    name: String,
    location: Location,
    link: RawLink,
}

/// One raw exchange: what was asked, the bytes both ways, and what they mean.
#[derive(Debug, Clone, PartialEq)]
pub struct RawExchange {
    /// The device's configured name.
    pub device: String,
    /// Where it is.
    pub location: Location,
    /// The request in words.
    pub asked: String,
    /// The bytes sent.
    pub sent: Vec<u8>,
    /// The bytes received.
    pub received: Vec<u8>,
    /// Whether the bytes are text, to be shown as such beside the hex.
    pub text: bool,
    /// The decoded reply, in order.
    pub decoded: Vec<Decoded>,
    /// Why the exchange failed, if it did.
    pub error: Option<String>,
}

/// One decoded part of a raw exchange.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// One register of a read's reply.
    Register {
        /// Its table.
        table: Table,
        /// Its address.
        address: u16,
        /// The word the device answered.
        value: u16,
    },
    /// A quantity of the device's register map that the read (or the write's values) covers.
    Quantity(MapQuantity),
    /// A written value that is a step of the drive's command sequences.
    Step(StepMatch),
    /// A named field of a line reply: its text, and its number after the description's
    /// conversion when the field has one.
    Field {
        /// The field's name in the description.
        name: String,
        /// The text as received.
        text: String,
        /// The converted number.
        value: Option<f64>,
    },
    /// A number with its unit, and the same value in another unit (a voltmeter's volts in
    /// nT).
    Number {
        /// The label (`field`, `value 1`).
        label: String,
        /// The value.
        value: f64,
        /// Its unit (empty for a pure number).
        unit: &'static str,
        /// The value in another unit.
        converted: Option<(f64, &'static str)>,
    },
    /// Anything else, in words: the command a request was, a reply body, a note.
    Note {
        /// The label (`command`, `reply`, `time`, ...).
        label: String,
        /// The text.
        text: String,
    },
}

impl Decoded {
    fn note(label: &str, text: impl Into<String>) -> Self {
        Self::Note {
            label: label.to_string(),
            text: text.into(),
        }
    }

    /// The label of the part's line in the text output.
    pub fn label(&self) -> String {
        match self {
            Self::Register { .. } => "register".into(),
            Self::Quantity(q) => q.name.into(),
            Self::Step(_) => "step".into(),
            Self::Field { name, .. } => format!("field {name}"),
            Self::Number { label, .. } | Self::Note { label, .. } => label.clone(),
        }
    }

    /// The part in words, as the text output shows it after its label.
    pub fn text(&self) -> String {
        match self {
            Self::Register {
                table,
                address,
                value,
            } => format!(
                "{} {address:#06x} = {value:#06x} ({value})",
                table_name(*table)
            ),
            Self::Quantity(q) => q.to_string(),
            Self::Step(s) => s.to_string(),
            Self::Field {
                text,
                value: Some(v),
                ..
            } => format!("{text} → {v}"),
            Self::Field { text, .. } | Self::Note { text, .. } => text.clone(),
            Self::Number {
                value,
                unit,
                converted,
                ..
            } => {
                let mut t = format!("{value} {unit}").trim_end().to_string();
                if let Some((v, u)) = converted {
                    t.push_str(&format!(" = {v} {u}"));
                }
                t
            }
        }
    }
}

impl RawExchange {
    /// Whether the device answered as asked.
    pub fn ok(&self) -> bool {
        self.error.is_none()
    }
}

fn modbus_link(
    (at, timeout_ms): (&ModbusAt, u64),
    links: &mut ModbusLinks<'_>,
    map: RegisterMap,
) -> (Location, RawLink) {
    let link = links.link_for(at);
    let location = Location {
        port: link.endpoint().to_string(),
        address: format!("unit {}", at.unit()),
    };
    (
        location,
        RawLink::Modbus {
            link,
            unit: at.unit(),
            timeout: Duration::from_millis(timeout_ms),
            map,
        },
    )
}

fn line_location(link: &LineLink) -> Location {
    Location {
        port: link.endpoint().to_string(),
        address: "-".into(),
    }
}

impl RawDevice {
    /// Opens the device `name` of `config`: its link only, started on the current tokio
    /// runtime (a port that cannot be opened shows in the exchange's error).
    pub fn open(config: &DevicesConfig, name: &str) -> Result<Self, OpenError> {
        let unknown = || OpenError::Unknown {
            name: name.to_string(),
            known: configured_devices(config),
        };
        if !configured_devices(config).contains(&name) {
            return Err(unknown());
        }
        let r = config.resolve()?;
        let (location, link) = match name {
            "motor_azimuth" | "motor_elevation" | "encoder_azimuth" | "encoder_elevation" => {
                Self::modbus(config, &r, name)
            }
            "inclinometer" if r.inclinometer_modbus.is_some() => Self::modbus(config, &r, name),
            "inclinometer" | "fluxgate" | "mark_detector" => Self::line(config, &r, name)?,
            _ => Self::stream(config, &r)?.ok_or_else(unknown)?,
        };
        Ok(Self {
            name: name.to_string(),
            location,
            link,
        })
    }

    fn modbus(c: &DevicesConfig, r: &Resolved, name: &str) -> (Location, RawLink) {
        let mut links = ModbusLinks::new(c, r);
        match name {
            "motor_azimuth" => modbus_link(
                (&r.motor_azimuth.0, c.motor_azimuth.timeout_ms),
                &mut links,
                RegisterMap::drive(&r.motor_azimuth.1),
            ),
            "motor_elevation" => modbus_link(
                (&r.motor_elevation.0, c.motor_elevation.timeout_ms),
                &mut links,
                RegisterMap::drive(&r.motor_elevation.1),
            ),
            "encoder_azimuth" => modbus_link(
                (&r.encoder_azimuth.0, c.encoder_azimuth.timeout_ms),
                &mut links,
                RegisterMap::encoder(&r.encoder_azimuth.1),
            ),
            "encoder_elevation" => modbus_link(
                (&r.encoder_elevation.0, c.encoder_elevation.timeout_ms),
                &mut links,
                RegisterMap::encoder(&r.encoder_elevation.1),
            ),
            _ => {
                let (at, registers) = r
                    .inclinometer_modbus
                    .as_ref()
                    .zip(r.inclinometer.registers.as_ref())
                    .expect("a Modbus inclinometer is resolved with its register map");
                modbus_link(
                    (at, c.inclinometer.timeout_ms),
                    &mut links,
                    RegisterMap::inclinometer(registers),
                )
            }
        }
    }

    fn line(c: &DevicesConfig, r: &Resolved, name: &str) -> Result<(Location, RawLink), OpenError> {
        let (link, timeout_ms, reading) = match name {
            "inclinometer" => (
                LineLink::Serial(line(
                    c.inclinometer
                        .serial
                        .as_ref()
                        .expect("an inclinometer not on Modbus is on a serial line"),
                    r.inclinometer.serial,
                )),
                c.inclinometer.timeout_ms,
                LineReading::Described(Box::new(codec(name, r.inclinometer.codec())?)),
            ),
            "fluxgate" => {
                let reading = match &r.fluxgate_at.voltmeter {
                    Some(v) => LineReading::Scpi(v.clone()),
                    None => LineReading::Described(Box::new(codec(name, r.fluxgate.codec())?)),
                };
                // An average takes its samples' time beyond the timeout.
                let averaging = r.fluxgate.acquisition_s(c.fluxgate.probe_samples) / r.time_scale;
                let ms = c.fluxgate.timeout_ms + (averaging * 1000.0).ceil() as u64;
                (fluxgate_link(r), ms, reading)
            }
            _ => {
                let (mc, p) = c
                    .mark_detector
                    .as_ref()
                    .zip(r.mark_detector.as_ref())
                    .ok_or_else(|| OpenError::Unknown {
                        name: name.to_string(),
                        known: configured_devices(c),
                    })?;
                (
                    LineLink::Serial(line(&mc.serial, p.serial)),
                    mc.timeout_ms,
                    LineReading::Described(Box::new(codec(name, p.codec())?)),
                )
            }
        };
        let location = line_location(&link);
        Ok((
            location,
            RawLink::Line {
                link,
                timeout: Duration::from_millis(timeout_ms),
                reading,
            },
        ))
    }

    fn stream(c: &DevicesConfig, r: &Resolved) -> Result<Option<(Location, RawLink)>, OpenError> {
        let Some((sc, p)) = c.scalar.as_ref().zip(r.scalar.as_ref()) else {
            return Ok(None);
        };
        let stream = Box::new(codec("scalar", p.stream())?);
        let l = line(&sc.serial, p.serial);
        let location = Location {
            port: l.endpoint().to_string(),
            address: "-".into(),
        };
        let interval = Duration::from_secs_f64(p.interval_s / r.time_scale);
        Ok(Some((
            location,
            RawLink::Stream {
                line: l,
                wait: interval * 2 + Duration::from_millis(sc.timeout_ms),
                stream,
            },
        )))
    }

    /// Returns the device's configured name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Returns where the device is.
    pub fn location(&self) -> &Location {
        &self.location
    }

    /// Returns what the device takes, in words, for a message about a request it cannot take.
    pub fn takes(&self) -> &'static str {
        match &self.link {
            RawLink::Modbus { .. } => {
                "a Modbus device: `read input|holding ADDRESS COUNT` or `write ADDRESS VALUE...`"
            }
            RawLink::Line { .. } => "a line device: a request text",
            RawLink::Stream { .. } => {
                "a streaming device: nothing (it shows the next line it sends)"
            }
        }
    }

    /// Carries out one raw exchange; `None` when the device does not take this kind of
    /// request ([`RawDevice::takes`] says what it takes). `timeout` replaces the configured
    /// one.
    pub async fn exchange(
        &self,
        request: RawRequest,
        timeout: Option<Duration>,
    ) -> Option<RawExchange> {
        match (&self.link, request) {
            (
                RawLink::Modbus {
                    link,
                    unit,
                    timeout: t,
                    map,
                },
                RawRequest::Modbus(req),
            ) => Some(
                self.modbus_exchange(link, *unit, timeout.unwrap_or(*t), map, req)
                    .await,
            ),
            (
                RawLink::Line {
                    link,
                    timeout: t,
                    reading,
                },
                RawRequest::Body(body),
            ) => {
                let bytes = match reading {
                    LineReading::Described(c) => c.frame(&body),
                    LineReading::Scpi(v) => format!("{body}{}", v.terminator).into_bytes(),
                };
                Some(
                    self.line_exchange(link, timeout.unwrap_or(*t), reading, bytes)
                        .await,
                )
            }
            (
                RawLink::Line {
                    link,
                    timeout: t,
                    reading,
                },
                RawRequest::Bytes(bytes),
            ) => Some(
                self.line_exchange(link, timeout.unwrap_or(*t), reading, bytes)
                    .await,
            ),
            (RawLink::Stream { line, wait, stream }, RawRequest::Listen) => {
                Some(self.listen(line, timeout.unwrap_or(*wait), stream).await)
            }
            _ => None,
        }
    }

    fn exchange_record(&self, asked: String, text: bool) -> RawExchange {
        RawExchange {
            device: self.name.clone(),
            location: self.location.clone(),
            asked,
            sent: Vec::new(),
            received: Vec::new(),
            text,
            decoded: Vec::new(),
            error: None,
        }
    }

    async fn modbus_exchange(
        &self,
        link: &ModbusLink,
        unit: u8,
        timeout: Duration,
        map: &RegisterMap,
        request: ModbusRequest,
    ) -> RawExchange {
        let mut x = self.exchange_record(format!("the {request}"), false);
        let (outcome, wire) = link.call_traced(unit, request.clone(), timeout).await;
        x.sent = wire.sent;
        x.received = wire.received;
        match outcome {
            Err(e) => x.error = Some(e.to_string()),
            Ok(ModbusReply::Words(words)) => {
                let table = match request {
                    ModbusRequest::ReadInput { .. } => Table::Input,
                    _ => Table::Holding,
                };
                let address = request_address(&request);
                for (i, w) in words.iter().enumerate() {
                    x.decoded.push(Decoded::Register {
                        table,
                        address: address.wrapping_add(i as u16),
                        value: *w,
                    });
                }
                let quantities = map.decode(table, address, &words);
                x.decoded
                    .extend(quantities.into_iter().map(Decoded::Quantity));
            }
            Ok(ModbusReply::Written) => {
                let (address, values) = match &request {
                    ModbusRequest::WriteSingle { address, value } => (*address, vec![*value]),
                    ModbusRequest::WriteMultiple { address, values } => (*address, values.clone()),
                    _ => (0, Vec::new()),
                };
                x.decoded
                    .push(Decoded::note("written", "the device echoed the write"));
                let quantities = map.decode(Table::Holding, address, &values);
                x.decoded
                    .extend(quantities.into_iter().map(Decoded::Quantity));
                x.decoded
                    .extend(map.steps(address, &values).into_iter().map(Decoded::Step));
            }
        }
        x
    }

    async fn line_exchange(
        &self,
        link: &LineLink,
        timeout: Duration,
        reading: &LineReading,
        bytes: Vec<u8>,
    ) -> RawExchange {
        let mut x = self.exchange_record("a line exchange".into(), true);
        x.sent = bytes.clone();
        if let LineReading::Scpi(_) = reading
            && !String::from_utf8_lossy(&bytes).contains('?')
        {
            // A SCPI command that is not a query has no reply to wait for.
            if let Err(e) = link.send(&bytes, timeout).await {
                x.error = Some(e.to_string());
            }
            x.decoded.push(Decoded::note(
                "reply",
                "none expected (not a query); ask `SYST:ERR?` whether it was accepted",
            ));
            return x;
        }
        match link.query_line(&bytes, timeout).await {
            Err(e) => x.error = Some(e.to_string()),
            Ok(line) => {
                x.received = line;
                match reading {
                    LineReading::Described(codec) => decode_described(codec, &mut x),
                    LineReading::Scpi(v) => decode_scpi(v, &mut x),
                }
            }
        }
        x
    }

    async fn listen(&self, line: &AsciiLine, wait: Duration, stream: &ScalarStream) -> RawExchange {
        let mut x = self.exchange_record("the next line of the stream".into(), true);
        let mut lines = line.subscribe();
        let next = tokio::time::timeout(wait, async {
            loop {
                match lines.recv().await {
                    Ok(got) => return got,
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => {
                        return Err(LinkError::Closed(line.endpoint().to_string()));
                    }
                }
            }
        })
        .await;
        match next {
            Err(_) => x.error = Some(LinkError::Timeout(wait).to_string()),
            Ok(Err(e)) => x.error = Some(e.to_string()),
            Ok(Ok(got)) => {
                x.received = got.bytes;
                match stream.decode(&x.received) {
                    Ok(s) => {
                        x.decoded.push(Decoded::note(
                            "time",
                            format!("{} UTC", utc_datetime(s.unix_ms)),
                        ));
                        x.decoded.push(Decoded::Number {
                            label: "field".into(),
                            value: s.field_nt,
                            unit: "nT",
                            converted: None,
                        });
                        if let Some(q) = s.quality {
                            x.decoded.push(Decoded::Number {
                                label: "quality".into(),
                                value: f64::from(q),
                                unit: "",
                                converted: None,
                            });
                        }
                        if let Err(e) = s.checked(stream.profile()) {
                            x.decoded.push(Decoded::note("refused", e.to_string()));
                        }
                    }
                    Err(e) => x.error = Some(format!("bad line: {e}")),
                }
            }
        }
        x
    }
}

fn request_address(r: &ModbusRequest) -> u16 {
    match r {
        ModbusRequest::ReadHolding { address, .. }
        | ModbusRequest::ReadInput { address, .. }
        | ModbusRequest::WriteSingle { address, .. }
        | ModbusRequest::WriteMultiple { address, .. } => *address,
    }
}

/// Decodes a reply by the line description: the command the request was, then the reply's
/// named fields with their converted values.
fn decode_described(codec: &LineCodec, x: &mut RawExchange) {
    let command = match codec.parse_request(&x.sent) {
        Ok((command, _)) => command,
        Err(_) => {
            x.decoded.push(Decoded::note(
                "request",
                "no command of the description; the reply is shown unparsed",
            ));
            match codec.unframe(&x.received) {
                Ok(body) => x.decoded.push(Decoded::note("body", body)),
                Err(e) => x.error = Some(format!("bad reply: {e}")),
            }
            return;
        }
    };
    x.decoded.push(Decoded::note("command", command.clone()));
    let reply = if command == "identify" {
        codec.identify_reply(&x.received)
    } else {
        codec.reply(&command, &x.received)
    };
    match reply {
        Err(e) => x.error = Some(crate::drivers::protocol_kind(e).to_string()),
        Ok(reply) => {
            for (name, text) in reply.fields() {
                let converted = codec.protocol().fields.contains_key(name);
                let value = match reply.number(name) {
                    Ok(Some(v)) if converted => Some(v),
                    _ => None,
                };
                x.decoded.push(Decoded::Field {
                    name: name.to_string(),
                    text: text.clone(),
                    value,
                });
            }
        }
    }
}

/// Decodes a SCPI voltmeter's reply: its comma-separated numbers, in volts and in nT.
fn decode_scpi(v: &ScpiVoltmeter, x: &mut RawExchange) {
    let text = String::from_utf8_lossy(&x.received);
    let text = text.trim_end_matches(['\r', '\n']);
    x.decoded.push(Decoded::note("reply", text));
    let numbers: Option<Vec<f64>> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().ok())
        .collect();
    if let Some(values) = numbers {
        for (i, volts) in values.iter().enumerate() {
            x.decoded.push(Decoded::Number {
                label: format!("value {}", i + 1),
                value: *volts,
                unit: "V",
                converted: Some((volts * v.scale_nt_per_v + v.offset_nt, "nT")),
            });
        }
    }
}

/// Writes bytes as upper-case hex pairs.
pub fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Writes bytes as text with the control bytes escaped (`\r`, `\n`, `\xHH`).
pub fn escaped(bytes: &[u8]) -> String {
    let mut s = String::new();
    for &b in bytes {
        match b {
            b'\r' => s.push_str("\\r"),
            b'\n' => s.push_str("\\n"),
            b'\\' => s.push_str("\\\\"),
            0x20..=0x7E => s.push(char::from(b)),
            _ => s.push_str(&format!("\\x{b:02X}")),
        }
    }
    s
}

impl fmt::Display for RawExchange {
    /// The exchange as `difluxd device raw` prints it: a heading, the bytes sent and
    /// received, and one line per decoded value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let address = if self.location.address == "-" {
            String::new()
        } else {
            format!(", {}", self.location.address)
        };
        writeln!(
            f,
            "{} at {}{address}: {}",
            self.device, self.location.port, self.asked
        )?;
        // Labels in one column, as wide as the longest (at least "received").
        let w = self
            .decoded
            .iter()
            .map(|d| d.label().chars().count())
            .max()
            .unwrap_or(0)
            .max(9);
        for (label, bytes) in [("sent", &self.sent), ("received", &self.received)] {
            if bytes.is_empty() {
                writeln!(f, "{label:<w$} nothing")?;
            } else if self.text {
                writeln!(f, "{label:<w$} {}  \"{}\"", hex(bytes), escaped(bytes))?;
            } else {
                writeln!(f, "{label:<w$} {}", hex(bytes))?;
            }
        }
        for d in &self.decoded {
            writeln!(f, "{:<w$} {}", d.label(), d.text())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_protocol::inclinometer::InclinometerProfile;

    fn record(sent: Vec<u8>, received: Vec<u8>) -> RawExchange {
        RawExchange {
            device: "inclinometer".into(),
            location: Location {
                port: "/dev/ttyS1".into(),
                address: "-".into(),
            },
            asked: "a line exchange".into(),
            sent,
            received,
            text: true,
            decoded: Vec::new(),
            error: None,
        }
    }

    #[test]
    fn a_described_reply_is_decoded_by_the_command_its_request_was() {
        let codec = InclinometerProfile::default().codec().unwrap();
        let sent = codec.frame("TLT?");
        let reply = codec
            .encode_reply(
                "read",
                &[
                    ("x", "+12.5".into()),
                    ("y", "-3.25".into()),
                    ("temperature", "21.0".into()),
                    ("status", "00".into()),
                ],
            )
            .unwrap();
        let mut x = record(sent, reply);
        decode_described(&codec, &mut x);
        assert!(x.ok(), "{x}");
        assert_eq!(x.decoded[0], Decoded::note("command", "read"));
        let field = |name: &str| {
            x.decoded
                .iter()
                .find(|d| d.label() == format!("field {name}"))
                .unwrap_or_else(|| panic!("no {name} in {x}"))
        };
        assert_eq!(field("x").text(), "+12.5");
        // The status field has a conversion (hex): its value is shown after the text.
        assert_eq!(field("status").text(), "00 → 0");
        assert_eq!(
            field("status"),
            &Decoded::Field {
                name: "status".into(),
                text: "00".into(),
                value: Some(0.0)
            }
        );
        let text = x.to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "inclinometer at /dev/ttyS1: a line exchange");
        // One column for the labels, as wide as the longest ("field temperature").
        assert_eq!(
            lines[1],
            format!(
                "{:<17} 24 54 4C 54 3F 2A 37 33 0D 0A  \"$TLT?*73\\r\\n\"",
                "sent"
            )
        );
        assert!(lines[4].starts_with("field status      00"), "{text}");
    }

    #[test]
    fn an_error_reply_and_an_undescribed_request_are_told_apart() {
        let codec = InclinometerProfile::default().codec().unwrap();
        let mut x = record(codec.frame("TLT?"), codec.frame("ERR,3"));
        decode_described(&codec, &mut x);
        assert!(x.error.as_deref().unwrap().contains("3"), "{x}");
        let mut x = record(codec.frame("ZERO"), codec.frame("OK"));
        decode_described(&codec, &mut x);
        assert!(x.ok(), "{x}");
        assert_eq!(x.decoded[1], Decoded::note("body", "OK"));
    }

    #[test]
    fn a_voltmeter_reply_is_shown_in_volts_and_in_nt() {
        let v = ScpiVoltmeter::default();
        let mut x = record(b"READ?\n".to_vec(), b"+2.50000000E-01,-1.0E-02\n".to_vec());
        decode_scpi(&v, &mut x);
        let lines: Vec<(String, String)> =
            x.decoded.iter().map(|d| (d.label(), d.text())).collect();
        assert_eq!(
            lines,
            [
                ("reply".to_string(), "+2.50000000E-01,-1.0E-02".to_string()),
                ("value 1".to_string(), "0.25 V = 25 nT".to_string()),
                ("value 2".to_string(), "-0.01 V = -1 nT".to_string()),
            ]
        );
        assert_eq!(
            x.decoded[1],
            Decoded::Number {
                label: "value 1".into(),
                value: 0.25,
                unit: "V",
                converted: Some((25.0, "nT"))
            }
        );
    }

    #[test]
    fn bytes_are_shown_as_hex_and_escaped_text() {
        assert_eq!(hex(&[0x0B, 0x04, 0xFF]), "0B 04 FF");
        assert_eq!(escaped(b"A\\\r\n\x01"), "A\\\\\\r\\n\\x01");
    }
}
