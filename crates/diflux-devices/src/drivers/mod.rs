//! Drivers: the device traits implemented over the transports with the protocol profiles.

pub mod encoder;
pub mod fluxgate;
pub mod inclinometer;
pub mod mark;
pub mod motor;
pub mod scalar;

use std::time::Duration;

use diflux_protocol::ProtocolError;
use diflux_protocol::modbus::{RegRef, Request, Table};

use crate::error::{DeviceError, DeviceErrorKind, LinkError};
use crate::traits::{Identity, Location};
use crate::transport::line::AsciiLine;
use crate::transport::modbus::ModbusLink;

/// Seconds of arc per radian.
const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// Maps a decoding error to what it means for the device.
pub(crate) fn protocol_kind(e: ProtocolError) -> DeviceErrorKind {
    match e {
        ProtocolError::DeviceError { code } => DeviceErrorKind::DeviceReported { code },
        ProtocolError::Exception { code, .. } => LinkError::Exception(code).into(),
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

    /// Reads several register ranges, in one request when they lie in one table within a
    /// short span (the default maps put position, status and fault code together).
    pub(crate) async fn read_many(
        &self,
        ranges: &[(RegRef, u16)],
    ) -> Result<Vec<Vec<u16>>, DeviceError> {
        if let Some((table, start, span)) = span_of(ranges) {
            let words = self
                .read(
                    RegRef {
                        table,
                        address: start,
                    },
                    span,
                )
                .await?;
            return Ok(ranges
                .iter()
                .map(|(r, n)| {
                    let o = usize::from(r.address - start);
                    words[o..o + usize::from(*n)].to_vec()
                })
                .collect());
        }
        let mut out = Vec::with_capacity(ranges.len());
        for (r, n) in ranges {
            out.push(self.read(*r, *n).await?);
        }
        Ok(out)
    }

    /// Sends a write request.
    pub(crate) async fn write(&self, request: Request) -> Result<(), DeviceError> {
        self.link
            .write(self.unit, request, self.timeout)
            .await
            .map_err(|e| self.err(e))
    }

    /// Reads the model and firmware registers into an identity.
    pub(crate) async fn identity(
        &self,
        model: RegRef,
        firmware: RegRef,
    ) -> Result<Identity, DeviceError> {
        let regs = self.read_many(&[(model, 1), (firmware, 1)]).await?;
        let (m, f) = (regs[0][0], regs[1][0]);
        Ok(Identity {
            model: format!("{m:#06x}"),
            firmware: format!("{}.{:02}", f >> 8, f & 0xFF),
            serial: None,
        })
    }
}

/// Longest span read in one request to gather separate ranges.
const MAX_GATHER_SPAN: u16 = 16;

/// The single covering read of `ranges`, if they share a table and span few registers.
fn span_of(ranges: &[(RegRef, u16)]) -> Option<(Table, u16, u16)> {
    let table = ranges.first()?.0.table;
    if ranges.iter().any(|(r, _)| r.table != table) {
        return None;
    }
    let start = ranges.iter().map(|(r, _)| r.address).min()?;
    let end = ranges
        .iter()
        .map(|(r, n)| u32::from(r.address) + u32::from(*n))
        .max()?;
    let span = end - u32::from(start);
    (span <= u32::from(MAX_GATHER_SPAN)).then_some((table, start, span as u16))
}

/// An ASCII query/response device on its own line.
#[derive(Debug, Clone)]
pub(crate) struct AsciiUnit {
    pub(crate) name: String,
    pub(crate) line: AsciiLine,
    pub(crate) timeout: Duration,
}

impl AsciiUnit {
    pub(crate) fn err(&self, kind: impl Into<DeviceErrorKind>) -> DeviceError {
        crate::health::failure(&self.name, kind)
    }

    pub(crate) fn location(&self) -> Location {
        Location {
            port: self.line.endpoint().to_string(),
            address: "-".into(),
        }
    }

    /// Sends a request line and returns the reply line, within `timeout`.
    pub(crate) async fn query(
        &self,
        request: &str,
        timeout: Duration,
    ) -> Result<Vec<u8>, DeviceError> {
        self.line
            .query_line(request.as_bytes().to_vec(), timeout)
            .await
            .map_err(|e| self.err(e))
    }

    /// Queries the common `$IDN?`.
    pub(crate) async fn identity(&self) -> Result<Identity, DeviceError> {
        let line = self
            .query(
                &diflux_protocol::ascii::encode_identity_query(),
                self.timeout,
            )
            .await?;
        let id = diflux_protocol::ascii::Identity::parse(&line)
            .map_err(|e| self.err(protocol_kind(e)))?;
        Ok(Identity {
            model: id.model,
            firmware: id.firmware,
            serial: Some(id.serial),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gathering_reads() {
        let r = [
            (RegRef::input(0), 2),
            (RegRef::input(2), 1),
            (RegRef::input(3), 1),
        ];
        assert_eq!(span_of(&r), Some((Table::Input, 0, 4)));
        let r = [(RegRef::input(0x100), 1), (RegRef::input(0x101), 1)];
        assert_eq!(span_of(&r), Some((Table::Input, 0x100, 2)));
        let r = [(RegRef::input(0), 2), (RegRef::holding(2), 1)];
        assert_eq!(span_of(&r), None);
        let r = [(RegRef::input(0), 2), (RegRef::input(0x20), 1)];
        assert_eq!(span_of(&r), None);
    }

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
