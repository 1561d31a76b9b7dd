//! Absolute circle encoder of one axis, a Modbus slave (`EncoderProfile`).

use std::f64::consts::{PI, TAU};
use std::sync::Mutex;

use async_trait::async_trait;
use diflux_protocol::encoder::EncoderProfile;
use tokio::time::Instant;

use super::{ModbusUnit, protocol_kind};
use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Encoder, EncoderReading, Identity, Location};

/// An absolute encoder read over Modbus, with a plausibility check on successive readings.
#[derive(Debug)]
pub struct ModbusEncoder {
    unit: ModbusUnit,
    profile: EncoderProfile,
    /// Fastest plausible change, rad per second of wall-clock time.
    max_rate: f64,
    last: Mutex<Option<EncoderReading>>,
}

impl ModbusEncoder {
    /// `max_rate` in rad per wall-clock second (the axis's top speed times the time scale).
    pub(crate) fn new(unit: ModbusUnit, profile: EncoderProfile, max_rate: f64) -> Self {
        Self {
            unit,
            profile,
            max_rate,
            last: Mutex::new(None),
        }
    }

    /// The profile in use.
    pub fn profile(&self) -> &EncoderProfile {
        &self.profile
    }

    fn last(&self) -> std::sync::MutexGuard<'_, Option<EncoderReading>> {
        self.last.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Why `next` cannot follow `prev` on an axis turning at most `max_rate` rad/s, if so.
/// A few counts of slack cover quantisation and the time between request and reply.
pub(crate) fn jump(
    prev: &EncoderReading,
    next: &EncoderReading,
    max_rate: f64,
    resolution: f64,
) -> Option<String> {
    let moved = (next.angle - prev.angle + PI).rem_euclid(TAU) - PI;
    let dt = next.at.saturating_duration_since(prev.at).as_secs_f64();
    let allowed = max_rate * dt + 4.0 * resolution;
    (moved.abs() > allowed).then(|| {
        format!(
            "position jumped {:.4} deg in {:.3} s (at most {:.4} deg possible)",
            moved.to_degrees(),
            dt,
            allowed.to_degrees()
        )
    })
}

#[async_trait]
impl Device for ModbusEncoder {
    fn name(&self) -> &str {
        &self.unit.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::Encoder
    }

    fn location(&self) -> Location {
        self.unit.location()
    }

    async fn identify(&self) -> DeviceResult<Identity> {
        self.unit
            .identity(self.profile.model, self.profile.firmware)
            .await
    }

    async fn check(&self) -> DeviceResult<String> {
        // Without a readback register the configured constant stands for it.
        if let Some(readback) = self.profile.counts_per_rev_readback {
            let regs = self.unit.read(readback, 2).await?;
            self.profile
                .check_counts_per_rev(&regs)
                .map_err(|e| self.error(DeviceErrorKind::Implausible(e.to_string())))?;
        }
        let r = self.read().await?;
        Ok(format!(
            "valid, {:.5} deg ({} counts of {})",
            r.angle.to_degrees(),
            r.counts,
            self.profile.counts_per_rev
        ))
    }
}

#[async_trait]
impl Encoder for ModbusEncoder {
    async fn read(&self) -> DeviceResult<EncoderReading> {
        let p = &self.profile;
        let regs = self
            .unit
            .read_many(&[
                (p.position, p.position_quantity().registers()),
                (p.status, 1),
            ])
            .await?;
        let status = p.decode_status(regs[1][0]);
        if let Some(state) = p.describe_state(regs[1][0])
            && !status.valid
        {
            return Err(self.error(DeviceErrorKind::Implausible(format!(
                "encoder status reads {state}: the position is valid only in {}",
                p.valid_states.join(", ")
            ))));
        }
        if status.error {
            return Err(self.error(DeviceErrorKind::Implausible(
                "encoder reports a read-head or signal error".into(),
            )));
        }
        if !status.valid {
            return Err(self.error(DeviceErrorKind::Implausible(
                "encoder reports its position as not valid".into(),
            )));
        }
        let counts = p
            .decode_position(&regs[0])
            .map_err(|e| self.error(protocol_kind(e)))?;
        let reading = EncoderReading {
            counts,
            angle: p.counts_to_angle(counts),
            at: Instant::now(),
        };
        // The new reading becomes the reference even when rejected: a real re-reference
        // is then accepted by the next read, a one-off glitch is rejected once.
        let prev = self.last().replace(reading);
        if let Some(prev) = prev
            && let Some(why) = jump(&prev, &reading, self.max_rate, self.resolution())
        {
            return Err(self.error(DeviceErrorKind::Implausible(why)));
        }
        Ok(reading)
    }

    fn resolution(&self) -> f64 {
        TAU / f64::from(self.profile.counts_per_rev)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn jumps_beyond_the_axis_speed_are_flagged() {
        let t0 = Instant::now();
        let at = |deg: f64, ms: u64| EncoderReading {
            counts: 0,
            angle: deg.to_radians().rem_euclid(TAU),
            at: t0 + Duration::from_millis(ms),
        };
        let rate = 10f64.to_radians();
        let res = TAU / f64::from(1u32 << 24);
        assert!(jump(&at(0.0, 0), &at(0.9, 100), rate, res).is_none());
        assert!(jump(&at(0.0, 0), &at(1.1, 100), rate, res).is_some());
        // Across zero in both directions.
        assert!(jump(&at(359.8, 0), &at(0.3, 100), rate, res).is_none());
        assert!(jump(&at(0.3, 0), &at(359.8, 100), rate, res).is_none());
        assert!(jump(&at(359.0, 0), &at(1.0, 100), rate, res).is_some());
        // Same instant: only quantisation slack.
        assert!(
            jump(
                &at(10.0, 0),
                &at(10.0 + 2.0 * res.to_degrees(), 0),
                rate,
                res
            )
            .is_none()
        );
        assert!(jump(&at(10.0, 0), &at(10.001, 0), rate, res).is_some());
    }
}
