//! One motorised axis: the controller's registers and state, and the motion of the circle as
//! a history of segments so the axis angle can be evaluated at any recent instant.

use std::f64::consts::TAU;

use diflux_protocol::ExceptionCode;
use diflux_protocol::motor::{MotorCommand, MotorStatus, fault_code};

use crate::rng::Rng;

/// Speed of moves until a drive is told otherwise, degrees per second.
pub const DEFAULT_SPEED_DEG_S: f64 = 10.0;

/// Acceleration of moves until a drive is told otherwise, degrees per second².
pub const DEFAULT_ACCEL_DEG_S2: f64 = 5.0;

/// Parameters of an axis that do not change while it runs.
#[derive(Debug, Clone)]
pub struct AxisParams {
    /// Motor counts per revolution.
    pub counts_per_rev: u32,
    /// Settle time after a move (s).
    pub settle_s: f64,
    /// Half-width of the uniform stop scatter of a long move (radians).
    pub scatter_rad: f64,
    /// Stop scatter per radian moved, for short moves (a correction of a few arcminutes
    /// stops much closer than a slew across the circle).
    pub scatter_per_rad: f64,
    /// Stop scatter of the shortest move (radians).
    pub scatter_floor_rad: f64,
}

#[derive(Debug, Clone, Copy)]
struct Move {
    t0: f64,
    from_c: f64,
    to_c: f64,
    from_p: f64,
    to_p: f64,
    /// Time of the move without settling.
    dur: f64,
    accel: f64,
    peak_v: f64,
    t_acc: f64,
    dist: f64,
    settle: f64,
    /// Fraction of the move's duration at which it stalls.
    stall_at: Option<f64>,
    home: bool,
}

impl Move {
    fn end_motion(&self) -> f64 {
        self.t0 + self.stall_at.map_or(self.dur, |f| f * self.dur)
    }

    fn end(&self) -> f64 {
        self.end_motion()
            + if self.stall_at.is_some() {
                0.0
            } else {
                self.settle
            }
    }

    /// Fraction of the distance covered at time t.
    fn fraction(&self, t: f64) -> f64 {
        if self.dist <= 0.0 || self.dur <= 0.0 {
            return 1.0;
        }
        let tau = (t.min(self.end_motion()) - self.t0).clamp(0.0, self.dur);
        let a = self.accel;
        let d_acc = 0.5 * a * self.t_acc * self.t_acc;
        let pos = if tau < self.t_acc {
            0.5 * a * tau * tau
        } else if tau < self.dur - self.t_acc {
            d_acc + self.peak_v * (tau - self.t_acc)
        } else {
            let r = self.dur - tau;
            self.dist - 0.5 * a * r * r
        };
        (pos / self.dist).clamp(0.0, 1.0)
    }

    /// Fraction of the distance covered per second at time t (0 outside the motion).
    fn rate(&self, t: f64) -> f64 {
        if self.dist <= 0.0 || self.dur <= 0.0 || t < self.t0 || t >= self.end_motion() {
            return 0.0;
        }
        let tau = t - self.t0;
        let v = if tau < self.t_acc {
            self.accel * tau
        } else if tau < self.dur - self.t_acc {
            self.peak_v
        } else {
            self.accel * (self.dur - tau)
        };
        v / self.dist
    }

    fn at(&self, t: f64) -> (f64, f64) {
        let s = self.fraction(t);
        (
            self.from_c + s * (self.to_c - self.from_c),
            self.from_p + s * (self.to_p - self.from_p),
        )
    }
}

/// A deceleration at a constant rate from the speed a move had, to a stop.
#[derive(Debug, Clone, Copy)]
struct Brake {
    t0: f64,
    counts: f64,
    phys: f64,
    /// Velocity at `t0`: counts per second and radians per second.
    v_counts: f64,
    v_phys: f64,
    /// Time to the stop.
    dur: f64,
}

impl Brake {
    fn end(&self) -> f64 {
        self.t0 + self.dur
    }

    fn at(&self, t: f64) -> (f64, f64) {
        let tau = (t - self.t0).clamp(0.0, self.dur);
        // Distance under a velocity falling linearly to zero, per unit starting velocity.
        let f = if self.dur > 0.0 {
            tau - tau * tau / (2.0 * self.dur)
        } else {
            0.0
        };
        (self.counts + self.v_counts * f, self.phys + self.v_phys * f)
    }
}

#[derive(Debug, Clone, Copy)]
enum Segment {
    Rest { t: f64, counts: f64, phys: f64 },
    Move(Move),
    Brake(Brake),
}

impl Segment {
    fn start(&self) -> f64 {
        match self {
            Self::Rest { t, .. } => *t,
            Self::Move(m) => m.t0,
            Self::Brake(b) => b.t0,
        }
    }

    /// Whether the axis is moving (or settling) in this segment at time `t`.
    fn moving(&self, t: f64) -> bool {
        match self {
            Self::Rest { .. } => false,
            Self::Move(m) => t < m.end(),
            Self::Brake(b) => t < b.end(),
        }
    }
}

/// The motion of one axis and the state its drive reports, whatever its registers.
#[derive(Debug, Clone)]
pub struct AxisSim {
    /// Fixed parameters.
    pub params: AxisParams,
    /// The set-point the axis moves to (counts).
    pub target: i32,
    /// Speed of moves, degrees per second.
    pub speed_deg_s: f64,
    /// Acceleration of moves, degrees per second².
    pub accel_deg_s2: f64,
    /// Fault code (`diflux_protocol::motor::fault_code`).
    pub fault_code: u16,
    /// Homed flag.
    pub homed: bool,
    /// The next move stalls (fault injection).
    pub stall_next: bool,
    segments: Vec<Segment>,
}

/// Trapezoidal move time, peak speed and acceleration time for distance `d` (rad).
fn trapezoid(d: f64, v: f64, a: f64) -> (f64, f64, f64) {
    if d <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let t_acc = v / a;
    if v * t_acc >= d {
        let t = (d / a).sqrt();
        (2.0 * t, a * t, t)
    } else {
        (2.0 * t_acc + (d - v * t_acc) / v, v, t_acc)
    }
}

impl AxisSim {
    /// An axis at rest at `angle` (radians, encoder frame) at time `t`.
    pub fn new(params: AxisParams, angle: f64, t: f64) -> Self {
        let counts = (angle.rem_euclid(TAU) / TAU * f64::from(params.counts_per_rev)).round();
        Self {
            target: counts as i32,
            params,
            speed_deg_s: DEFAULT_SPEED_DEG_S,
            accel_deg_s2: DEFAULT_ACCEL_DEG_S2,
            fault_code: fault_code::NONE,
            homed: true,
            stall_next: false,
            segments: vec![Segment::Rest {
                t,
                counts,
                phys: angle,
            }],
        }
    }

    fn counts_to_rad(&self, c: f64) -> f64 {
        c / f64::from(self.params.counts_per_rev) * TAU
    }

    /// Motor counts and circle angle (radians, encoder frame, unwrapped) at time `t`.
    pub fn at(&self, t: f64) -> (f64, f64) {
        let seg = self
            .segments
            .iter()
            .rev()
            .find(|s| s.start() <= t)
            .unwrap_or(&self.segments[0]);
        match seg {
            Segment::Rest { counts, phys, .. } => (*counts, *phys),
            Segment::Move(m) => m.at(t),
            Segment::Brake(b) => b.at(t),
        }
    }

    /// Finishes a move that has ended by time `t` and forgets history older than an hour.
    pub fn advance(&mut self, t: f64) {
        if let Some(Segment::Brake(b)) = self.segments.last().copied()
            && t >= b.end()
        {
            let (counts, phys) = b.at(b.end());
            self.segments.push(Segment::Rest {
                t: b.end(),
                counts,
                phys,
            });
        }
        if let Some(Segment::Move(m)) = self.segments.last().copied()
            && t >= m.end()
        {
            let (counts, phys) = m.at(m.end_motion());
            if m.stall_at.is_some() {
                self.fault_code = fault_code::STALL;
            } else if m.home {
                self.homed = true;
            }
            self.segments.push(Segment::Rest {
                t: m.end(),
                counts,
                phys,
            });
        }
        let keep_from = t - 3600.0;
        while self.segments.len() > 2 && self.segments[1].start() < keep_from {
            self.segments.remove(0);
        }
    }

    /// The status at time `t` (after `advance(t)`).
    pub fn status(&self, t: f64) -> MotorStatus {
        let moving = self.moving(t);
        let (c, _) = self.at(t);
        MotorStatus {
            moving,
            in_position: !moving
                && self.fault_code == 0
                && c.round() as i64 == i64::from(self.target),
            fault: self.fault_code != 0,
            stall: self.fault_code == fault_code::STALL,
            homed: self.homed,
        }
    }

    /// Whether the axis is moving or settling at time `t`.
    pub fn moving(&self, t: f64) -> bool {
        self.segments.last().is_some_and(|s| s.moving(t))
    }

    /// Decelerates a move under way at time `t` to a stop at `decel_deg_s2`, as a drive's
    /// quick stop does; the axis then rests where the ramp ends, short of the target. At
    /// rest, or settling at the end of a move, nothing changes.
    pub fn brake(&mut self, t: f64, decel_deg_s2: f64) {
        self.advance(t);
        let Some(Segment::Move(m)) = self.segments.last().copied() else {
            return;
        };
        let rate = m.rate(t);
        if rate <= 0.0 {
            return;
        }
        let (counts, phys) = m.at(t);
        let speed = rate * m.dist;
        let dur = speed / decel_deg_s2.to_radians();
        self.segments.push(Segment::Brake(Brake {
            t0: t,
            counts,
            phys,
            v_counts: rate * (m.to_c - m.from_c),
            v_phys: rate * (m.to_p - m.from_p),
            dur,
        }));
    }

    /// Executes a command at time `t`.
    pub fn command(
        &mut self,
        t: f64,
        cmd: MotorCommand,
        rng: &mut Rng,
    ) -> Result<(), ExceptionCode> {
        self.advance(t);
        let (c, p) = self.at(t);
        match cmd {
            MotorCommand::MoveAbsolute | MotorCommand::Home => {
                if self.fault_code != 0 {
                    return Err(ExceptionCode::ServerDeviceFailure);
                }
                let home = cmd == MotorCommand::Home;
                let target = if home { 0 } else { self.target };
                if target < 0 || target as u32 >= self.params.counts_per_rev {
                    return Err(ExceptionCode::IllegalDataValue);
                }
                if home {
                    self.target = 0;
                    self.homed = false;
                }
                let to_c = f64::from(target);
                let band = self.params.scatter_rad.min(
                    self.params.scatter_floor_rad
                        + self.params.scatter_per_rad * self.counts_to_rad((to_c - c).abs()),
                );
                let scatter = if band > 0.0 {
                    rng.range(-band, band)
                } else {
                    0.0
                };
                let to_p = self.counts_to_rad(to_c) + scatter;
                let v = self.speed_deg_s.to_radians();
                let a = self.accel_deg_s2.to_radians();
                let dist = self.counts_to_rad((to_c - c).abs());
                let (dur, peak_v, t_acc) = trapezoid(dist, v, a);
                let stall_at = self.stall_next.then(|| rng.range(0.3, 0.7));
                self.stall_next = false;
                self.segments.push(Segment::Move(Move {
                    t0: t,
                    from_c: c,
                    to_c,
                    from_p: p,
                    to_p,
                    dur,
                    accel: a,
                    peak_v,
                    t_acc,
                    dist,
                    settle: self.params.settle_s,
                    stall_at,
                    home,
                }));
            }
            MotorCommand::Stop => {
                if matches!(
                    self.segments.last(),
                    Some(Segment::Move(_) | Segment::Brake(_))
                ) {
                    self.segments.push(Segment::Rest {
                        t,
                        counts: c,
                        phys: p,
                    });
                }
            }
            MotorCommand::Reset => self.fault_code = fault_code::NONE,
        }
        Ok(())
    }

    /// A drive fault at time `t`: the axis stops where it is.
    pub fn drive_fault(&mut self, t: f64) {
        self.advance(t);
        let (counts, phys) = self.at(t);
        self.segments.push(Segment::Rest { t, counts, phys });
        self.fault_code = fault_code::DRIVE;
    }

    /// Seconds the last commanded move takes, settling included (0 if at rest).
    pub fn last_move_duration(&self) -> f64 {
        match self.segments.last() {
            Some(Segment::Move(m)) => m.end() - m.t0,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(scatter: f64) -> AxisParams {
        AxisParams {
            counts_per_rev: 4_608_000,
            settle_s: 0.5,
            scatter_rad: scatter,
            // Every move of these tests is long enough for the full band.
            scatter_per_rad: 1e12,
            scatter_floor_rad: 0.0,
        }
    }

    #[test]
    fn trapezoid_times() {
        // 90° at 10°/s, 5°/s²: 2 s accelerating (10°), 7 s cruising (70°), 2 s braking.
        let (d, v, ta) = trapezoid(90f64.to_radians(), 10f64.to_radians(), 5f64.to_radians());
        assert!(
            (d - 11.0).abs() < 1e-9
                && (v - 10f64.to_radians()).abs() < 1e-12
                && (ta - 2.0).abs() < 1e-12
        );
        // 10° never reaches full speed: t = 2·sqrt(5/5) = 2 s.
        let (d, _, _) = trapezoid(10f64.to_radians(), 10f64.to_radians(), 5f64.to_radians());
        assert!((d - 2.0 * 2f64.sqrt()).abs() < 1e-9, "{d}");
    }

    #[test]
    fn move_runs_settles_and_arrives() {
        let mut rng = Rng::new(1);
        let mut a = AxisSim::new(params(0.0), 0.0, 100.0);
        a.target = 1_152_000;
        a.command(100.0, MotorCommand::MoveAbsolute, &mut rng)
            .unwrap();
        assert!(a.status(100.1).moving);
        let (c_mid, p_mid) = a.at(105.5);
        assert!((c_mid - 576_000.0).abs() < 1.0, "{c_mid}");
        assert!((p_mid - 45f64.to_radians()).abs() < 1e-6);
        a.advance(111.2);
        assert!(a.status(111.2).moving, "still settling");
        a.advance(111.6);
        let s = a.status(111.6);
        assert!(!s.moving && s.in_position && !s.fault);
        assert_eq!(a.at(111.6), (1_152_000.0, 90f64.to_radians()));
        // History: the mid-move angle is still known.
        assert!((a.at(105.5).1 - p_mid).abs() < 1e-15);
    }

    #[test]
    fn scatter_stays_in_band_and_motor_count_is_exact() {
        let band = 10.0 / 60.0 * std::f64::consts::PI / 180.0;
        let mut rng = Rng::new(3);
        let mut a = AxisSim::new(params(band), 0.0, 0.0);
        let mut t = 0.0;
        for k in 1..50 {
            a.target = (k * 90_000) % 4_608_000;
            a.command(t, MotorCommand::MoveAbsolute, &mut rng).unwrap();
            t += a.last_move_duration() + 0.01;
            a.advance(t);
            let (c, p) = a.at(t);
            assert_eq!(c, f64::from(a.target));
            let err = p - a.counts_to_rad(c);
            assert!(err.abs() <= band, "{err}");
            assert!(a.status(t).in_position);
        }
    }

    #[test]
    fn stall_fault_reset_stop() {
        let mut rng = Rng::new(2);
        let mut a = AxisSim::new(params(0.0), 0.0, 0.0);
        a.stall_next = true;
        a.target = 2_304_000;
        a.command(0.0, MotorCommand::MoveAbsolute, &mut rng)
            .unwrap();
        a.advance(60.0);
        let s = a.status(60.0);
        assert!(s.stall && s.fault && !s.moving && !s.in_position);
        let (c, _) = a.at(60.0);
        assert!(c > 0.0 && c < 2_304_000.0);
        assert_eq!(
            a.command(60.0, MotorCommand::MoveAbsolute, &mut rng),
            Err(ExceptionCode::ServerDeviceFailure)
        );
        a.command(60.0, MotorCommand::Reset, &mut rng).unwrap();
        assert!(!a.status(60.0).fault);
        a.command(60.0, MotorCommand::MoveAbsolute, &mut rng)
            .unwrap();
        a.command(61.0, MotorCommand::Stop, &mut rng).unwrap();
        let s = a.status(61.5);
        assert!(!s.moving && !s.in_position);
        a.drive_fault(62.0);
        assert_eq!(a.fault_code, fault_code::DRIVE);
        a.target = 5_000_000;
        a.command(62.0, MotorCommand::Reset, &mut rng).unwrap();
        assert_eq!(
            a.command(62.0, MotorCommand::MoveAbsolute, &mut rng),
            Err(ExceptionCode::IllegalDataValue)
        );
        a.command(62.0, MotorCommand::Home, &mut rng).unwrap();
        assert!(!a.status(62.1).homed);
        a.advance(200.0);
        assert!(a.status(200.0).homed);
        assert_eq!(a.at(200.0).0, 0.0);
    }

    #[test]
    fn a_brake_decelerates_a_move_to_a_stop_short_of_its_target() {
        let mut rng = Rng::new(3);
        let mut a = AxisSim::new(params(0.0), 0.0, 0.0);
        a.target = 2_304_000; // 180°
        a.command(0.0, MotorCommand::MoveAbsolute, &mut rng)
            .unwrap();
        // At 5 s the axis cruises at 10 °/s, 40° on (10° accelerating over 2 s, then 30°);
        // braking at 5 °/s² takes 2 s and 10° more.
        a.brake(5.0, 5.0);
        let deg = |c: f64| c / 4_608_000.0 * 360.0;
        assert!((deg(a.at(5.0).0) - 40.0).abs() < 1e-9);
        // Half-way down the ramp: 7.5° of the 10°.
        assert!(
            (deg(a.at(6.0).0) - 47.5).abs() < 1e-9,
            "{}",
            deg(a.at(6.0).0)
        );
        assert!(a.moving(6.99));
        a.advance(7.0);
        assert!(!a.moving(7.0));
        assert!((deg(a.at(7.0).0) - 50.0).abs() < 1e-9);
        assert!((deg(a.at(100.0).0) - 50.0).abs() < 1e-9, "it rests");
        let s = a.status(7.0);
        assert!(!s.moving && !s.in_position && !s.fault, "{s:?}");
        // Braking at rest changes nothing.
        a.brake(8.0, 5.0);
        assert!(!a.moving(8.0));
        assert!((deg(a.at(9.0).0) - 50.0).abs() < 1e-9);
    }
}
