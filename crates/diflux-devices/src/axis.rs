//! An axis: its motor and its circle encoder together, so that a move is checked against
//! both (a frozen encoder, or one that disagrees with the motor, is caught here).

use std::f64::consts::{PI, TAU};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Encoder, EncoderReading, MotorAxis, MotorState};

/// Motor and encoder of one axis.
pub struct Axis {
    /// The motor controller.
    pub motor: Arc<dyn MotorAxis>,
    /// The circle encoder, the authority on where the axis is.
    pub encoder: Arc<dyn Encoder>,
    /// Largest disagreement between the two over a move, radians.
    pub agreement: f64,
    /// Longest a move may take (wall clock).
    pub move_timeout: Duration,
    /// Encoder minus motor angle seen at recent stops, each with its weight; their weighted
    /// mean is the fixed offset between the two zeros, the scatter of single stops averaged
    /// out.
    offsets: Mutex<Vec<(f64, f64)>>,
}

/// Stops remembered for the offset estimate.
const OFFSET_MEMORY: usize = 32;

/// Move length (radians) at which a stop's offset counts a quarter of a short move's: a
/// drive stops the closer to its count the shorter the move, so the long moves' scatter must
/// not swamp the offset that short corrections rely on.
const OFFSET_WEIGHT_LENGTH: f64 = 0.1 * PI / 180.0;

/// Weight of the offset seen after a move of `distance` radians.
fn offset_weight(distance: f64) -> f64 {
    1.0 / (1.0 + distance.abs() / OFFSET_WEIGHT_LENGTH).powi(2)
}

impl Clone for Axis {
    fn clone(&self) -> Self {
        Self {
            motor: self.motor.clone(),
            encoder: self.encoder.clone(),
            agreement: self.agreement,
            move_timeout: self.move_timeout,
            offsets: Mutex::new(self.lock_offsets().clone()),
        }
    }
}

/// Where an axis stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStop {
    /// The motor's state at the stop.
    pub motor: MotorState,
    /// The encoder reading after the stop.
    pub encoder: EncoderReading,
}

fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

impl std::fmt::Debug for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Axis")
            .field("motor", &self.motor.name())
            .field("encoder", &self.encoder.name())
            .finish_non_exhaustive()
    }
}

/// Checks that the encoder followed the motor over a move.
pub(crate) fn check_follow(
    motor_moved: f64,
    before: &EncoderReading,
    after: &EncoderReading,
    resolution: f64,
    agreement: f64,
) -> Result<(), DeviceErrorKind> {
    let encoder_moved = wrap_pi(after.angle - before.angle);
    if motor_moved.abs() > agreement && encoder_moved.abs() <= 2.0 * resolution {
        return Err(DeviceErrorKind::EncoderStuck {
            counts: after.counts,
        });
    }
    // Compare modulo a turn: a half-turn move reads as +180° on one and −180° on the other.
    if wrap_pi(motor_moved - encoder_moved).abs() > agreement {
        return Err(DeviceErrorKind::Implausible(format!(
            "encoder moved {:.4} deg while the motor moved {:.4} deg",
            encoder_moved.to_degrees(),
            motor_moved.to_degrees()
        )));
    }
    Ok(())
}

impl Axis {
    /// An axis of `motor` and `encoder`.
    pub fn new(
        motor: Arc<dyn MotorAxis>,
        encoder: Arc<dyn Encoder>,
        agreement: f64,
        move_timeout: Duration,
    ) -> Self {
        Self {
            motor,
            encoder,
            agreement,
            move_timeout,
            offsets: Mutex::new(Vec::new()),
        }
    }

    fn lock_offsets(&self) -> std::sync::MutexGuard<'_, Vec<(f64, f64)>> {
        self.offsets.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Records the encoder-minus-motor offset seen after a move of `distance` radians.
    fn remember(&self, seen: f64, distance: f64) {
        let mut v = self.lock_offsets();
        if v.len() == OFFSET_MEMORY {
            v.remove(0);
        }
        v.push((seen, offset_weight(distance)));
    }

    /// The weighted mean of the remembered offsets; `seen` when none is remembered yet.
    fn offset(&self, seen: f64) -> f64 {
        let v = self.lock_offsets();
        let Some(&(r, _)) = v.first() else {
            return seen;
        };
        // Mean on the circle, relative to the first so that wrapping cannot bias it.
        let (sum, weights) = v.iter().fold((0.0, 0.0), |(s, w), &(o, k)| {
            (s + k * wrap_pi(o - r), w + k)
        });
        r + sum / weights
    }

    /// The encoder angle (radians, [0, 2π)) at the motor's count 0. The controller positions
    /// within one turn and goes straight from the actual to the target count, so the axis
    /// never turns through this angle: a move across it goes the long way round.
    pub async fn travel_end(&self) -> DeviceResult<f64> {
        let e = self.encoder.read().await?;
        let m = self.motor.state().await?;
        Ok(self.offset(wrap_pi(e.angle - m.position)).rem_euclid(TAU))
    }

    /// Turns the axis until the encoder reads `target` radians, then checks that the
    /// encoder followed the motor. The landing error is the stop's scatter minus the
    /// weighted mean scatter of the remembered stops (short moves weigh most): within twice
    /// the scatter at first, approaching the scatter as stops accumulate, and short
    /// corrections after a long move land close.
    pub async fn move_to(&self, target: f64) -> DeviceResult<AxisStop> {
        let e0 = self.encoder.read().await?;
        let m0 = self.motor.state().await?;
        // The motor's zero is not the encoder's: command the motor by the offset still to go.
        let offset = self.offset(wrap_pi(e0.angle - m0.position));
        let to_go = wrap_pi(target - offset - m0.position);
        let m1 = self
            .motor
            .move_to(m0.position + to_go, self.move_timeout)
            .await?;
        let e1 = self.encoder.read().await?;
        self.remember(wrap_pi(e1.angle - m1.position), to_go);
        let motor_moved = wrap_pi(m1.position - m0.position);
        check_follow(
            motor_moved,
            &e0,
            &e1,
            self.encoder.resolution(),
            self.agreement,
        )
        .map_err(|k| self.encoder.error(k))?;
        Ok(AxisStop {
            motor: m1,
            encoder: e1,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fake::{FakeEncoder, FakeMotor};

    fn axis(m: &Arc<FakeMotor>, e: &Arc<FakeEncoder>) -> Axis {
        Axis::new(
            m.clone(),
            e.clone(),
            1f64.to_radians(),
            Duration::from_secs(1),
        )
    }

    #[tokio::test]
    async fn moves_by_encoder_angle_despite_zero_offset() {
        let m = FakeMotor::new("motor_azimuth", Duration::from_millis(2));
        let e = FakeEncoder::following("encoder_azimuth", m.clone(), 1 << 24);
        e.set_offset(2.0);
        m.set_stop_error(3e-3);
        let stop = axis(&m, &e).move_to(0.5).await.unwrap();
        assert!((stop.encoder.angle - 0.503).abs() < 1e-6, "{stop:?}");
    }

    #[tokio::test]
    async fn stuck_encoder_is_named() {
        let m = FakeMotor::new("motor_azimuth", Duration::from_millis(2));
        let e = FakeEncoder::following("encoder_azimuth", m.clone(), 1 << 24);
        e.set_stuck(true);
        let err = axis(&m, &e).move_to(1.0).await.unwrap_err();
        assert_eq!(err.device, "encoder_azimuth");
        assert!(matches!(err.kind, DeviceErrorKind::EncoderStuck { .. }));
    }

    #[test]
    fn offset_estimate_follows_the_short_moves() {
        let m = FakeMotor::new("motor_azimuth", Duration::from_millis(2));
        let e = FakeEncoder::following("encoder_azimuth", m.clone(), 1 << 24);
        let a = axis(&m, &e);
        let zero = 0.3;
        let arcsec = PI / 180.0 / 3600.0;
        // Mark-scan-like short stops close to the count, then two long moves 10′ off.
        for k in 0..20 {
            let s = if k % 2 == 0 { 2.0 } else { -2.0 };
            a.remember(zero + s * arcsec, 60.0 * arcsec);
        }
        a.remember(zero + 600.0 * arcsec, PI / 2.0);
        a.remember(zero - 550.0 * arcsec, PI);
        let est = a.offset(0.0);
        // An unweighted mean would be 2.3″ off; the long moves barely count.
        assert!(
            (est - zero).abs() < 0.05 * arcsec,
            "{}",
            (est - zero) / arcsec
        );
        // With nothing remembered the current stop's offset is the estimate.
        let b = axis(&m, &e);
        assert_eq!(b.offset(0.7), 0.7);
    }

    #[test]
    fn disagreement_is_implausible() {
        let t = tokio::time::Instant::now();
        let r = |a: f64| EncoderReading {
            counts: 1,
            angle: a,
            at: t,
        };
        let res = 1e-6;
        let ag = 1f64.to_radians();
        assert!(check_follow(0.5, &r(1.0), &r(1.5), res, ag).is_ok());
        assert!(matches!(
            check_follow(0.5, &r(1.0), &r(1.2), res, ag),
            Err(DeviceErrorKind::Implausible(_))
        ));
        // A small move the encoder did not see is within agreement, not a stuck encoder.
        assert!(check_follow(0.01, &r(1.0), &r(1.0), res, ag).is_ok());
    }
}
