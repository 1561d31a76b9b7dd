//! One trait per device kind, in physical units (radians, nT), independent of transports and
//! byte formats. Drivers, fakes and anything the sequencer drives implement these.

use std::time::Duration;

use async_trait::async_trait;
pub use diflux_protocol::fluxgate::FluxgateReading;
use tokio::time::Instant;

use crate::error::{DeviceError, DeviceErrorKind, DeviceResult};

/// Which kind of device something is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DeviceKind {
    /// Motor controller of one axis.
    Motor,
    /// Absolute circle encoder of one axis.
    Encoder,
    /// Two-axis inclinometer on the alidade.
    Inclinometer,
    /// Fluxgate electronics.
    Fluxgate,
    /// Laser mark detector.
    MarkDetector,
    /// Scalar (Overhauser / proton) magnetometer.
    Scalar,
}

impl DeviceKind {
    /// Returns the lower-case name, as configuration and tables spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Motor => "motor",
            Self::Encoder => "encoder",
            Self::Inclinometer => "inclinometer",
            Self::Fluxgate => "fluxgate",
            Self::MarkDetector => "mark_detector",
            Self::Scalar => "scalar",
        }
    }
}

/// What a device says it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Model name or number.
    pub model: String,
    /// Firmware version.
    pub firmware: String,
    /// Serial number, when the device reports one.
    pub serial: Option<String>,
}

impl std::fmt::Display for Identity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} fw {}", self.model, self.firmware)?;
        if let Some(s) = &self.serial {
            write!(f, " s/n {s}")?;
        }
        Ok(())
    }
}

/// Where a device is connected, for tables and messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// Serial port path or TCP address.
    pub port: String,
    /// Modbus unit id, or "-" for a point-to-point line.
    pub address: String,
}

/// What every device offers: its name, where it is, who it is and whether it is healthy.
#[async_trait]
pub trait Device: Send + Sync {
    /// Returns the configured name (its key in the `[devices]` table).
    fn name(&self) -> &str;
    /// Returns the kind of device.
    fn kind(&self) -> DeviceKind;
    /// Returns the port and address.
    fn location(&self) -> Location;
    /// Reads the device's identity.
    async fn identify(&self) -> DeviceResult<Identity>;
    /// Reads the device's status; a device reporting a fault is an error. Returns a short
    /// human-readable summary.
    async fn check(&self) -> DeviceResult<String>;

    /// Makes an error of `kind` that names this device, and counts it in its health.
    fn error(&self, kind: DeviceErrorKind) -> DeviceError {
        crate::health::failure(self.name(), kind)
    }
}

/// The state of a motor axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorState {
    /// Moving or settling.
    pub moving: bool,
    /// Stopped at the target.
    pub in_position: bool,
    /// Drive fault.
    pub fault: bool,
    /// Stall.
    pub stall: bool,
    /// Homing done.
    pub homed: bool,
    /// Controller's actual position, radians in [0, 2π).
    pub position: f64,
    /// Controller's fault code (0 = none).
    pub fault_code: u16,
    /// The raw status word, as the controller reported it.
    pub status_word: u16,
}

/// The motor controller of one axis.
#[async_trait]
pub trait MotorAxis: Device {
    /// Starts a move to `target` radians (absolute, wrapped into [0, 2π)).
    async fn start_move(&self, target: f64) -> DeviceResult<()>;
    /// Reads status and actual position.
    async fn state(&self) -> DeviceResult<MotorState>;
    /// Decelerates and stops.
    async fn stop(&self) -> DeviceResult<()>;
    /// Clears a fault or stall.
    async fn reset(&self) -> DeviceResult<()>;
    /// Sets speed (deg/s) and acceleration (deg/s²) for the next moves.
    async fn set_motion(&self, speed_deg_s: f64, accel_deg_s2: f64) -> DeviceResult<()>;
    /// Returns one count of the controller's position, in radians.
    fn resolution(&self) -> f64;
    /// Returns how often [`MotorAxis::wait_stopped`] polls.
    fn poll_interval(&self) -> Duration {
        Duration::from_millis(20)
    }

    /// Polls until the axis has stopped, within `timeout`. A stall or fault is an error;
    /// stopping anywhere but in position is an error too.
    async fn wait_stopped(&self, timeout: Duration) -> DeviceResult<MotorState> {
        let deadline = Instant::now() + timeout;
        loop {
            let s = self.state().await?;
            if s.stall {
                return Err(self.error(DeviceErrorKind::MotorStall {
                    position_deg: s.position.to_degrees(),
                }));
            }
            if s.fault {
                return Err(self.error(DeviceErrorKind::MotorFault {
                    status_word: s.status_word,
                    fault_code: s.fault_code,
                }));
            }
            if !s.moving {
                if s.in_position {
                    return Ok(s);
                }
                return Err(self.error(DeviceErrorKind::Implausible(format!(
                    "stopped at {:.4} deg without being in position",
                    s.position.to_degrees()
                ))));
            }
            if Instant::now() >= deadline {
                return Err(self.error(DeviceErrorKind::MoveTimeout(timeout)));
            }
            tokio::time::sleep(self.poll_interval()).await;
        }
    }

    /// Moves to `target` radians and waits until the axis has stopped there.
    async fn move_to(&self, target: f64, timeout: Duration) -> DeviceResult<MotorState> {
        self.start_move(target).await?;
        self.wait_stopped(timeout).await
    }
}

/// One encoder reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderReading {
    /// Raw count in [0, counts per revolution).
    pub counts: u32,
    /// Angle in radians, [0, 2π).
    pub angle: f64,
    /// When the reply arrived.
    pub at: Instant,
}

/// The absolute circle encoder of one axis.
#[async_trait]
pub trait Encoder: Device {
    /// Reads the position. A jump faster than the axis can move is an error.
    async fn read(&self) -> DeviceResult<EncoderReading>;
    /// Returns the resolution, in radians per count.
    fn resolution(&self) -> f64;
}

/// Two dips of the alidade, radians (positive: the axis's positive end down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tilt {
    /// Dip along the sensor azimuth (x).
    pub along: f64,
    /// Dip across it (y).
    pub across: f64,
    /// Sensor temperature, °C, when reported.
    pub temperature_c: Option<f64>,
}

/// The two-axis inclinometer on the alidade.
#[async_trait]
pub trait Inclinometer: Device {
    /// Reads both dips. A reading outside the measuring range is an error.
    async fn read(&self) -> DeviceResult<Tilt>;
}

/// The fluxgate electronics.
#[async_trait]
pub trait Fluxgate: Device {
    /// Averages `samples` samples. Saturation and an electronics fault are errors, so a
    /// reading returned has neither status bit set.
    async fn measure(&self, samples: u16) -> DeviceResult<FluxgateReading>;
}

/// The laser mark detector's return signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkSignal {
    /// Return signal, as the profile scales it (fraction of full scale by default).
    pub level: f64,
    /// Whether the detector reports the return above its threshold.
    pub detected: bool,
}

/// The laser mark detector.
#[async_trait]
pub trait MarkDetector: Device {
    /// Reads the return signal.
    async fn read(&self) -> DeviceResult<MarkSignal>;
}

/// One scalar magnetometer reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarReading {
    /// Total field, nT.
    pub field_nt: f64,
    /// Time the device stamped on the reading, Unix milliseconds (UTC), when it sends one.
    pub device_time_ms: Option<i64>,
    /// When the line arrived.
    pub at: Instant,
}

/// The scalar magnetometer, streaming readings.
#[async_trait]
pub trait ScalarMagnetometer: Device {
    /// Waits for the next reading that arrives after this call, within `timeout`.
    async fn next_reading(&self, timeout: Duration) -> DeviceResult<ScalarReading>;
    /// Returns the most recent reading received, if any.
    fn latest(&self) -> Option<ScalarReading>;
}
