//! The driver of the fluxgate electronics, which answer requests for averaged readings over
//! their described line protocol (`FluxgateProfile`, by default `$AVG`).

use std::time::Duration;

use async_trait::async_trait;
use diflux_protocol::ProtocolError;
use diflux_protocol::ascii::in_range;
use diflux_protocol::fluxgate::{AVERAGE, FluxgateProfile};
#[cfg(test)]
use diflux_protocol::line::LineCodec;
use diflux_protocol::line::Reply;

use super::{AsciiUnit, protocol_kind, status_byte};
use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Fluxgate, FluxgateReading, Identity, Location};

/// The fluxgate electronics on a serial line.
#[derive(Debug)]
pub struct AsciiFluxgate {
    unit: AsciiUnit,
    profile: FluxgateProfile,
    time_scale: f64,
    probe_samples: u16,
}

impl AsciiFluxgate {
    pub(crate) fn new(
        unit: AsciiUnit,
        profile: FluxgateProfile,
        time_scale: f64,
        probe_samples: u16,
    ) -> Self {
        Self {
            unit,
            profile,
            time_scale,
            probe_samples,
        }
    }

    /// Returns the wall-clock timeout of an average over `samples`: the acquisition time plus
    /// the link's timeout as margin.
    pub fn timeout_for(&self, samples: u16) -> Duration {
        Duration::from_secs_f64(self.profile.acquisition_s(samples) / self.time_scale)
            + self.unit.timeout
    }
}

/// Decodes the reply to an average over `requested` samples: saturation is its own error.
#[cfg(test)]
fn decode(
    line: &[u8],
    requested: u16,
    codec: &LineCodec,
    profile: &FluxgateProfile,
) -> Result<FluxgateReading, DeviceErrorKind> {
    let reply = codec.reply(AVERAGE, line).map_err(protocol_kind)?;
    from_reply(&reply, requested, profile)
}

fn from_reply(
    reply: &Reply,
    requested: u16,
    profile: &FluxgateProfile,
) -> Result<FluxgateReading, DeviceErrorKind> {
    let range = profile.range_nt;
    let reading = (|| -> Result<FluxgateReading, ProtocolError> {
        let mean_nt = in_range("fluxgate mean (nT)", reply.required("mean")?, -range, range)?;
        let std_nt = match reply.number("std")? {
            Some(s) => in_range("fluxgate std (nT)", s, 0.0, 2.0 * range)?,
            None => 0.0,
        };
        if let Some(n) = reply.number("samples")?
            && n != f64::from(requested)
        {
            return Err(ProtocolError::Mismatch(format!(
                "fluxgate averaged {n} samples, {requested} requested"
            )));
        }
        Ok(FluxgateReading {
            mean_nt,
            std_nt,
            samples: requested,
            status: status_byte(reply)?,
        })
    })();
    let r = reading.map_err(protocol_kind)?;
    if r.saturated() {
        return Err(DeviceErrorKind::Saturated);
    }
    r.checked(profile).map_err(|e| match e {
        ProtocolError::OutOfRange { .. } => DeviceErrorKind::Saturated,
        other => protocol_kind(other),
    })
}

/// Returns the probe's line for a fluxgate's reading. Saturation is healthy here: away from
/// a field null the sensor is always saturated.
pub(crate) fn check_summary(reading: DeviceResult<FluxgateReading>) -> DeviceResult<String> {
    match reading {
        Ok(r) => Ok(format!(
            "{:+.3} nT (sd {:.3}, n {})",
            r.mean_nt, r.std_nt, r.samples
        )),
        Err(e) if e.kind == DeviceErrorKind::Saturated => {
            Ok("saturated (sensor not near a field null)".into())
        }
        Err(e) => Err(e),
    }
}

/// Refuses a sample count outside 1..=`max` before anything is sent.
pub(crate) fn check_sample_count(samples: u16, max: u16) -> Result<(), DeviceErrorKind> {
    if samples == 0 || samples > max {
        return Err(DeviceErrorKind::InvalidArgument(format!(
            "{samples} samples (1..={max})"
        )));
    }
    Ok(())
}

#[async_trait]
impl Device for AsciiFluxgate {
    fn name(&self) -> &str {
        &self.unit.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::Fluxgate
    }

    fn location(&self) -> Location {
        self.unit.location()
    }

    async fn identify(&self) -> DeviceResult<Identity> {
        self.unit.identity().await
    }

    async fn check(&self) -> DeviceResult<String> {
        check_summary(self.measure(self.probe_samples).await)
    }
}

#[async_trait]
impl Fluxgate for AsciiFluxgate {
    async fn measure(&self, samples: u16) -> DeviceResult<FluxgateReading> {
        check_sample_count(samples, self.profile.max_samples).map_err(|k| self.error(k))?;
        // Not repeated: the station times the reading by this call, and a repeated average
        // would be the samples of a later window than that.
        let reply = self
            .unit
            .exchange_once(
                AVERAGE,
                &[("samples", samples.to_string())],
                self.timeout_for(samples),
            )
            .await?;
        from_reply(&reply, samples, &self.profile).map_err(|k| self.error(k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_and_mismatch() {
        let p = FluxgateProfile::default();
        let c = &p.codec().unwrap();
        let decode = |line: &[u8], n, p| decode(line, n, c, p);
        let r = decode(b"$AVG,-12.346,0.123,50,00*4A\r\n", 50, &p).unwrap();
        assert_eq!(r.mean_nt, -12.346);
        assert_eq!(
            decode(b"$AVG,+2000.000,0.000,50,01*4D\r\n", 50, &p),
            Err(DeviceErrorKind::Saturated)
        );
        assert!(matches!(
            decode(b"$AVG,-12.346,0.123,50,00*4A\r\n", 10, &p),
            Err(DeviceErrorKind::BadReply(ProtocolError::Mismatch(_)))
        ));
    }
}
