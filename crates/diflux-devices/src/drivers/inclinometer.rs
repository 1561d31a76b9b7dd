//! Two-axis inclinometer: query/response over its described line protocol
//! (`InclinometerProfile`, by default `$TLT?`), or a Modbus unit read through its typed
//! register map (`InclinometerProfile::registers`).

use async_trait::async_trait;
use diflux_protocol::ProtocolError;
use diflux_protocol::ascii::in_range;
use diflux_protocol::inclinometer::{InclinometerProfile, READ, TiltReading, TiltRegisters};
#[cfg(test)]
use diflux_protocol::line::LineCodec;
use diflux_protocol::line::Reply;

use super::{ARCSEC_PER_RAD, AsciiUnit, ModbusUnit, protocol_kind, status_byte};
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
    let values = (|| -> Result<Values, ProtocolError> {
        Ok(Values {
            x: reply.required("x")?,
            y: reply.required("y")?,
            temperature: reply.number("temperature")?,
            status: status_byte(reply)?,
        })
    })();
    tilt_of(values.map_err(protocol_kind)?, profile)
}

/// One reading's values, however the inclinometer reported them: x and y in arcsec, the
/// temperature in °C, the status as `STATUS_*` bits.
struct Values {
    x: f64,
    y: f64,
    temperature: Option<f64>,
    status: u8,
}

/// Judges a reading: flagged range errors are `OutOfRange`, values beyond the range without
/// the flag and implausible temperatures are implausible.
fn tilt_of(v: Values, profile: &InclinometerProfile) -> Result<Tilt, DeviceErrorKind> {
    let r = profile.range_arcsec;
    let values = (|| -> Result<(TiltReading, Option<f64>), ProtocolError> {
        let temperature = match v.temperature {
            Some(t) => Some(in_range(
                "inclinometer temperature (degC)",
                t,
                profile.temperature_min_c,
                profile.temperature_max_c,
            )?),
            None => None,
        };
        let reading = TiltReading {
            x_arcsec: in_range("inclinometer x (arcsec)", v.x, -r, r)?,
            y_arcsec: in_range("inclinometer y (arcsec)", v.y, -r, r)?,
            temperature_c: temperature.unwrap_or_default(),
            status: v.status,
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

/// A reading as the probe shows it: both dips in arcseconds, and the temperature where the
/// inclinometer gives one.
fn tilt_text(t: &Tilt) -> String {
    format!(
        "x {:+.2}\" y {:+.2}\"{}",
        t.along * ARCSEC_PER_RAD,
        t.across * ARCSEC_PER_RAD,
        t.temperature_c
            .map(|c| format!(" at {c:.1} C"))
            .unwrap_or_default()
    )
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
        Ok(tilt_text(&self.read().await?))
    }
}

#[async_trait]
impl Inclinometer for AsciiInclinometer {
    async fn read(&self) -> DeviceResult<Tilt> {
        let reply = self.unit.exchange(READ, &[], self.unit.timeout).await?;
        from_reply(&reply, &self.profile).map_err(|k| self.error(k))
    }
}

/// An inclinometer that is a Modbus unit, read through its typed register map.
#[derive(Debug)]
pub struct ModbusInclinometer {
    unit: ModbusUnit,
    profile: InclinometerProfile,
    map: TiltRegisters,
}

impl ModbusInclinometer {
    /// `profile` must have its register map (`resolve` checked it has).
    pub(crate) fn new(unit: ModbusUnit, profile: InclinometerProfile) -> Option<Self> {
        let map = profile.registers.clone()?;
        Some(Self { unit, profile, map })
    }
}

#[async_trait]
impl Device for ModbusInclinometer {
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
        self.unit.identity(self.map.model, self.map.firmware).await
    }

    async fn check(&self) -> DeviceResult<String> {
        Ok(tilt_text(&self.read().await?))
    }
}

#[async_trait]
impl Inclinometer for ModbusInclinometer {
    async fn read(&self) -> DeviceResult<Tilt> {
        let m = &self.map;
        let mut ranges = vec![(m.x.at(), m.x.registers()), (m.y.at(), m.y.registers())];
        ranges.extend(m.temperature.as_ref().map(|q| (q.at(), q.registers())));
        ranges.extend(m.status.map(|r| (r, 1)));
        let regs = self.unit.read_many(&ranges).await?;
        let decode = |q: &diflux_protocol::regmap::Quantity, words: &[u16]| {
            q.decode(words).map_err(|e| self.error(protocol_kind(e)))
        };
        let mut words = regs.iter();
        let mut next = || words.next().map(Vec::as_slice).unwrap_or_default();
        let x = decode(&m.x, next())?;
        let y = decode(&m.y, next())?;
        let temperature = match &m.temperature {
            Some(q) => Some(decode(q, next())?),
            None => None,
        };
        let status = match m.status {
            Some(_) => m.decode_status(next().first().copied().unwrap_or_default()),
            None => 0,
        };
        let values = Values {
            x,
            y,
            temperature,
            status,
        };
        tilt_of(values, &self.profile).map_err(|k| self.error(k))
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
