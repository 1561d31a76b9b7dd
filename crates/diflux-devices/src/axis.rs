//! An axis: its motor and its circle encoder together, so that a move is checked against
//! both (a frozen encoder, or one that disagrees with the motor, is caught here).

use std::f64::consts::{PI, TAU};
use std::sync::Arc;
use std::time::Duration;

use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Encoder, EncoderReading, MotorAxis, MotorState};

/// Motor and encoder of one axis.
#[derive(Clone)]
pub struct Axis {
    /// The motor controller.
    pub motor: Arc<dyn MotorAxis>,
    /// The circle encoder, the authority on where the axis is.
    pub encoder: Arc<dyn Encoder>,
    /// Largest disagreement between the two over a move, radians.
    pub agreement: f64,
    /// Longest a move may take (wall clock).
    pub move_timeout: Duration,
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
    if (motor_moved - encoder_moved).abs() > agreement {
        return Err(DeviceErrorKind::Implausible(format!(
            "encoder moved {:.4} deg while the motor moved {:.4} deg",
            encoder_moved.to_degrees(),
            motor_moved.to_degrees()
        )));
    }
    Ok(())
}

impl Axis {
    /// Turns the axis until the encoder reads about `target` radians (within the motor's
    /// stop scatter), then checks that the encoder followed the motor.
    pub async fn move_to(&self, target: f64) -> DeviceResult<AxisStop> {
        let e0 = self.encoder.read().await?;
        let m0 = self.motor.state().await?;
        // The motor's zero is not the encoder's: command the motor by the offset still to go.
        let to_go = wrap_pi(target - e0.angle);
        let m1 = self
            .motor
            .move_to(m0.position + to_go, self.move_timeout)
            .await?;
        let e1 = self.encoder.read().await?;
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
        Axis {
            motor: m.clone(),
            encoder: e.clone(),
            agreement: 1f64.to_radians(),
            move_timeout: Duration::from_secs(1),
        }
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
