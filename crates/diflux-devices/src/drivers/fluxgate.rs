//! The driver of the fluxgate electronics, which answer ASCII requests for averaged readings
//! (`FluxgateProfile`).

use std::time::Duration;

use async_trait::async_trait;
use diflux_protocol::ProtocolError;
use diflux_protocol::fluxgate::{FluxgateProfile, FluxgateRequest};

use super::{AsciiUnit, protocol_kind};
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

/// Decodes the reply to `$AVG,<requested>`: saturation is its own error.
pub(crate) fn decode(
    line: &[u8],
    requested: u16,
    profile: &FluxgateProfile,
) -> Result<FluxgateReading, DeviceErrorKind> {
    let r = FluxgateReading::parse(line, requested, profile).map_err(protocol_kind)?;
    if r.saturated() {
        return Err(DeviceErrorKind::Saturated);
    }
    r.checked(profile).map_err(|e| match e {
        ProtocolError::OutOfRange { .. } => DeviceErrorKind::Saturated,
        other => protocol_kind(other),
    })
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

    /// Saturation is healthy here: away from a field null the sensor is always saturated.
    async fn check(&self) -> DeviceResult<String> {
        match self.measure(self.probe_samples).await {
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
}

#[async_trait]
impl Fluxgate for AsciiFluxgate {
    async fn measure(&self, samples: u16) -> DeviceResult<FluxgateReading> {
        if samples == 0 || samples > self.profile.max_samples {
            return Err(self.error(DeviceErrorKind::InvalidArgument(format!(
                "{samples} samples (1..={})",
                self.profile.max_samples
            ))));
        }
        let request = FluxgateRequest::Average(samples).encode();
        let line = self.unit.query(&request, self.timeout_for(samples)).await?;
        decode(&line, samples, &self.profile).map_err(|k| self.error(k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_and_mismatch() {
        let p = FluxgateProfile::default();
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
