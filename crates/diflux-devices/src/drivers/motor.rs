//! Motor controller of one axis, a Modbus slave described by a [`DriveDescription`]: its
//! commands are the description's sequences of register writes and waits.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use async_trait::async_trait;
use diflux_protocol::drive::{DriveDescription, Step};
use diflux_protocol::modbus::{RegRef, Request};
use diflux_protocol::motor::angle_to_counts;
use tokio::time::Instant;

use super::{ModbusUnit, protocol_kind};
use crate::error::{DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Identity, Location, MotorAxis, MotorState};

/// A motor controller driven over Modbus.
#[derive(Debug)]
pub struct ModbusMotor {
    unit: ModbusUnit,
    drive: DriveDescription,
    poll: Duration,
    speed_deg_s: f64,
    accel_deg_s2: f64,
    /// Whether the enable sequence has run since start-up or the last reset.
    enabled: AtomicBool,
}

impl ModbusMotor {
    pub(crate) fn new(
        unit: ModbusUnit,
        drive: DriveDescription,
        poll: Duration,
        speed_deg_s: f64,
        accel_deg_s2: f64,
    ) -> Self {
        Self {
            unit,
            drive,
            poll,
            speed_deg_s,
            accel_deg_s2,
            enabled: AtomicBool::new(false),
        }
    }

    /// The drive description in use.
    pub fn drive(&self) -> &DriveDescription {
        &self.drive
    }

    /// Carries out the steps of one command; `target` (counts) for its target step.
    async fn run(&self, steps: &[Step], target: Option<i64>) -> DeviceResult<()> {
        let bad = |e| self.error(DeviceErrorKind::InvalidArgument(format!("{e}")));
        for step in steps {
            match step {
                Step::Write { register, value } => {
                    self.unit
                        .write(Request::WriteSingle {
                            address: *register,
                            value: *value,
                        })
                        .await?
                }
                Step::Target => {
                    let counts = target.ok_or_else(|| {
                        self.error(DeviceErrorKind::InvalidArgument(
                            "a target step outside a move".into(),
                        ))
                    })?;
                    let request =
                        DriveDescription::write_request(&self.drive.target, counts as f64)
                            .map_err(bad)?;
                    self.unit.write(request).await?
                }
                Step::Speed => {
                    self.write_scaled(&self.drive.speed, self.speed_deg_s)
                        .await?
                }
                Step::Acceleration => {
                    self.write_scaled(&self.drive.acceleration, self.accel_deg_s2)
                        .await?
                }
                Step::Wait {
                    bit,
                    set,
                    timeout_ms,
                } => {
                    self.wait_bit(*bit, *set, Duration::from_millis(*timeout_ms))
                        .await?
                }
            }
        }
        Ok(())
    }

    async fn write_scaled(
        &self,
        quantity: &Option<diflux_protocol::regmap::Quantity>,
        value: f64,
    ) -> DeviceResult<()> {
        // A drive without the register keeps its own setting.
        let Some(q) = quantity else { return Ok(()) };
        let request = DriveDescription::write_request(q, value)
            .map_err(|e| self.error(DeviceErrorKind::InvalidArgument(format!("{e}"))))?;
        self.unit.write(request).await
    }

    /// Polls the status word until `bit` reads `set`. A fault meanwhile ends the wait with
    /// the fault (unless the wait is for the fault bit itself, as a reset's is).
    async fn wait_bit(&self, bit: u8, set: bool, timeout: Duration) -> DeviceResult<()> {
        let deadline = Instant::now() + timeout;
        let fault = self.drive.flags.fault;
        loop {
            let word = self.unit.read(self.drive.status, 1).await?[0];
            if (bit < 16 && word & (1 << bit) != 0) == set {
                return Ok(());
            }
            if fault.bit != bit && fault.get(word) {
                let fault_code = match self.drive.fault_code {
                    Some(r) => self.unit.read(r, 1).await?[0],
                    None => 0,
                };
                return Err(self.error(DeviceErrorKind::MotorFault {
                    status_word: word,
                    fault_code,
                }));
            }
            if Instant::now() >= deadline {
                return Err(self.error(DeviceErrorKind::Implausible(format!(
                    "status bit {bit} not {} within {} ms (status word {word:#06x})",
                    if set { "set" } else { "clear" },
                    timeout.as_millis()
                ))));
            }
            tokio::time::sleep(self.poll).await;
        }
    }

    async fn enable(&self) -> DeviceResult<()> {
        if self.enabled.load(Ordering::Relaxed) && self.still_enabled().await? {
            return Ok(());
        }
        self.run(&self.drive.enable, None).await?;
        self.enabled.store(true, Ordering::Relaxed);
        Ok(())
    }

    /// Whether the drive still shows the status its `enable` sequence ends by waiting for
    /// (CiA 402: statusword bit 2, operation enabled). A drive that has left that state
    /// since — a quick stop that ends in "switch on disabled", its own stop input, a power
    /// cycle — is enabled again before the next move instead of ignoring the move's
    /// set-point. Without such a wait there is nothing to check.
    async fn still_enabled(&self) -> DeviceResult<bool> {
        let last_wait = self.drive.enable.iter().rev().find_map(|s| match s {
            Step::Wait { bit, set, .. } => Some((*bit, *set)),
            _ => None,
        });
        let Some((bit, set)) = last_wait else {
            return Ok(true);
        };
        let word = self.unit.read(self.drive.status, 1).await?[0];
        Ok((bit < 16 && word & (1 << bit) != 0) == set)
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
            .identity(self.drive.model, self.drive.firmware)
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
        self.enable().await?;
        // Speed and acceleration are among the move's steps: a controller that was
        // power-cycled since the last move would otherwise run at its power-on defaults.
        let counts = angle_to_counts(target, self.drive.counts_per_rev);
        self.run(&self.drive.move_to, Some(i64::from(counts))).await
    }

    async fn state(&self) -> DeviceResult<MotorState> {
        let d = &self.drive;
        // Status before position: where the registers are too far apart for one request, a
        // move that ends between the two reads must not pair "stopped" with a position from
        // before the end (the caller takes a stopped axis's position as final).
        let mut ranges: Vec<(RegRef, u16)> = vec![(d.status, 1)];
        ranges.extend(d.fault_code.map(|r| (r, 1)));
        ranges.push((d.actual_position.at(), d.actual_position.registers()));
        let regs = self.unit.read_many(&ranges).await?;
        let raw = d
            .actual_position
            .decode_raw(&regs[regs.len() - 1])
            .map_err(|e| self.error(protocol_kind(e)))?;
        let cpr = f64::from(d.counts_per_rev);
        if !(0.0..cpr).contains(&raw) {
            return Err(self.error(DeviceErrorKind::Implausible(format!(
                "motor position {raw} counts not in [0, {}]",
                d.counts_per_rev - 1
            ))));
        }
        let word = regs[0][0];
        let st = d.flags.decode(word);
        Ok(MotorState {
            moving: st.moving,
            in_position: st.in_position,
            fault: st.fault,
            stall: st.stall,
            homed: st.homed,
            position: raw / cpr * std::f64::consts::TAU,
            fault_code: if d.fault_code.is_some() {
                regs[1][0]
            } else {
                0
            },
            status_word: word,
        })
    }

    async fn stop(&self) -> DeviceResult<()> {
        self.run(&self.drive.stop, None).await
    }

    async fn reset(&self) -> DeviceResult<()> {
        self.run(&self.drive.reset, None).await?;
        self.enabled.store(false, Ordering::Relaxed);
        Ok(())
    }

    async fn set_motion(&self, speed_deg_s: f64, accel_deg_s2: f64) -> DeviceResult<()> {
        self.write_scaled(&self.drive.speed, speed_deg_s).await?;
        self.write_scaled(&self.drive.acceleration, accel_deg_s2)
            .await
    }

    fn resolution(&self) -> f64 {
        std::f64::consts::TAU / f64::from(self.drive.counts_per_rev)
    }

    fn poll_interval(&self) -> Duration {
        self.poll
    }
}
