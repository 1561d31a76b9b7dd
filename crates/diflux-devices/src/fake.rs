//! In-memory fakes of every device trait, for unit tests of code that drives devices (the
//! sequencer). Values come from closures so that a test can plug in a forward model; faults
//! are queued and returned by the next call.

use std::collections::VecDeque;
use std::f64::consts::TAU;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use tokio::time::Instant;

use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{
    Device, DeviceKind, Encoder, EncoderReading, Fluxgate, FluxgateReading, Identity, Inclinometer,
    Location, MarkDetector, MarkSignal, MotorAxis, MotorState, ScalarMagnetometer, ScalarReading,
    Tilt,
};

/// The queue of faults a fake returns, one per call, before it behaves normally again.
#[derive(Debug, Default)]
pub struct Faults(Mutex<VecDeque<DeviceErrorKind>>);

impl Faults {
    /// Makes the next call fail with `kind`.
    pub fn push(&self, kind: DeviceErrorKind) {
        self.lock().push_back(kind);
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<DeviceErrorKind>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn take(&self) -> Option<DeviceErrorKind> {
        self.lock().pop_front()
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

macro_rules! fake_device {
    ($ty:ty, $kind:expr) => {
        #[async_trait]
        impl Device for $ty {
            fn name(&self) -> &str {
                &self.name
            }
            fn kind(&self) -> DeviceKind {
                $kind
            }
            fn location(&self) -> Location {
                Location {
                    port: "fake".into(),
                    address: "-".into(),
                }
            }
            async fn identify(&self) -> DeviceResult<Identity> {
                self.fault()?;
                Ok(Identity {
                    model: concat!("fake ", stringify!($ty)).into(),
                    firmware: "0".into(),
                    serial: None,
                })
            }
            async fn check(&self) -> DeviceResult<String> {
                self.fault()?;
                Ok("ok".into())
            }
        }

        impl $ty {
            /// Returns the queue of faults of this fake.
            pub fn faults(&self) -> &Faults {
                &self.faults
            }

            fn fault(&self) -> DeviceResult<()> {
                match self.faults.take() {
                    Some(k) => Err(self.error(k)),
                    None => Ok(()),
                }
            }
        }
    };
}

/// A motor axis that reaches its target (plus a settable stop error) after a settable time,
/// turning straight from its position to the target within [0, 2π) as a controller that
/// positions within one turn does.
#[derive(Debug)]
pub struct FakeMotor {
    name: String,
    faults: Faults,
    state: Mutex<FakeMotorState>,
}

#[derive(Debug)]
struct FakeMotorState {
    position: f64,
    target: f64,
    arrive_at: Option<Instant>,
    move_time: Duration,
    stop_error: f64,
    stall_next_move: bool,
    last_turn: f64,
}

/// The counts per turn of a [`FakeMotor`].
pub const FAKE_MOTOR_COUNTS: u32 = 1 << 22;

impl FakeMotor {
    /// Creates a motor at position 0 whose moves take `move_time`.
    pub fn new(name: &str, move_time: Duration) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            faults: Faults::default(),
            state: Mutex::new(FakeMotorState {
                position: 0.0,
                target: 0.0,
                arrive_at: None,
                move_time,
                stop_error: 0.0,
                stall_next_move: false,
                last_turn: 0.0,
            }),
        })
    }

    /// Makes every later move stop `error` radians beyond its target.
    pub fn set_stop_error(&self, error: f64) {
        lock(&self.state).stop_error = error;
    }

    /// Makes the next move stall halfway.
    pub fn stall_next_move(&self) {
        lock(&self.state).stall_next_move = true;
    }

    /// Returns how far (radians, ≥ 0) the last move started turned the axis.
    pub fn last_turn(&self) -> f64 {
        lock(&self.state).last_turn
    }

    /// Returns the true position now, in radians.
    pub fn position(&self) -> f64 {
        let mut s = lock(&self.state);
        Self::advance(&mut s);
        s.position
    }

    fn advance(s: &mut FakeMotorState) {
        if let Some(t) = s.arrive_at
            && Instant::now() >= t
        {
            s.position = s.target;
            s.arrive_at = None;
        }
    }
}

fake_device!(FakeMotor, DeviceKind::Motor);

#[async_trait]
impl MotorAxis for FakeMotor {
    async fn start_move(&self, target: f64) -> DeviceResult<()> {
        self.fault()?;
        let mut s = lock(&self.state);
        Self::advance(&mut s);
        let target = target.rem_euclid(TAU);
        s.last_turn = (target - s.position).abs();
        if std::mem::take(&mut s.stall_next_move) {
            s.position = (s.position + target) / 2.0;
            s.target = f64::NAN;
            s.arrive_at = None;
            return Ok(());
        }
        s.target = (target + s.stop_error).rem_euclid(TAU);
        s.arrive_at = Some(Instant::now() + s.move_time);
        Ok(())
    }

    async fn state(&self) -> DeviceResult<MotorState> {
        self.fault()?;
        let mut s = lock(&self.state);
        Self::advance(&mut s);
        let stalled = s.target.is_nan();
        let status = diflux_protocol::motor::MotorStatus {
            moving: s.arrive_at.is_some(),
            in_position: s.arrive_at.is_none() && !stalled,
            fault: false,
            stall: stalled,
            homed: true,
        };
        Ok(MotorState {
            moving: status.moving,
            in_position: status.in_position,
            fault: status.fault,
            stall: status.stall,
            homed: status.homed,
            position: s.position,
            fault_code: u16::from(stalled),
            // The word the default controller would report for this state.
            status_word: diflux_protocol::motor::MotorProfile::default().encode_status(&status),
        })
    }

    async fn stop(&self) -> DeviceResult<()> {
        self.fault()?;
        let mut s = lock(&self.state);
        Self::advance(&mut s);
        s.target = s.position;
        s.arrive_at = None;
        Ok(())
    }

    async fn reset(&self) -> DeviceResult<()> {
        self.fault()?;
        let mut s = lock(&self.state);
        if s.target.is_nan() {
            s.target = s.position;
        }
        Ok(())
    }

    async fn set_motion(&self, speed_deg_s: f64, accel_deg_s2: f64) -> DeviceResult<()> {
        self.fault()?;
        if !(speed_deg_s > 0.0 && accel_deg_s2 > 0.0) {
            return Err(self.error(DeviceErrorKind::InvalidArgument(format!(
                "speed {speed_deg_s} deg/s, acceleration {accel_deg_s2} deg/s2"
            ))));
        }
        Ok(())
    }

    fn resolution(&self) -> f64 {
        TAU / f64::from(FAKE_MOTOR_COUNTS)
    }

    fn poll_interval(&self) -> Duration {
        Duration::from_millis(1)
    }
}

/// An encoder reading a [`FakeMotor`]'s true position plus a zero offset, quantised.
#[derive(Debug)]
pub struct FakeEncoder {
    name: String,
    faults: Faults,
    motor: Arc<FakeMotor>,
    counts_per_rev: u32,
    offset: Mutex<f64>,
    stuck: Mutex<Option<u32>>,
}

impl FakeEncoder {
    /// Creates an encoder on `motor`'s axis with `counts_per_rev` counts.
    pub fn following(name: &str, motor: Arc<FakeMotor>, counts_per_rev: u32) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            faults: Faults::default(),
            motor,
            counts_per_rev,
            offset: Mutex::new(0.0),
            stuck: Mutex::new(None),
        })
    }

    /// Sets the zero offset (radians) added to the motor's true position.
    pub fn set_offset(&self, offset: f64) {
        *lock(&self.offset) = offset;
    }

    /// Freezes the count at its present value (or releases it).
    pub fn set_stuck(&self, stuck: bool) {
        let now = stuck.then(|| self.counts_now());
        *lock(&self.stuck) = now;
    }

    fn counts_now(&self) -> u32 {
        let a = (self.motor.position() + *lock(&self.offset)).rem_euclid(TAU);
        ((a / TAU * f64::from(self.counts_per_rev)).floor() as u64 % u64::from(self.counts_per_rev))
            as u32
    }
}

fake_device!(FakeEncoder, DeviceKind::Encoder);

#[async_trait]
impl Encoder for FakeEncoder {
    async fn read(&self) -> DeviceResult<EncoderReading> {
        self.fault()?;
        let counts = lock(&self.stuck).unwrap_or_else(|| self.counts_now());
        Ok(EncoderReading {
            counts,
            angle: f64::from(counts) / f64::from(self.counts_per_rev) * TAU,
            at: Instant::now(),
        })
    }

    fn resolution(&self) -> f64 {
        TAU / f64::from(self.counts_per_rev)
    }
}

type ValueFn<T> = Box<dyn Fn() -> T + Send + Sync>;

/// An inclinometer whose dips come from a closure.
pub struct FakeInclinometer {
    name: String,
    faults: Faults,
    value: ValueFn<Tilt>,
}

impl FakeInclinometer {
    /// Creates a fake whose readings are `value()`.
    pub fn new(name: &str, value: impl Fn() -> Tilt + Send + Sync + 'static) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            faults: Faults::default(),
            value: Box::new(value),
        })
    }
}

fake_device!(FakeInclinometer, DeviceKind::Inclinometer);

#[async_trait]
impl Inclinometer for FakeInclinometer {
    async fn read(&self) -> DeviceResult<Tilt> {
        self.fault()?;
        Ok((self.value)())
    }
}

/// Fluxgate electronics whose field comes from a closure (a forward model, say).
pub struct FakeFluxgate {
    name: String,
    faults: Faults,
    value: ValueFn<f64>,
    range_nt: f64,
}

impl FakeFluxgate {
    /// Creates a fake reading `field()` nT, saturating beyond ±`range_nt`.
    pub fn new(
        name: &str,
        range_nt: f64,
        field: impl Fn() -> f64 + Send + Sync + 'static,
    ) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            faults: Faults::default(),
            value: Box::new(field),
            range_nt,
        })
    }
}

fake_device!(FakeFluxgate, DeviceKind::Fluxgate);

#[async_trait]
impl Fluxgate for FakeFluxgate {
    async fn measure(&self, samples: u16) -> DeviceResult<FluxgateReading> {
        self.fault()?;
        if samples == 0 {
            return Err(self.error(DeviceErrorKind::InvalidArgument("0 samples".into())));
        }
        let v = (self.value)();
        if v.abs() > self.range_nt {
            return Err(self.error(DeviceErrorKind::Saturated));
        }
        Ok(FluxgateReading {
            mean_nt: v,
            std_nt: 0.0,
            samples,
            status: 0,
        })
    }
}

/// A mark detector whose return signal comes from a closure.
pub struct FakeMarkDetector {
    name: String,
    faults: Faults,
    value: ValueFn<f64>,
    threshold: f64,
}

impl FakeMarkDetector {
    /// Creates a fake whose level is `level()`, detected above `threshold`.
    pub fn new(
        name: &str,
        threshold: f64,
        level: impl Fn() -> f64 + Send + Sync + 'static,
    ) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            faults: Faults::default(),
            value: Box::new(level),
            threshold,
        })
    }
}

fake_device!(FakeMarkDetector, DeviceKind::MarkDetector);

#[async_trait]
impl MarkDetector for FakeMarkDetector {
    async fn read(&self) -> DeviceResult<MarkSignal> {
        self.fault()?;
        let level = (self.value)();
        Ok(MarkSignal {
            level,
            detected: level >= self.threshold,
        })
    }
}

/// A scalar magnetometer producing a reading from a closure every `period`.
pub struct FakeScalar {
    name: String,
    faults: Faults,
    value: ValueFn<f64>,
    period: Duration,
    latest: Mutex<Option<ScalarReading>>,
}

impl FakeScalar {
    /// Creates a fake whose readings are `field()` nT, one per `period`.
    pub fn new(
        name: &str,
        period: Duration,
        field: impl Fn() -> f64 + Send + Sync + 'static,
    ) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            faults: Faults::default(),
            value: Box::new(field),
            period,
            latest: Mutex::new(None),
        })
    }
}

fake_device!(FakeScalar, DeviceKind::Scalar);

#[async_trait]
impl ScalarMagnetometer for FakeScalar {
    async fn next_reading(&self, timeout: Duration) -> DeviceResult<ScalarReading> {
        self.fault()?;
        if self.period > timeout {
            tokio::time::sleep(timeout).await;
            return Err(self.error(crate::error::LinkError::Timeout(timeout).into()));
        }
        tokio::time::sleep(self.period).await;
        let r = ScalarReading {
            field_nt: (self.value)(),
            device_time_ms: None,
            at: Instant::now(),
        };
        *lock(&self.latest) = Some(r);
        Ok(r)
    }

    fn latest(&self) -> Option<ScalarReading> {
        *lock(&self.latest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::LinkError;

    #[tokio::test]
    async fn motor_and_encoder_follow_each_other() {
        let m = FakeMotor::new("motor_azimuth", Duration::from_millis(5));
        let e = FakeEncoder::following("encoder_azimuth", m.clone(), 1 << 24);
        m.set_stop_error(1e-3);
        let s = m.move_to(1.0, Duration::from_secs(1)).await.unwrap();
        assert!(s.in_position && !s.moving);
        assert!((s.position - 1.001).abs() < 1e-12);
        let r = e.read().await.unwrap();
        assert!((r.angle - 1.001).abs() <= e.resolution());
        assert!(r.angle <= 1.001);
        e.set_stuck(true);
        m.move_to(2.0, Duration::from_secs(1)).await.unwrap();
        assert_eq!(e.read().await.unwrap().counts, r.counts);
    }

    #[tokio::test]
    async fn stall_is_reported_with_the_name() {
        let m = FakeMotor::new("motor_elevation", Duration::from_millis(1));
        m.stall_next_move();
        let err = m.move_to(1.0, Duration::from_secs(1)).await.unwrap_err();
        assert_eq!(err.device, "motor_elevation");
        assert!(matches!(err.kind, DeviceErrorKind::MotorStall { .. }));
        m.reset().await.unwrap();
        m.move_to(1.0, Duration::from_secs(1)).await.unwrap();
    }

    #[tokio::test]
    async fn queued_faults_come_once() {
        let f = FakeFluxgate::new("fluxgate", 2000.0, || 12.5);
        f.faults()
            .push(LinkError::Timeout(Duration::from_millis(5)).into());
        let e = f.measure(10).await.unwrap_err();
        assert_eq!(e.to_string(), "fluxgate: no reply within 5 ms");
        assert_eq!(f.measure(10).await.unwrap().mean_nt, 12.5);
        let sat = FakeFluxgate::new("fluxgate", 2000.0, || 2500.0);
        assert_eq!(
            sat.measure(10).await.unwrap_err().kind,
            DeviceErrorKind::Saturated
        );
    }

    #[tokio::test]
    async fn scalar_mark_and_inclinometer_values() {
        let s = FakeScalar::new("scalar", Duration::from_millis(1), || 48_000.0);
        assert!(s.latest().is_none());
        let r = s.next_reading(Duration::from_secs(1)).await.unwrap();
        assert_eq!(r.field_nt, 48_000.0);
        assert_eq!(s.latest(), Some(r));
        let m = FakeMarkDetector::new("mark", 0.5, || 0.8);
        assert!(m.read().await.unwrap().detected);
        let i = FakeInclinometer::new("inclinometer", || Tilt {
            along: 1e-4,
            across: -2e-4,
            temperature_c: None,
        });
        assert_eq!(i.read().await.unwrap().across, -2e-4);
        assert_eq!(i.identify().await.unwrap().firmware, "0");
    }
}
