//! The industrial simulated station, `config/simulated-industrial.toml`: CiA 402 drives,
//! encoders with i32 positions low word first and a hole in their map, a float32 Modbus
//! inclinometer and a SCPI voltmeter fluxgate, served by the simulator as the file's
//! `[devices]` describes them. One whole observation over Modbus RTU and one over Modbus
//! TCP, each set within the simulator's usual tolerance of the truth.

use diflux_config::{Config, Document};
use diflux_devices::DevicesConfig;
use diflux_devices::config::ModbusVia;
use diflux_model::angles::{ARCSEC, wrap_pi};
use diflux_sim::SimConfig;
use diflux_station::observation::{Outcome, Run, Station, variometer_source};
use diflux_station::simulated::{SimulatedStation, serving_station_devices};
use diflux_store::{Store, Trigger};
use std::sync::Mutex;

const STATION: &str = include_str!("../../../../config/simulated-industrial.toml");

/// The station's configuration, and its simulator serving its devices at clock ×20 on free
/// ports.
fn industrial_station() -> (Config, SimConfig) {
    let document = Document::parse(STATION).unwrap();
    let config = Config::from_document(&document).unwrap();
    let devices = DevicesConfig::from_section(&document.section("devices").unwrap()).unwrap();
    let mut sim = SimConfig::from_section(&document.section("sim").unwrap()).unwrap();
    sim.clock.speed = 20.0;
    sim.endpoints.tcp_port = 0;
    (config, serving_station_devices(sim, &devices).unwrap())
}

async fn observe_over(via: ModbusVia, name: &str) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("diflux-station-industrial-{name}-"))
        .tempdir()
        .unwrap();
    let (mut config, sim) = industrial_station();
    let station = SimulatedStation::start(sim, dir.path(), via, |_| {})
        .await
        .unwrap();
    // The simulator serves what the file describes, and the drivers speak it.
    let served = station.handle().devices();
    assert_eq!(served.inclinometer_unit, Some(21));
    let voltmeter = served.scpi.expect("a SCPI voltmeter is served");
    assert_eq!(
        station.devices.fluxgate.location().port,
        voltmeter.to_string()
    );
    assert_eq!(station.devices.inclinometer.location().address, "unit 21");
    config.variometer.directory = station.variometer_dir().to_path_buf();
    let store = Store::open(&dir.path().join("industrial.sqlite"))
        .await
        .unwrap();
    let variometer = Mutex::new(variometer_source(&config).unwrap());
    station
        .wait_for_variometer(&variometer, config.variometer.max_staleness_s)
        .await;
    let observing = Station {
        config: &config,
        devices: &station.devices,
        fluxgate: &station.fluxgate,
        store: &store,
        variometer: &variometer,
        clock: &station.clock,
        software_version: "test",
    };
    let (_tx, rx) = tokio::sync::watch::channel(false);
    let run = Run {
        trigger: Trigger::Manual,
        scheduled_at: None,
        attempt: 1,
    };
    let outcome = observing.observe(run, rx, |_| {}).await.unwrap();
    let Outcome::Complete { sets, .. } = &outcome else {
        panic!("over {via:?}: {outcome:?}");
    };
    assert_eq!(sets.len(), config.plan.sets_per_observation as usize);
    let truth = station.truth();
    for (k, set) in sets.iter().enumerate() {
        let r = set.exact.as_ref().unwrap();
        let f = truth.field_at(r.reference_time);
        let d_err = wrap_pi(r.field.declination - f.declination) / ARCSEC;
        let i_err = (r.field.inclination - f.inclination) / ARCSEC;
        eprintln!(
            "{via:?} set {}: D error {d_err:.2}″, I error {i_err:.2}″",
            k + 1
        );
        assert!(
            d_err.abs() < 3.0 && i_err.abs() < 3.0,
            "over {via:?}, set {}: D {d_err:.2}″, I {i_err:.2}″ from the truth",
            k + 1
        );
    }
    station.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observation_on_the_industrial_station_over_rtu() {
    observe_over(ModbusVia::Rtu, "rtu").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observation_on_the_industrial_station_over_tcp() {
    observe_over(ModbusVia::Tcp, "tcp").await;
}
