//! A device that does not answer, missing variometer data and a stalled motor each end in a
//! clear message and a recorded failed attempt, never in a stored baseline.

mod common;

use diflux_config::Config;
use diflux_station::observation::{Outcome, Run, Station, variometer_source};
use diflux_store::{Status, Store, Trigger};
use std::sync::Mutex;

async fn attempt(bench: &common::Bench, config: &Config, db: &str) -> (Outcome, Store) {
    let path = bench.dir.join(db);
    let store = Store::open(&path).await.unwrap();
    let variometer = Mutex::new(variometer_source(config).unwrap());
    let clock = diflux_station::simulated::SimulatedClock(bench.sim.clock());
    // Let the simulator's variometer record catch up with its clock.
    tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
    let station = Station {
        config,
        devices: &bench.devices,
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

fn config_for(bench: &common::Bench) -> Config {
    let mut config = Config::simulated();
    config.variometer.directory = bench.sim.devices().variometer_dir.clone();
    config
}

async fn nothing_stored(store: &Store) -> usize {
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_device_fails_the_pre_check() {
    let bench = common::start("silent", 20.0).await;
    bench.sim.faults().disappear(diflux_sim::Port::Fluxgate);
    let config = config_for(&bench);
    let (outcome, store) = attempt(&bench, &config, "silent.sqlite").await;
    match outcome {
        Outcome::Failed { stage, reason } => {
            assert_eq!(stage, "pre-check");
            assert!(reason.contains("fluxgate"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_variometer_data_fails_the_pre_check() {
    let bench = common::start("novario", 20.0).await;
    let mut config = config_for(&bench);
    config.variometer.directory = bench.dir.join("empty");
    std::fs::create_dir_all(&config.variometer.directory).unwrap();
    let (outcome, store) = attempt(&bench, &config, "novario.sqlite").await;
    match outcome {
        Outcome::Failed { stage, reason } => {
            assert_eq!(stage, "pre-check");
            assert!(reason.starts_with("variometer: no data in"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_motor_fails_the_observation_and_stores_no_baseline() {
    let bench = common::start("stall", 20.0).await;
    bench.sim.faults().motor_stall(diflux_sim::AxisId::Azimuth);
    let config = config_for(&bench);
    let (outcome, store) = attempt(&bench, &config, "stall.sqlite").await;
    match outcome {
        Outcome::Failed { stage, reason } => {
            assert_eq!(stage, "sequence");
            assert!(reason.contains("motor_azimuth"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
    let last = store.last_observation().await.unwrap().unwrap();
    assert_eq!(last.status, Status::Failed);
}
