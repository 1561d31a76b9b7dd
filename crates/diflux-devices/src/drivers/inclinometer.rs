//! Two-axis inclinometer, query/response over its described line protocol
//! (`InclinometerProfile`, by default `$TLT?`).

use async_trait::async_trait;
use diflux_protocol::ProtocolError;
use diflux_protocol::ascii::in_range;
use diflux_protocol::inclinometer::{InclinometerProfile, READ, TiltReading};
#[cfg(test)]
use diflux_protocol::line::LineCodec;
use diflux_protocol::line::Reply;

use super::{ARCSEC_PER_RAD, AsciiUnit, protocol_kind, status_byte};
use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Identity, Inclinometer, Location, Tilt};

/// An inclinometer on a serial line.
#[derive(Debug)]
pub struct AsciiInclinometer {
    unit: AsciiUnit,
    profile: InclinometerProfile,
}

impl AsciiInclinometer {
    pub(crate) fn new(unit: AsciiUnit, profile: InclinometerProfile) -> Self {
        Self { unit, profile }
    }
}

/// Decodes a reply line: flagged range errors are `OutOfRange`, values beyond the range
/// without the flag are implausible.
#[cfg(test)]
fn decode(
    line: &[u8],
    codec: &LineCodec,
    profile: &InclinometerProfile,
) -> Result<Tilt, DeviceErrorKind> {
    let reply = codec.reply(READ, line).map_err(protocol_kind)?;
    from_reply(&reply, profile)
}

fn from_reply(reply: &Reply, profile: &InclinometerProfile) -> Result<Tilt, DeviceErrorKind> {
    let r = profile.range_arcsec;
    let axis = |name, quantity| -> Result<f64, ProtocolError> {
        in_range(quantity, reply.required(name)?, -r, r)
    };
    let values = (|| -> Result<(TiltReading, Option<f64>), ProtocolError> {
        let temperature = match reply.number("temperature")? {
            Some(t) => Some(in_range(
                "inclinometer temperature (degC)",
                t,
                profile.temperature_min_c,
                profile.temperature_max_c,
            )?),
            None => None,
        };
        let reading = TiltReading {
            x_arcsec: axis("x", "inclinometer x (arcsec)")?,
            y_arcsec: axis("y", "inclinometer y (arcsec)")?,
            temperature_c: temperature.unwrap_or_default(),
            status: status_byte(reply)?,
        };
        Ok((reading, temperature))
    })();
    let (reading, temperature_c) = values.map_err(protocol_kind)?;
    let reading = reading.checked(profile).map_err(|e| match e {
        ProtocolError::OutOfRange { .. } => DeviceErrorKind::OutOfRange,
        other => protocol_kind(other),
    })?;
    Ok(Tilt {
        along: reading.x_arcsec / ARCSEC_PER_RAD,
        across: reading.y_arcsec / ARCSEC_PER_RAD,
        temperature_c,
    })
}

#[async_trait]
impl Device for AsciiInclinometer {
    fn name(&self) -> &str {
        &self.unit.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::Inclinometer
    }

    fn location(&self) -> Location {
        self.unit.location()
    }

    async fn identify(&self) -> DeviceResult<Identity> {
        self.unit.identity().await
    }

    async fn check(&self) -> DeviceResult<String> {
        let t = self.read().await?;
        Ok(format!(
            "x {:+.2}\" y {:+.2}\" at {:.1} C",
            t.along * ARCSEC_PER_RAD,
            t.across * ARCSEC_PER_RAD,
            t.temperature_c.unwrap_or(f64::NAN)
        ))
    }
}

#[async_trait]
impl Inclinometer for AsciiInclinometer {
    async fn read(&self) -> DeviceResult<Tilt> {
        let reply = self.unit.exchange(READ, &[], self.unit.timeout).await?;
        from_reply(&reply, &self.profile).map_err(|k| self.error(k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_and_classifies() {
        let p = InclinometerProfile::default();
        let c = &p.codec().unwrap();
        let decode = |line: &[u8], p| decode(line, c, p);
        let t = decode(b"$TLT,+0012.35,-0003.20,+21.5,00*7D\r\n", &p).unwrap();
        assert!((t.along * ARCSEC_PER_RAD - 12.35).abs() < 1e-9);
        assert!((t.across * ARCSEC_PER_RAD + 3.2).abs() < 1e-9);
        assert_eq!(
            decode(b"$TLT,+1800.00,-0003.20,+21.5,01*70\r\n", &p),
            Err(DeviceErrorKind::OutOfRange)
        );
        assert!(matches!(
            decode(b"$TLT,+0012.35,-0003.20,+21.5,00*7E\r\n", &p),
            Err(DeviceErrorKind::BadReply(ProtocolError::BadChecksum { .. }))
        ));
        assert_eq!(
            decode(b"$ERR,3*5A\r\n", &p),
            Err(DeviceErrorKind::DeviceReported { code: 3 })
        );
    }
}
