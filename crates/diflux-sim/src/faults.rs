//! Fault injection, scriptable from tests through a cloneable handle.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use diflux_protocol::ExceptionCode;
use serde::Serialize;
use tokio::sync::watch;

use crate::clock::SimClock;
use crate::config::RandomFaultsConfig;
use crate::rng::Rng;
use crate::world::{AxisId, LinkEntry, World};

/// A simulated device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum DeviceId {
    /// Azimuth motor controller.
    MotorAzimuth,
    /// Elevation motor controller.
    MotorElevation,
    /// Azimuth encoder.
    EncoderAzimuth,
    /// Elevation encoder.
    EncoderElevation,
    /// Inclinometer.
    Inclinometer,
    /// Fluxgate electronics.
    Fluxgate,
    /// Laser mark detector.
    Mark,
    /// Scalar magnetometer.
    Scalar,
}

impl DeviceId {
    /// All devices.
    pub const ALL: [DeviceId; 8] = [
        DeviceId::MotorAzimuth,
        DeviceId::MotorElevation,
        DeviceId::EncoderAzimuth,
        DeviceId::EncoderElevation,
        DeviceId::Inclinometer,
        DeviceId::Fluxgate,
        DeviceId::Mark,
        DeviceId::Scalar,
    ];
}

/// A port the simulator serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Port {
    /// The RS-485 bus pseudo-terminal.
    Rs485,
    /// The Modbus TCP listener.
    Tcp,
    /// The inclinometer's pseudo-terminal.
    Inclinometer,
    /// The fluxgate's pseudo-terminal.
    Fluxgate,
    /// The mark detector's pseudo-terminal.
    Mark,
    /// The scalar magnetometer's pseudo-terminal.
    Scalar,
    /// The SCPI voltmeter's TCP listener (served when the station reads its fluxgate
    /// through one).
    Scpi,
}

impl Port {
    /// All ports.
    pub const ALL: [Port; 7] = [
        Port::Rs485,
        Port::Tcp,
        Port::Inclinometer,
        Port::Fluxgate,
        Port::Mark,
        Port::Scalar,
        Port::Scpi,
    ];

    /// The symlink name in the simulator's directory (none for TCP).
    pub fn link_name(self) -> Option<&'static str> {
        match self {
            Port::Rs485 => Some("rs485"),
            Port::Tcp | Port::Scpi => None,
            Port::Inclinometer => Some("inclinometer"),
            Port::Fluxgate => Some("fluxgate"),
            Port::Mark => Some("mark"),
            Port::Scalar => Some("scalar"),
        }
    }
}

/// A fault in a device's replies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkFault {
    /// The device does not answer (the scalar magnetometer stops streaming).
    NoReply,
    /// The device answers after this extra real-time delay.
    LateReply(Duration),
    /// Random bytes instead of the reply.
    Garbage,
    /// The reply with a wrong CRC (RTU) or checksum (ASCII); over TCP, random bytes.
    BadChecksum,
    /// A Modbus exception reply with this code (Modbus devices only).
    Exception(ExceptionCode),
}

/// Handle to inject and clear faults while the simulator runs.
#[derive(Clone)]
pub struct Faults {
    pub(crate) world: Arc<Mutex<World>>,
    pub(crate) clock: SimClock,
    pub(crate) ports: Arc<HashMap<Port, watch::Sender<bool>>>,
}

impl Faults {
    fn world(&self) -> std::sync::MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Applies `fault` to the next `times` replies of `dev` (`None` = until cleared).
    pub fn link(&self, dev: DeviceId, fault: LinkFault, times: Option<u32>) {
        if times == Some(0) {
            return;
        }
        self.world().link.insert(
            dev,
            LinkEntry {
                fault,
                remaining: times,
            },
        );
    }

    /// Removes the link fault of `dev`.
    pub fn clear_link(&self, dev: DeviceId) {
        self.world().link.remove(&dev);
    }

    /// Makes a port disappear (symlink removed, pseudo-terminal closed, or the TCP listener and
    /// its connections closed) until `reappear`.
    pub fn disappear(&self, port: Port) {
        if let Some(tx) = self.ports.get(&port) {
            tx.send_replace(false);
        }
    }

    /// Brings a port back (a new pseudo-terminal behind the same symlink, or the same TCP port).
    pub fn reappear(&self, port: Port) {
        if let Some(tx) = self.ports.get(&port) {
            tx.send_replace(true);
        }
    }

    /// Makes a port disappear for `real` time, then come back.
    pub fn disappear_for(&self, port: Port, real: Duration) {
        self.disappear(port);
        let me = self.clone();
        tokio::spawn(async move {
            tokio::time::sleep(real).await;
            me.reappear(port);
        });
    }

    /// Whether a port is currently present.
    pub fn is_present(&self, port: Port) -> bool {
        self.ports.get(&port).is_some_and(|tx| *tx.borrow())
    }

    /// The next move of `axis` stalls part-way (stall and fault bits, fault code 1).
    pub fn motor_stall(&self, axis: AxisId) {
        self.world().axes[axis as usize].stall_next = true;
    }

    /// The controller of `axis` reports a drive fault now (fault bit, fault code 2).
    pub fn motor_fault(&self, axis: AxisId) {
        let t = self.clock.now_s();
        self.world().motor_fault(axis, t);
    }

    /// Freezes the encoder of `axis` at its current count (status stays valid), or releases it.
    pub fn encoder_stuck(&self, axis: AxisId, stuck: bool) {
        let t = self.clock.now_s();
        self.world().set_encoder_stuck(axis, stuck, t);
    }

    /// Forces every fluxgate sample to the end of the linear range (saturated flag), or stops.
    pub fn fluxgate_saturation(&self, on: bool) {
        self.world().fluxgate_saturate = on;
    }

    /// Forces the inclinometer's x axis out of range (flag set, value clamped), or stops.
    pub fn inclinometer_out_of_range(&self, on: bool) {
        self.world().inclinometer_out_of_range = on;
    }

    /// Writes the next `seconds` of instrument time as missing (99999.00) in the variometer files.
    pub fn variometer_gap(&self, seconds: f64) {
        let t = self.clock.now_s();
        self.world().variometer_gap_until = t + seconds;
    }

    /// Clears every fault (ports come back, physical faults end; a motor in fault stays in
    /// fault until its controller is reset, as real hardware does).
    pub fn clear_all(&self) {
        {
            let t = self.clock.now_s();
            let mut w = self.world();
            w.link.clear();
            w.fluxgate_saturate = false;
            w.inclinometer_out_of_range = false;
            w.variometer_gap_until = f64::NEG_INFINITY;
            for a in [AxisId::Azimuth, AxisId::Elevation] {
                w.set_encoder_stuck(a, false, t);
                w.axes[a as usize].stall_next = false;
            }
        }
        for p in Port::ALL {
            self.reappear(p);
        }
    }
}

impl Faults {
    /// Injects faults at random as `config` describes, until the simulator stops: the
    /// waits between faults are exponential in instrument time, so the faults arrive at the
    /// configured mean rates whatever the clock's speed, and `seed` reproduces them.
    pub(crate) async fn inject_at_random(self, config: RandomFaultsConfig, seed: u64) {
        let rate = config.link_faults_per_hour + config.port_losses_per_hour;
        if rate <= 0.0 {
            return;
        }
        // A stream apart from the physics', so that faults do not change the measurements.
        let mut rng = Rng::new(seed ^ 0x5eed_fa17);
        let pick = |rng: &mut Rng, n: usize| (rng.next_u64() % n as u64) as usize;
        loop {
            let wait_s = rng.exponential(3600.0 / rate);
            self.clock.sleep(wait_s).await;
            if rng.uniform() * rate < config.link_faults_per_hour {
                let dev = DeviceId::ALL[pick(&mut rng, DeviceId::ALL.len())];
                let fault = match pick(&mut rng, 5) {
                    0 => LinkFault::NoReply,
                    1 => LinkFault::LateReply(Duration::from_millis(500)),
                    2 => LinkFault::Garbage,
                    3 => LinkFault::BadChecksum,
                    _ => LinkFault::Exception(ExceptionCode::ServerDeviceBusy),
                };
                let times = 1 + pick(&mut rng, config.max_replies as usize) as u32;
                tracing::info!(?dev, ?fault, times, "fault injected");
                self.link(dev, fault, Some(times));
            } else {
                // The ports every simulated station serves (not the voltmeter's socket, which
                // only some have), so that a seed loses the same ports on every station.
                let ports: Vec<Port> = Port::ALL.into_iter().filter(|p| *p != Port::Scpi).collect();
                let port = ports[pick(&mut rng, ports.len())];
                let gone = Duration::from_secs_f64(rng.range(0.1, config.max_port_loss_s));
                tracing::info!(?port, ?gone, "port loss injected");
                self.disappear_for(port, gone);
            }
        }
    }
}
