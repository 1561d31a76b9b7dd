//! Motor controller of one axis, a Modbus slave (`MotorProfile`).

use std::time::Duration;

use async_trait::async_trait;
use diflux_protocol::motor::{MotorCommand, MotorProfile};

use super::{ModbusUnit, protocol_kind};
use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Identity, Location, MotorAxis, MotorState};

/// A motor controller driven over Modbus.
#[derive(Debug, Clone)]
pub struct ModbusMotor {
    unit: ModbusUnit,
    profile: MotorProfile,
    poll: Duration,
    speed_deg_s: f64,
    accel_deg_s2: f64,
}

impl ModbusMotor {
    pub(crate) fn new(
        unit: ModbusUnit,
        profile: MotorProfile,
        poll: Duration,
        speed_deg_s: f64,
        accel_deg_s2: f64,
    ) -> Self {
        Self {
            unit,
            profile,
            poll,
            speed_deg_s,
            accel_deg_s2,
        }
    }

    /// The profile in use.
    pub fn profile(&self) -> &MotorProfile {
        &self.profile
    }

    async fn command(&self, c: MotorCommand) -> DeviceResult<()> {
        self.unit.write(self.profile.write_command(c)).await
    }
}

#[async_trait]
impl Device for ModbusMotor {
    fn name(&self) -> &str {
        &self.unit.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::Motor
    }

    fn location(&self) -> Location {
        self.unit.location()
    }

    async fn identify(&self) -> DeviceResult<Identity> {
        self.unit
            .identity(Some(self.profile.model), Some(self.profile.firmware))
            .await
    }

    async fn check(&self) -> DeviceResult<String> {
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
        let what = match (s.moving, s.in_position) {
            (true, _) => "moving",
            (false, true) => "in position",
            (false, false) => "stopped",
        };
        Ok(format!(
            "{what} at {:.4} deg{}",
            s.position.to_degrees(),
            if s.homed { ", homed" } else { "" }
        ))
    }
}

#[async_trait]
impl MotorAxis for ModbusMotor {
    async fn start_move(&self, target: f64) -> DeviceResult<()> {
        if !target.is_finite() {
            return Err(self.error(DeviceErrorKind::InvalidArgument(format!(
                "target {target} rad"
            ))));
        }
        // Speed and acceleration are written before every move: a controller that was
        // power-cycled since the last move would otherwise run at its power-on defaults.
        self.set_motion(self.speed_deg_s, self.accel_deg_s2).await?;
        let counts = self.profile.angle_to_counts(target);
        self.unit.write(self.profile.write_target(counts)).await?;
        self.command(MotorCommand::MoveAbsolute).await
    }

    async fn state(&self) -> DeviceResult<MotorState> {
        let p = &self.profile;
        // Status before position: where the registers are too far apart for one request, a
        // move that ends between the two reads must not pair "stopped" with a position from
        // before the end (the caller takes a stopped axis's position as final).
        let regs = self
            .unit
            .read_many(&[(p.status, 1), (p.fault_code, 1), (p.actual_position, 2)])
            .await?;
        let counts = p
            .decode_position(&regs[2])
            .map_err(|e| self.error(protocol_kind(e)))?;
        let position = p
            .counts_to_angle(counts)
            .map_err(|e| self.error(protocol_kind(e)))?;
        let st = p.decode_status(regs[0][0]);
        Ok(MotorState {
            moving: st.moving,
            in_position: st.in_position,
            fault: st.fault,
            stall: st.stall,
            homed: st.homed,
            position,
            fault_code: regs[1][0],
            status_word: regs[0][0],
        })
    }

    async fn stop(&self) -> DeviceResult<()> {
        self.command(MotorCommand::Stop).await
    }

    async fn reset(&self) -> DeviceResult<()> {
        self.command(MotorCommand::Reset).await
    }

    async fn set_motion(&self, speed_deg_s: f64, accel_deg_s2: f64) -> DeviceResult<()> {
        let bad = |e| self.error(DeviceErrorKind::InvalidArgument(format!("{e}")));
        let speed = self.profile.write_speed(speed_deg_s).map_err(bad)?;
        let accel = self.profile.write_acceleration(accel_deg_s2).map_err(bad)?;
        self.unit.write(speed).await?;
        self.unit.write(accel).await
    }

    fn resolution(&self) -> f64 {
        std::f64::consts::TAU / f64::from(self.profile.counts_per_rev)
    }

    fn poll_interval(&self) -> Duration {
        self.poll
    }
}
