//! The station on the built-in simulator: one way to start a simulated instrument with the
//! drivers connected to it, used by `observe --simulate`, `run --simulate` and the benchmark,
//! and the simulator's clock as the station's clock.

use crate::clock::Clock;
use diflux_config::Config;
use diflux_devices::config::{ModbusVia, ServedAt};
use diflux_devices::{ConfigError, Devices, DevicesConfig};
use diflux_formats::variometer::Variometer;
use diflux_protocol::fluxgate::FluxgateProfile;
use diflux_sim::config::StationDevices;
use diflux_sim::{SimClock, SimConfig, SimError, SimHandle, Simulator, Truth};
use std::future::Future;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::Mutex;
use std::time::Duration;

/// The instrument time of a running simulator, possibly faster than real time.
pub struct SimulatedClock(pub SimClock);

impl Clock for SimulatedClock {
    fn now(&self) -> f64 {
        self.0.now_s()
    }

    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        Box::pin(tokio::time::sleep(self.real_duration(seconds)))
    }

    fn real_duration(&self, seconds: f64) -> Duration {
        self.0.real(seconds.max(0.0))
    }
}

/// Why the simulated station could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SimulatedStationError {
    /// The simulator did not start.
    #[error(transparent)]
    Simulator(#[from] SimError),
    /// The drivers could not be set up for the devices the simulator serves.
    #[error("connecting to the simulated devices")]
    Devices(#[from] ConfigError),
}

/// A running simulated instrument with the station's drivers connected to it.
///
/// Fields drop in order: the drivers close before the simulator goes, so that no driver sees
/// its devices vanish.
pub struct SimulatedStation {
    /// The drivers, connected to the simulator's devices.
    pub devices: Devices,
    /// The profile the fluxgate driver speaks to the simulated electronics with.
    pub fluxgate: FluxgateProfile,
    /// The simulator's clock, as the station reads it.
    pub clock: SimulatedClock,
    /// The configuration the simulator was started with.
    pub config: SimConfig,
    sim: SimHandle,
}

impl SimulatedStation {
    /// Starts the simulator `config` with its files in `dir` and connects the drivers to its
    /// devices, the motors and encoders over `via`; `adjust` may change the drivers'
    /// configuration before they connect (the benchmark sets slew speeds with it).
    pub async fn start(
        config: SimConfig,
        dir: &Path,
        via: ModbusVia,
        adjust: impl FnOnce(&mut DevicesConfig),
    ) -> Result<Self, SimulatedStationError> {
        let sim = Simulator::start(config.clone(), dir).await?;
        let mut drivers = devices_config(&sim, &config, via);
        adjust(&mut drivers);
        let fluxgate = drivers.resolve()?.fluxgate;
        let devices = diflux_devices::connect(&drivers)?;
        Ok(Self {
            devices,
            fluxgate,
            clock: SimulatedClock(sim.clock()),
            config,
            sim,
        })
    }

    /// Starts the simulator of the station `config` (its `[sim]` section, or the default one,
    /// at clock `speed`) in [`simulation_dir`] and points `config`'s variometer directory at
    /// the simulator's files.
    pub async fn for_station(
        config: &mut Config,
        sim: Option<SimConfig>,
        speed: Option<f64>,
    ) -> Result<Self, SimulatedStationError> {
        let mut sim = sim.unwrap_or_default();
        if let Some(speed) = speed {
            sim.clock.speed = speed;
        }
        // A free port: a second simulated station on the machine must not collide.
        sim.endpoints.tcp_port = 0;
        let station = Self::start(sim, &simulation_dir(config), ModbusVia::Rtu, |_| {}).await?;
        config.variometer.directory = station.variometer_dir().to_path_buf();
        Ok(station)
    }

    /// Returns the simulator's true field, baselines and instrument errors.
    pub fn truth(&self) -> Truth {
        self.sim.truth()
    }

    /// Returns the directory the simulator writes its variometer files in.
    pub fn variometer_dir(&self) -> &Path {
        &self.sim.devices().variometer_dir
    }

    /// Returns the running simulator, whose device table says where each device is served.
    pub fn handle(&self) -> &SimHandle {
        &self.sim
    }

    /// Waits until the simulated variometer record reaches within half of `max_staleness_s` of
    /// the instrument's clock (the simulator writes the day's record from midnight when it
    /// starts, as a station's data logger would already have), for at most a minute.
    pub async fn wait_for_variometer(&self, variometer: &Mutex<Variometer>, max_staleness_s: f64) {
        for _ in 0..600 {
            let now = diflux_model::time::timestamp(self.clock.now());
            let latest = variometer
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .latest_sample(now, 1)
                .ok()
                .flatten();
            if latest.is_some_and(|t| (now - t).as_secs_f64() < max_staleness_s / 2.0) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Closes the drivers, then stops the simulator.
    pub fn shutdown(self) {
        drop(self.devices);
        self.sim.shutdown();
    }
}

/// Returns the directory a simulated run of `config` writes its files in: the parent of its
/// variometer directory, or `difluxd-sim` in the working directory when that has none.
pub fn simulation_dir(config: &Config) -> PathBuf {
    config
        .variometer
        .directory
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("difluxd-sim"))
}

/// Returns the drivers' configuration for the devices `sim` serves (started with `config`),
/// with the motors and encoders reached over `via`: the station's own `[devices]` section
/// pointed at the simulator when the station handed it over ([`serving_station_devices`]),
/// else one made from the simulator's profiles.
pub fn devices_config(sim: &SimHandle, config: &SimConfig, via: ModbusVia) -> DevicesConfig {
    let t = sim.devices();
    let endpoints = t.endpoints();
    match &config.station {
        Some(station) => {
            let described = DevicesConfig::from_table(station.section.clone()).expect(
                "the [devices] section handed to the simulator was checked when it was read",
            );
            let served = ServedAt {
                endpoints,
                scpi: t.scpi,
            };
            described.served_at(&served, config.clock.speed, via)
        }
        None => DevicesConfig::for_endpoints(&endpoints, &config.profiles, config.clock.speed, via),
    }
}

/// Hands the station's `[devices]` section to the simulator `sim`, so that it serves every
/// device as the station describes it (one description for the drivers and the simulator):
/// the drives, encoders, inclinometer, fluxgate (or its SCPI voltmeter), mark detector and
/// scalar magnetometer with their profiles and unit ids. Profiles of the simulator's own
/// (`[sim.profiles]`) are refused then: they would not be used.
pub fn serving_station_devices(
    mut sim: SimConfig,
    devices: &DevicesConfig,
) -> Result<SimConfig, ConfigError> {
    if sim.profiles != diflux_protocol::DeviceProfiles::default() {
        return Err(diflux_devices::Issue::new(
            "sim.profiles",
            "not used: the simulator serves the devices as [devices] describes them \
             (describe them there)",
        )
        .into());
    }
    let (description, section) = devices.for_simulator()?;
    sim.station = Some(StationDevices {
        description,
        section,
    });
    Ok(sim)
}
