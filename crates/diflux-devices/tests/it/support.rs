//! Running the simulator for a test and pointing the drivers at it.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use diflux_devices::config::{DevicesConfig, Endpoints, ModbusVia};
use diflux_devices::transport::BackoffConfig;
use diflux_devices::{DeviceError, DeviceErrorKind, Devices};
use diflux_sim::{SimConfig, SimHandle, Simulator};

/// Instrument seconds per real second in these tests: a 180° turn at 10 °/s takes 0.18 s.
pub const SPEED: f64 = 100.0;

/// Request timeout of the Modbus devices in these tests.
pub const MODBUS_TIMEOUT_MS: u64 = 250;
/// Query timeout of the ASCII devices in these tests.
pub const ASCII_TIMEOUT_MS: u64 = 400;

/// A simulator in its own directory, removed when dropped.
pub struct Sim {
    pub handle: Option<SimHandle>,
    pub dir: PathBuf,
    /// The profiles the simulator speaks.
    pub profiles: diflux_protocol::DeviceProfiles,
}

impl Sim {
    pub fn handle(&self) -> &SimHandle {
        self.handle.as_ref().expect("running")
    }

    pub fn faults(&self) -> diflux_sim::Faults {
        self.handle().faults()
    }

    pub fn endpoints(&self) -> Endpoints {
        self.handle().devices().endpoints()
    }

    /// The drivers' configuration for this simulator, with short backoff and timeouts short
    /// enough for fault tests to run quickly, long enough for a loaded 2-core machine.
    pub fn config(&self, via: ModbusVia) -> DevicesConfig {
        let mut c = DevicesConfig::for_endpoints(&self.endpoints(), &self.profiles, SPEED, via);
        let fast = BackoffConfig {
            initial_ms: 20,
            max_ms: 200,
        };
        for b in c.buses.values_mut() {
            b.backoff = fast;
        }
        for m in [&mut c.motor_azimuth, &mut c.motor_elevation] {
            m.timeout_ms = MODBUS_TIMEOUT_MS;
        }
        for e in [&mut c.encoder_azimuth, &mut c.encoder_elevation] {
            e.timeout_ms = MODBUS_TIMEOUT_MS;
            // Just above the simulated motors' 10 °/s, so that a leaping count is a jump.
            e.max_rate_deg_s = 12.0;
        }
        c.inclinometer.timeout_ms = ASCII_TIMEOUT_MS;
        if let Some(serial) = c.inclinometer.serial.as_mut() {
            serial.backoff = fast;
        }
        c.fluxgate.timeout_ms = ASCII_TIMEOUT_MS;
        if let Some(serial) = c.fluxgate.serial.as_mut() {
            serial.backoff = fast;
        }
        if let Some(m) = c.mark_detector.as_mut() {
            m.timeout_ms = ASCII_TIMEOUT_MS;
            m.serial.backoff = fast;
        }
        if let Some(s) = c.scalar.as_mut() {
            s.timeout_ms = ASCII_TIMEOUT_MS;
            s.serial.backoff = fast;
        }
        c
    }

    pub fn devices(&self, via: ModbusVia) -> Devices {
        diflux_devices::connect(&self.config(via)).expect("valid configuration")
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if let Some(h) = self.handle.take() {
            h.shutdown();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Starts a simulator at [`SPEED`] with its TCP server on a free port.
pub async fn start() -> Sim {
    start_with(|_| {}).await
}

/// Starts a simulator after `tweak` has adjusted its configuration.
pub async fn start_with(tweak: impl FnOnce(&mut SimConfig)) -> Sim {
    static N: AtomicU32 = AtomicU32::new(0);
    let dir = std::env::temp_dir().join(format!(
        "diflux-devices-it-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let mut cfg = SimConfig::default();
    cfg.clock.speed = SPEED;
    cfg.endpoints.tcp_port = 0;
    cfg.variometer.backfill = false;
    tweak(&mut cfg);
    let profiles = cfg.profiles.clone();
    let handle = Simulator::start(cfg, &dir).await.expect("simulator starts");
    Sim {
        handle: Some(handle),
        dir,
        profiles,
    }
}

/// Starts a simulator with no zero offsets in a field of declination 3°, so that the
/// fluxgate, level, reads a null at azimuth 93° (magnetic east) and saturates pointing north.
pub async fn start_ideal() -> Sim {
    start_with(|c| {
        c.instrument.azimuth_zero_deg = 0.0;
        c.instrument.elevation_zero_arcsec = 0.0;
        c.field.declination_deg = 3.0;
    })
    .await
}

/// Retries `f` until it succeeds or `within` has passed; returns the last error otherwise.
pub async fn eventually<T, F, Fut>(within: Duration, mut f: F) -> Result<T, DeviceError>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<T, DeviceError>>,
{
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match f().await {
            Ok(v) => return Ok(v),
            Err(e) if tokio::time::Instant::now() >= deadline => return Err(e),
            Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
        }
    }
}

/// Retries `f` until it fails or `within` has passed; returns the error, panics if it never failed.
pub async fn failure<T, F, Fut>(within: Duration, mut f: F) -> DeviceError
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<T, DeviceError>>,
{
    eventually(within, || {
        let call = f();
        async move {
            match call.await {
                Ok(_) => Err(DeviceError::new(
                    "-",
                    DeviceErrorKind::InvalidArgument("kept succeeding".into()),
                )),
                Err(e) => Ok(e),
            }
        }
    })
    .await
    .unwrap()
}

/// Declares one `#[tokio::test]` on the two-worker runtime per `name => future;` line, so that
/// a scenario run over several transports or faults is one line per test.
macro_rules! sim_tests {
    ($($name:ident => $test:expr;)+) => {
        $(
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn $name() {
                $test.await;
            }
        )+
    };
}
pub(crate) use sim_tests;
