//! A device that does not answer, missing variometer data and a stalled motor each end in a
//! clear message and a recorded failed attempt, never in a stored baseline.

use crate::support::{attempt, config_for, nothing_stored};
use diflux_sim::LinkFault;
use diflux_station::observation::Outcome;
use diflux_station::{Stage, describe};
use diflux_store::Status;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_device_fails_the_pre_check() {
    let bench = crate::support::start("silent", 20.0).await;
    bench.sim.faults().disappear(diflux_sim::Port::Fluxgate);
    let config = config_for(&bench);
    let (outcome, store) = attempt(&bench, &config, "silent.sqlite").await;
    match outcome {
        Outcome::Failed { stage, error } => {
            let reason = describe(&error);
            assert_eq!(stage, Stage::PreCheck);
            assert!(reason.contains("fluxgate"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_device_that_garbles_two_replies_passes_the_pre_check() {
    let bench = crate::support::start("garbled", 20.0).await;
    // Two garbled replies fail the first probe of the encoder (its identity and its status);
    // the pre-check probes again and the night goes on.
    bench.sim.faults().link(
        diflux_sim::DeviceId::EncoderAzimuth,
        LinkFault::Garbage,
        Some(2),
    );
    let config = config_for(&bench);
    let (outcome, store) = attempt(&bench, &config, "garbled.sqlite").await;
    let Outcome::Complete { id, .. } = outcome else {
        panic!("a transient fault must not fail the pre-check: {outcome:?}")
    };
    let stored = store.observation(id).await.unwrap().unwrap();
    assert_eq!(stored.summary.status, Status::Complete);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_variometer_data_fails_the_pre_check() {
    let bench = crate::support::start("novario", 20.0).await;
    let mut config = config_for(&bench);
    config.variometer.directory = bench.dir.path().join("empty");
    std::fs::create_dir_all(&config.variometer.directory).unwrap();
    let (outcome, store) = attempt(&bench, &config, "novario.sqlite").await;
    match outcome {
        Outcome::Failed { stage, error } => {
            let reason = describe(&error);
            assert_eq!(stage, Stage::PreCheck);
            assert!(reason.starts_with("variometer: no data in"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_motor_fails_the_observation_and_stores_no_baseline() {
    let bench = crate::support::start("stall", 20.0).await;
    bench.sim.faults().motor_stall(diflux_sim::AxisId::Azimuth);
    let config = config_for(&bench);
    let (outcome, store) = attempt(&bench, &config, "stall.sqlite").await;
    match outcome {
        Outcome::Failed { stage, error } => {
            let reason = describe(&error);
            assert_eq!(stage, Stage::Sequence);
            assert!(reason.contains("motor_azimuth"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
    let last = store.last_observation().await.unwrap().unwrap();
    assert_eq!(last.status, Status::Failed);
}
