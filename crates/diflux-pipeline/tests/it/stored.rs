//! Test observations written to a database of their own, as the daemon stores them.

use diflux_config::Config;
use diflux_model::time::timestamp;
use diflux_store::{self as store, Store};

/// The plan stored with each test observation (neither reprocessing nor the quality checks
/// read it).
pub fn plan() -> store::Plan {
    store::Plan {
        basis: store::PlanBasis::Configured,
        predicted_d_rad: 0.0,
        predicted_i_rad: 1.0,
        sets: 1,
        readings_per_position: 1,
        positions: vec![],
    }
}

/// An empty database in a directory of its own, named after the test.
pub async fn fresh_store(name: &str) -> (std::path::PathBuf, Store) {
    let dir = std::env::temp_dir().join(format!("difluxd-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("test.sqlite");
    let _ = std::fs::remove_file(&db);
    let store = Store::open(&db).await.unwrap();
    (dir, store)
}

/// Stores `completed` as a manual observation with `config` started at Unix time `started`;
/// returns its id.
pub async fn store_completed(
    store: &Store,
    config: &Config,
    completed: &store::CompletedObservation,
    started: f64,
) -> store::ObservationId {
    let id = store
        .begin_observation(&store::NewObservation {
            scheduled_at: None,
            trigger: store::Trigger::Manual,
            attempt: 1,
            started_at: timestamp(started),
            station: "SIM".into(),
            config_text: config.source_text().into(),
            software_version: "test".into(),
        })
        .await
        .unwrap();
    store.finish_observation(id, completed).await.unwrap();
    id
}
