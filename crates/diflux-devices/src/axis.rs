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

/// How far beyond the end of its travel (radians) a goal may lie and still be taken as the end
/// itself, reached from the side the axis is on. About a long move's stop scatter: a pose on
/// the end (the mark and the upright D positions sit at β = 0 on the simulated station) is
/// reached the short way, whichever side of the end the offset estimate puts it, instead of
/// the long way round on one night and the short way on the next.
pub const END_ZONE: f64 = 10.0 / 60.0 * PI / 180.0;

/// The motor angle to command for a turn of `to_go` (radians, (−π, π]) from the motor angle
/// `from` ([0, 2π)), on a controller of `count` radians per count that never turns through
/// its count 0. A goal within [`END_ZONE`] beyond either end is replaced by the count on this
/// side of it; a goal farther beyond is left to the controller, which wraps it into the turn
/// and goes the long way round.
pub fn goal_within_travel(from: f64, to_go: f64, count: f64) -> f64 {
    let goal = from + to_go;
    if (-END_ZONE..0.0).contains(&goal) {
        0.0
    } else if (TAU - count / 2.0..TAU + END_ZONE).contains(&goal) {
        // Rounded to the nearest count, this would be count 0 again, at the other end.
        TAU - count
    } else {
        goal
    }
}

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
    /// corrections after a long move land close. A target just beyond the end of the travel
    /// is stopped at the end ([`goal_within_travel`]).
    pub async fn move_to(&self, target: f64) -> DeviceResult<AxisStop> {
        let e0 = self.encoder.read().await?;
        let m0 = self.motor.state().await?;
        // The motor's zero is not the encoder's: command the motor by the offset still to go.
        let offset = self.offset(wrap_pi(e0.angle - m0.position));
        let to_go = wrap_pi(target - offset - m0.position);
        let goal = goal_within_travel(m0.position, to_go, self.motor.resolution());
        let m1 = self.motor.move_to(goal, self.move_timeout).await?;
        let e1 = self.encoder.read().await?;
        // The turn the controller made: across the end, the long way round.
        let turned = goal.rem_euclid(TAU) - m0.position;
        self.remember(wrap_pi(e1.angle - m1.position), turned);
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
    fn a_goal_just_beyond_the_end_of_the_travel_stops_at_the_end() {
        let count = TAU / 4_608_000.0;
        let arcmin = PI / 180.0 / 60.0;
        let cases = [
            // Down past count 0 by 5′: stop at count 0.
            (0.1, -0.1 - 5.0 * arcmin, 0.0),
            // Up past the last count by 5′: stop at the last count.
            (TAU - 0.1, 0.1 + 5.0 * arcmin, TAU - count),
            // A goal that would round up to count 0: the last count instead.
            (TAU - 0.001, 0.001 - count / 4.0, TAU - count),
            // Beyond the zone: the controller goes the long way round, as asked.
            (0.1, -0.1 - 20.0 * arcmin, -20.0 * arcmin),
            // Inside the travel: unchanged.
            (1.0, 0.5, 1.5),
        ];
        for (from, to_go, goal) in cases {
            let got = goal_within_travel(from, to_go, count);
            assert!(
                (got - goal).abs() < 1e-12,
                "{from} {to_go}: {got} not {goal}"
            );
        }
    }

    #[tokio::test]
    async fn a_target_on_the_end_of_the_travel_is_reached_the_short_way_from_either_side() {
        let arcmin = PI / 180.0 / 60.0;
        let motor_count = TAU / f64::from(crate::fake::FAKE_MOTOR_COUNTS);
        // The encoder's zero a little either side of the motor's: the end of the travel sits
        // just above or just below the encoder's 0.
        for offset in [3.0 * arcmin, -3.0 * arcmin] {
            for start in [PI / 2.0, 3.0 * PI / 2.0] {
                let m = FakeMotor::new("motor_elevation", Duration::from_millis(2));
                let e = FakeEncoder::following("encoder_elevation", m.clone(), 1 << 24);
                e.set_offset(offset);
                let a = axis(&m, &e);
                a.move_to(start).await.unwrap();
                let stop = a.move_to(0.0).await.unwrap();
                assert!(
                    (m.last_turn() - PI / 2.0).abs() < 3.0 * arcmin + 4.0 * motor_count,
                    "offset {offset}, from {start}: turned {}°",
                    m.last_turn().to_degrees()
                );
                assert!(
                    wrap_pi(stop.encoder.angle).abs() < 3.0 * arcmin + 4.0 * motor_count,
                    "{stop:?}"
                );
            }
        }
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
