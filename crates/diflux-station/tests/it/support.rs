//! A simulator and the drivers connected to it, for the station's integration tests.

use diflux_config::Config;
use diflux_devices::config::ModbusVia;
use diflux_devices::{Devices, connect};
use diflux_protocol::fluxgate::FluxgateProfile;
use diflux_sim::{SimConfig, SimHandle, Simulator};
use diflux_station::observation::{Outcome, Run, Station, variometer_source};
use diflux_station::simulated::devices_config;
use diflux_store::{Status, Store, Trigger};
use std::sync::Mutex;
use tempfile::TempDir;

/// A running simulator (default station, clock ×`speed`, a free TCP port) and its drivers,
/// in a directory under the system temp dir. Fields drop in order: the simulator stops and
/// the drivers close before the directory is removed.
pub struct Bench {
    pub config: SimConfig,
    pub sim: SimHandle,
    pub devices: Devices,
    pub fluxgate: FluxgateProfile,
    pub dir: TempDir,
}

pub async fn start(name: &str, speed: f64) -> Bench {
    let dir = tempfile::Builder::new()
        .prefix(&format!("diflux-station-{name}-"))
        .tempdir()
        .unwrap();
    let mut config = SimConfig::default();
    config.clock.speed = speed;
    config.endpoints.tcp_port = 0;
    let sim = Simulator::start(config.clone(), dir.path()).await.unwrap();
    let drivers = devices_config(&sim, &config, ModbusVia::Rtu);
    let fluxgate = drivers.resolve().unwrap().fluxgate;
    let devices = connect(&drivers).unwrap();
    Bench {
        config,
        sim,
        devices,
        fluxgate,
        dir,
    }
}

/// One manual observation with `config` on the bench, stored in a new database `db` in its
/// directory.
pub async fn attempt(bench: &Bench, config: &Config, db: &str) -> (Outcome, Store) {
    let path = bench.dir.path().join(db);
    let store = Store::open(&path).await.unwrap();
    let variometer = Mutex::new(variometer_source(config).unwrap());
    let clock = diflux_station::simulated::SimulatedClock(bench.sim.clock());
    // Let the simulator's variometer record catch up with its clock.
    tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
    let station = Station {
        config,
        devices: &bench.devices,
        fluxgate: &bench.fluxgate,
        store: &store,
        variometer: &variometer,
        clock: &clock,
        software_version: "test",
    };
    let (_tx, rx) = tokio::sync::watch::channel(false);
    let outcome = station
        .observe(
            Run {
                trigger: Trigger::Manual,
                scheduled_at: None,
                attempt: 1,
            },
            rx,
            |_| {},
        )
        .await
        .unwrap();
    (outcome, store)
}

/// The built-in simulated station, reading the bench simulator's variometer record.
pub fn config_for(bench: &Bench) -> Config {
    let mut config = Config::simulated();
    config.variometer.directory = bench.sim.devices().variometer_dir.clone();
    config
}

/// Asserts that no complete observation and no baseline is stored; the number of attempts.
pub async fn nothing_stored(store: &Store) -> usize {
    let from = jiff::Timestamp::from_second(0).unwrap();
    let to = jiff::Timestamp::from_second(4_000_000_000).unwrap();
    let obs = store.observations_between(from, to).await.unwrap();
    assert!(
        store.last_good_result().await.unwrap().is_none(),
        "a baseline was stored"
    );
    assert!(obs.iter().all(|o| o.status != Status::Complete), "{obs:?}");
    store.attempts_between(from, to).await.unwrap().len()
}
