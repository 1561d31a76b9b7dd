//! The station on the built-in simulator: one way to start a simulated instrument with the
//! drivers connected to it, used by `observe --simulate`, `run --simulate` and the benchmark,
//! and the simulator's clock as the station's clock.

use crate::clock::Clock;
use diflux_config::{Config, ScalarSource};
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
    /// at clock `speed`) in `dir` (see [`simulation_dir`]), and points `config`'s variometer
    /// directory at the simulator's files, and a scalar source of files at the simulated
    /// magnetometer: a simulated run reads and writes no station data. A `dir` that is, lies
    /// in or holds a data directory `config` names is refused before anything is written.
    pub async fn for_station(
        config: &mut Config,
        sim: Option<SimConfig>,
        speed: Option<f64>,
        dir: &Path,
    ) -> Result<Self, SimulatedStationError> {
        check_apart_from_station_data(dir, config)?;
        let mut sim = sim.unwrap_or_default();
        if let Some(speed) = speed {
            sim.clock.speed = speed;
        }
        // A free port: a second simulated station on the machine must not collide.
        sim.endpoints.tcp_port = 0;
        let station = Self::start(sim, dir, ModbusVia::Rtu, |_| {}).await?;
        config.variometer.directory = station.variometer_dir().to_path_buf();
        // The station's own scalar files are not the simulated field's.
        if config.scalar.source == ScalarSource::Files {
            config.scalar.source = ScalarSource::Device;
            config.scalar.directory = None;
        }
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

/// Returns the directory a simulated run storing into the database `database` keeps its
/// simulator's files in (device links, variometer files, truth): `DATABASE.sim` beside it, as
/// the journal is. It is the simulation's own: created private, and reused by the next run on
/// the same database (see `diflux_sim::dir::claim`).
pub fn simulation_dir(database: &Path) -> PathBuf {
    let mut name = database.file_name().unwrap_or_default().to_os_string();
    name.push(".sim");
    database.with_file_name(name)
}

/// The directories of station data `config` names: its variometer's and its scalar files'.
fn station_data_dirs(config: &Config) -> Vec<(&'static str, &Path)> {
    let mut dirs = vec![(
        "variometer.directory",
        config.variometer.directory.as_path(),
    )];
    if let Some(scalar) = &config.scalar.directory {
        dirs.push(("scalar.directory", scalar.as_path()));
    }
    dirs
}

/// The absolute form of `path`, its links resolved as far as it exists.
fn resolved(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    // The longest existing ancestor resolved, the rest as written.
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(real) = std::fs::canonicalize(existing) {
            return rest.iter().rev().fold(real, |p, part| p.join(part));
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                existing = parent;
            }
            _ => return absolute,
        }
    }
}

/// Refuses a simulator directory `dir` that is a station data directory of `config`, lies in
/// one, or holds one.
fn check_apart_from_station_data(dir: &Path, config: &Config) -> Result<(), SimulatedStationError> {
    let ours = resolved(dir);
    for (key, data) in station_data_dirs(config) {
        let data = resolved(data);
        if ours.starts_with(&data) || data.starts_with(&ours) {
            return Err(SimError::Directory {
                path: dir.to_path_buf(),
                problem: format!(
                    "would share {} ({key}): a simulated run never writes into station data; \
                     store the simulation in a database elsewhere (--db FILE)",
                    data.display()
                ),
            }
            .into());
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulators_directory_keeps_apart_from_the_stations_data() {
        let base = std::env::temp_dir().join(format!("diflux-apart-{}", std::process::id()));
        let mut config = Config::simulated();
        config.variometer.directory = base.join("data/variometer");
        for dir in [
            base.join("data/variometer"),
            base.join("data/variometer/sim"),
            base.join("data"),
        ] {
            let err = check_apart_from_station_data(&dir, &config)
                .unwrap_err()
                .to_string();
            assert!(err.contains("variometer.directory"), "{err}");
        }
        check_apart_from_station_data(&base.join("data/sim.sqlite.sim"), &config).unwrap();
        assert_eq!(
            simulation_dir(Path::new("/var/tmp/rehearsal.sqlite")),
            Path::new("/var/tmp/rehearsal.sqlite.sim")
        );
    }
}
