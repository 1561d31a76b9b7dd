//! Laser mark detector, a query of the return signal over its described line protocol
//! (`MarkProfile`, by default `$MRK?`).

use async_trait::async_trait;
use diflux_protocol::ProtocolError;
use diflux_protocol::ascii::in_range;
#[cfg(test)]
use diflux_protocol::line::LineCodec;
use diflux_protocol::line::Reply;
use diflux_protocol::mark::{MarkProfile, MarkReading, READ, STATUS_SATURATED};

use super::{AsciiUnit, protocol_kind, status_byte};
use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Identity, Location, MarkDetector, MarkSignal};

/// A mark detector on a serial line.
#[derive(Debug)]
pub struct AsciiMarkDetector {
    unit: AsciiUnit,
    profile: MarkProfile,
    threshold: f64,
}

impl AsciiMarkDetector {
    pub(crate) fn new(unit: AsciiUnit, profile: MarkProfile, threshold: f64) -> Self {
        Self {
            unit,
            profile,
            threshold,
        }
    }
}

/// Decodes a reply into a level as a fraction of full scale.
#[cfg(test)]
fn decode(
    line: &[u8],
    codec: &LineCodec,
    profile: &MarkProfile,
    threshold: f64,
) -> Result<(MarkSignal, bool), DeviceErrorKind> {
    let reply = codec.reply(READ, line).map_err(protocol_kind)?;
    from_reply(&reply, profile, threshold)
}

fn from_reply(
    reply: &Reply,
    profile: &MarkProfile,
    threshold: f64,
) -> Result<(MarkSignal, bool), DeviceErrorKind> {
    let full_scale = f64::from(profile.full_scale);
    let reading = (|| -> Result<(f64, u8), ProtocolError> {
        let level = in_range("mark level", reply.required("level")?, 0.0, full_scale)?;
        let status = status_byte(reply)?;
        MarkReading { level: 0, status }.checked()?;
        Ok((level, status))
    })();
    let (level, status) = reading.map_err(protocol_kind)?;
    let level = level / full_scale;
    Ok((
        MarkSignal {
            level,
            detected: level >= threshold,
        },
        status & STATUS_SATURATED != 0,
    ))
}

#[async_trait]
impl Device for AsciiMarkDetector {
    fn name(&self) -> &str {
        &self.unit.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::MarkDetector
    }

    fn location(&self) -> Location {
        self.unit.location()
    }

    async fn identify(&self) -> DeviceResult<Identity> {
        self.unit.identity().await
    }

    async fn check(&self) -> DeviceResult<String> {
        let s = self.read().await?;
        Ok(format!(
            "return {:.1} % of full scale{}",
            100.0 * s.level,
            if s.detected { ", mark in beam" } else { "" }
        ))
    }
}

#[async_trait]
impl MarkDetector for AsciiMarkDetector {
    async fn read(&self) -> DeviceResult<MarkSignal> {
        let reply = self.unit.exchange(READ, &[], self.unit.timeout).await?;
        let (signal, saturated) =
            from_reply(&reply, &self.profile, self.threshold).map_err(|k| self.error(k))?;
        if saturated {
            // A clipped level still says the mark is in the beam; the peak search must
            // know that its maximum is flat, so it is logged rather than hidden.
            tracing::debug!(device = %self.unit.name, "detector saturated, level clipped");
        }
        Ok(signal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_is_a_fraction_of_full_scale() {
        let p = MarkProfile::default();
        let c = &p.codec().unwrap();
        let decode = |line: &[u8], p, t| decode(line, c, p, t);
        let (s, sat) = decode(b"$MRK,3012,00*54\r\n", &p, 0.5).unwrap();
        assert!((s.level - 3012.0 / 4095.0).abs() < 1e-12);
        assert!(s.detected && !sat);
        let laser_fault = diflux_protocol::ascii::frame("MRK,0,01");
        assert_eq!(
            decode(laser_fault.as_bytes(), &p, 0.5),
            Err(DeviceErrorKind::DeviceReported { code: 4 })
        );
    }
}
