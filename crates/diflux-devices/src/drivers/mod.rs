//! Drivers: the device traits implemented over the transports with the protocol profiles.

pub mod encoder;
pub mod fluxgate;
pub mod inclinometer;
pub mod mark;
pub mod motor;
pub mod scalar;
pub mod scpi;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use diflux_protocol::ProtocolError;
use diflux_protocol::line::{LineCodec, Reply};
use diflux_protocol::modbus::{RegRef, Request, covering_reads};
use tokio::time::Instant;

use crate::error::{DeviceError, DeviceErrorKind, LinkError};
use crate::traits::{Identity, Location};
use crate::transport::LineLink;
use crate::transport::modbus::ModbusLink;

/// Seconds of arc per radian.
const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// Maps a decoding error to what it means for the device.
pub(crate) fn protocol_kind(e: ProtocolError) -> DeviceErrorKind {
    match e {
        ProtocolError::DeviceError { code } => DeviceErrorKind::DeviceReported { code },
        ProtocolError::Exception { code, function } => LinkError::Exception {
            code,
            request: format!("request with function {function:#04x}"),
        }
        .into(),
        ProtocolError::OutOfRange { .. } => DeviceErrorKind::Implausible(e.to_string()),
        other => DeviceErrorKind::BadReply(other),
    }
}

/// A unit on a Modbus link, with the device's name and request timeout.
#[derive(Debug, Clone)]
pub(crate) struct ModbusUnit {
    pub(crate) name: String,
    pub(crate) link: ModbusLink,
    pub(crate) unit: u8,
    pub(crate) timeout: Duration,
}

impl ModbusUnit {
    pub(crate) fn err(&self, kind: impl Into<DeviceErrorKind>) -> DeviceError {
        crate::health::failure(&self.name, kind)
    }

    pub(crate) fn location(&self) -> Location {
        Location {
            port: self.link.endpoint().to_string(),
            address: format!("unit {}", self.unit),
        }
    }

    /// Reads `count` registers from `reg`.
    pub(crate) async fn read(&self, reg: RegRef, count: u16) -> Result<Vec<u16>, DeviceError> {
        self.link
            .read(self.unit, reg.read(count), self.timeout)
            .await
            .map_err(|e| self.err(e))
    }

    /// Reads several register ranges, one request per run of adjacent registers (never
    /// across an unmapped hole), runs in the order the ranges are listed.
    pub(crate) async fn read_many(
        &self,
        ranges: &[(RegRef, u16)],
    ) -> Result<Vec<Vec<u16>>, DeviceError> {
        let mut runs = Vec::new();
        for (at, count) in covering_reads(ranges) {
            runs.push((at, self.read(at, count).await?));
        }
        Ok(ranges
            .iter()
            .map(|(r, n)| {
                let (at, words) = runs
                    .iter()
                    .find(|(at, words)| {
                        at.table == r.table
                            && r.address >= at.address
                            && usize::from(r.address - at.address) + usize::from(*n) <= words.len()
                    })
                    .expect("every range lies in one of its covering reads");
                let o = usize::from(r.address - at.address);
                words[o..o + usize::from(*n)].to_vec()
            })
            .collect())
    }

    /// Sends a write request.
    pub(crate) async fn write(&self, request: Request) -> Result<(), DeviceError> {
        self.link
            .write(self.unit, request, self.timeout)
            .await
            .map_err(|e| self.err(e))
    }

    /// Reads the model and firmware registers into an identity; reads only the registers the
    /// device has, and says so for the ones it lacks.
    pub(crate) async fn identity(
        &self,
        model: Option<RegRef>,
        firmware: Option<RegRef>,
    ) -> Result<Identity, DeviceError> {
        let present: Vec<(RegRef, u16)> = [model, firmware]
            .into_iter()
            .flatten()
            .map(|r| (r, 1))
            .collect();
        let regs = self.read_many(&present).await?;
        let mut words = regs.iter().map(|r| r[0]);
        let absent = || "not reported (no register)".to_string();
        let model = model
            .and_then(|_| words.next())
            .map_or_else(absent, |m| format!("{m:#06x}"));
        let firmware = firmware
            .and_then(|_| words.next())
            .map_or_else(absent, |f| format!("{}.{:02}", f >> 8, f & 0xFF));
        Ok(Identity {
            model,
            firmware,
            serial: None,
        })
    }
}

/// How long a line is left quiet after a garbled reply before the request is sent again:
/// the rest of a garbled burst arrives within it and is discarded as the next request goes
/// out. (After a lost or late reply the link itself holds the line, or drops its connection,
/// until a late reply can no longer arrive.)
const GARBLED_QUIET: Duration = Duration::from_millis(20);

/// Whether a failed exchange with a line device is worth sending again: a reply lost, late,
/// cut short or garbled (framing, checksum, a body matching no pattern). The device's error
/// reply, an implausible value and a port that is gone would come again.
fn worth_repeating(kind: &DeviceErrorKind) -> bool {
    match kind {
        DeviceErrorKind::Link(e) => e.is_worth_repeating(),
        DeviceErrorKind::BadReply(_) => true,
        _ => false,
    }
}

/// Sends `request` on `line` with `send` and decodes the reply with `decode`, and sends it
/// again after a failure worth repeating, up to `repeats` times, each repeat counted in the
/// link's statistics; the error returned is the last try's.
pub(crate) async fn repeating<T, F, Fut>(
    name: &str,
    line: &LineLink,
    repeats: u32,
    mut send: F,
    decode: impl Fn(&[u8]) -> Result<T, DeviceErrorKind>,
) -> Result<T, DeviceErrorKind>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Vec<u8>, LinkError>>,
{
    let mut repeated = 0;
    loop {
        let result = match send().await {
            Ok(reply) => decode(&reply),
            Err(e) => Err(DeviceErrorKind::from(e)),
        };
        match result {
            Err(e) if repeated < repeats && worth_repeating(&e) => {
                repeated += 1;
                line.stats()
                    .repeats
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                tracing::debug!(
                    device = %name, error = %e,
                    "repeating the request ({repeated} of {repeats})"
                );
                if matches!(e, DeviceErrorKind::BadReply(_)) {
                    tokio::time::sleep(GARBLED_QUIET).await;
                }
            }
            other => return other,
        }
    }
}

/// A query/response device on a line of its own (serial or TCP), described by its line
/// protocol.
#[derive(Debug, Clone)]
pub(crate) struct AsciiUnit {
    pub(crate) name: String,
    pub(crate) line: LineLink,
    pub(crate) timeout: Duration,
    pub(crate) codec: LineCodec,
    /// How many times a request is sent again after a lost, late or garbled reply.
    repeats: u32,
    /// When the last reply arrived, for the silence the protocol asks between exchanges.
    last_reply: Arc<Mutex<Option<Instant>>>,
}

impl AsciiUnit {
    pub(crate) fn new(
        name: &str,
        line: LineLink,
        timeout: Duration,
        codec: LineCodec,
        repeats: u32,
    ) -> Self {
        Self {
            name: name.to_string(),
            line,
            timeout,
            codec,
            repeats,
            last_reply: Arc::new(Mutex::new(None)),
        }
    }

    pub(crate) fn err(&self, kind: impl Into<DeviceErrorKind>) -> DeviceError {
        crate::health::failure(&self.name, kind)
    }

    pub(crate) fn location(&self) -> Location {
        Location {
            port: self.line.endpoint().to_string(),
            address: "-".into(),
        }
    }

    /// Sends a request line and returns the reply line, within `timeout`, after the silence
    /// the protocol asks since the previous reply.
    async fn query_once(&self, request: &[u8], timeout: Duration) -> Result<Vec<u8>, LinkError> {
        let gap = Duration::from_millis(self.codec.protocol().gap_ms);
        let last = *self.last_reply.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(last) = last.filter(|_| !gap.is_zero()) {
            tokio::time::sleep_until(last + gap).await;
        }
        let reply = self.line.query_line(request, timeout).await;
        *self.last_reply.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
        reply
    }

    /// Sends a request and decodes its reply, again after a lost, late or garbled reply up
    /// to `repeats`; only the last try's error is the device's failure.
    async fn ask<T>(
        &self,
        request: &[u8],
        timeout: Duration,
        repeats: u32,
        decode: impl Fn(&[u8]) -> Result<T, ProtocolError>,
    ) -> Result<T, DeviceError> {
        repeating(
            &self.name,
            &self.line,
            repeats,
            || self.query_once(request, timeout),
            |line| decode(line).map_err(protocol_kind),
        )
        .await
        .map_err(|e| self.err(e))
    }

    /// Sends `command` with its placeholders filled from `values` and decodes the reply,
    /// again after a lost, late or garbled reply up to the device's `repeats`.
    pub(crate) async fn exchange(
        &self,
        command: &str,
        values: &[(&str, String)],
        timeout: Duration,
    ) -> Result<Reply, DeviceError> {
        self.exchange_repeating(command, values, timeout, self.repeats)
            .await
    }

    /// Sends `command` once and decodes the reply: for an acquisition (an average) the
    /// station times by the call, which a repeat would make start later than the call.
    pub(crate) async fn exchange_once(
        &self,
        command: &str,
        values: &[(&str, String)],
        timeout: Duration,
    ) -> Result<Reply, DeviceError> {
        self.exchange_repeating(command, values, timeout, 0).await
    }

    async fn exchange_repeating(
        &self,
        command: &str,
        values: &[(&str, String)],
        timeout: Duration,
        repeats: u32,
    ) -> Result<Reply, DeviceError> {
        let request = self
            .codec
            .request(command, values)
            .map_err(|e| self.err(protocol_kind(e)))?;
        self.ask(&request, timeout, repeats, |line| {
            self.codec.reply(command, line)
        })
        .await
    }

    /// Queries the described identity (the common `$IDN?` by default); a device described
    /// without an identity query has none to report.
    pub(crate) async fn identity(&self) -> Result<Identity, DeviceError> {
        let Some(request) = self.codec.identify_request() else {
            return Ok(Identity {
                model: "(no identity query described)".into(),
                firmware: "-".into(),
                serial: None,
            });
        };
        let reply = self
            .ask(&request, self.timeout, self.repeats, |line| {
                self.codec.identify_reply(line)
            })
            .await?;
        let text = |name: &str| reply.text(name).map(str::to_string);
        Ok(Identity {
            model: text("model").unwrap_or_else(|| "-".into()),
            firmware: text("firmware").unwrap_or_else(|| "-".into()),
            serial: text("serial"),
        })
    }
}

/// Returns the reply's `status` field as a status byte (0 when the reply has none).
pub(crate) fn status_byte(reply: &Reply) -> Result<u8, ProtocolError> {
    match reply.number("status")? {
        None => Ok(0),
        Some(v) if v.fract() == 0.0 && (0.0..=255.0).contains(&v) => Ok(v as u8),
        Some(v) => Err(ProtocolError::Garbled {
            what: "reply field",
            detail: format!("status {v} is not a byte"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocol_errors_map_to_device_meaning() {
        assert_eq!(
            protocol_kind(ProtocolError::DeviceError { code: 3 }),
            DeviceErrorKind::DeviceReported { code: 3 }
        );
        assert!(matches!(
            protocol_kind(ProtocolError::OutOfRange {
                quantity: "x",
                value: 1.0,
                min: 0.0,
                max: 0.5
            }),
            DeviceErrorKind::Implausible(_)
        ));
        assert!(matches!(
            protocol_kind(ProtocolError::BadChecksum {
                got: 1,
                computed: 2
            }),
            DeviceErrorKind::BadReply(_)
        ));
    }
}
