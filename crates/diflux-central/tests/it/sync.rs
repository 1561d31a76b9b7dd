//! The sync against a real PostgreSQL server (`scripts/test.sh` starts one): everything once
//! with the same values, later results, interruptions at any point, a long backlog in order
//! and in bounded batches, each station's role confined to its own rows, and TLS.

use std::collections::HashSet;

use crate::fixtures::{begin, completed, result, store_complete, ts};
use diflux_central::testing::{Relay, assert_same, fresh_database, server_ca, server_url};
use diflux_central::*;
use diflux_store::{Attempt, InstrumentLock, Outcome, Purpose, Role, Store, VarOrientation};
use jiff::{SignedDuration, Timestamp};

/// A station database in `dir` with a complete observation of two sets, a failed one, one
/// aborted by a crash, a skipped run and one still running, all of station `SIM`.
async fn station_with_history(dir: &std::path::Path) -> Store {
    // Recovering interrupted observations is the instrument holder's: the station's.
    let lock = InstrumentLock::acquire(&dir.join("station.sqlite"), Role::Observing).unwrap();
    let store = Store::open_holding(lock).await.unwrap();
    store_complete(&store, "2026-03-01T01:00:00Z", 2).await;
    let failed = begin(&store, "2026-03-01T03:00:00Z").await;
    store
        .fail_observation(failed, ts("2026-03-01T03:02:00Z"), "mark", "no mark found")
        .await
        .unwrap();
    store
        .record_attempt(&Attempt {
            scheduled_at: Some(ts("2026-03-02T01:00:00Z")),
            at: ts("2026-03-02T01:00:00Z"),
            outcome: Outcome::Skipped,
            stage: "schedule".into(),
            reason: "field disturbed: 80.0 nT range".into(),
            observation_id: None,
        })
        .await
        .unwrap();
    begin(&store, "2026-03-02T03:00:00Z").await;
    store.recover(ts("2026-03-02T04:00:00Z")).await.unwrap();
    store_complete(&store, "2026-03-03T01:00:00Z", 1).await;
    begin(&store, "2026-03-03T03:00:00Z").await;
    store
}

async fn connect(config: &CentralConfig) -> Central {
    Central::connect_station(config).await.unwrap()
}

#[tokio::test]
async fn a_sync_sends_everything_once_with_the_same_values() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "same_values").await;
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;
    let config = db.station("SIM", dir.path()).await;
    let central = connect(&config).await;

    let report = sync(&store, &central, "SIM", 50).await.unwrap();
    assert_eq!(
        report.sent,
        Counts {
            observations: 4,
            attempts: 3,
            results: 6
        },
        "complete, failed, aborted, complete; failed, skipped, aborted; 2 + 1 sets of 2"
    );
    assert_eq!(report.already_there, Counts::default());
    assert_eq!(
        (report.backlog, report.running, report.batches),
        (Counts::default(), 1, 1)
    );
    assert_same(&store, &central, "SIM").await;

    // Nothing new: nothing sent; the running observation goes once it ended.
    let again = sync(&store, &central, "SIM", 50).await.unwrap();
    assert_eq!(again.sent, Counts::default());
    assert_eq!(
        again.already_there,
        Counts {
            observations: 4,
            attempts: 3,
            results: 6
        }
    );
    let running = store.last_observation().await.unwrap().unwrap().id;
    store
        .finish_observation(
            running,
            &completed(1, ts("2026-03-03T03:00:00Z"), VarOrientation::Xyz),
        )
        .await
        .unwrap();
    let last = sync(&store, &central, "SIM", 50).await.unwrap();
    assert_eq!((last.sent.observations, last.sent.results), (1, 2));
    assert_eq!(last.running, 0);
    assert_same(&store, &central, "SIM").await;
}

#[tokio::test]
async fn a_simulation_and_a_real_station_never_sync_into_each_others_record() {
    let Some(url) = server_url() else { return };
    // Two networks that each know station SIM: as a real station, and as a simulations' one.
    let real_network = fresh_database(&url, "purpose_real").await;
    let test_network = fresh_database(&url, "purpose_simulated").await;
    let dir = tempfile::tempdir().unwrap();
    let station = station_with_history(dir.path()).await;
    let simulation_dir = tempfile::tempdir().unwrap();
    let lock = InstrumentLock::acquire(
        &simulation_dir.path().join("simulation.sqlite"),
        Role::Observing,
    )
    .unwrap();
    let simulation = Store::open_holding(lock).await.unwrap();
    simulation
        .dedicate(Purpose::Simulation, ts("2026-03-01T00:00:00Z"))
        .await
        .unwrap();
    store_complete(&simulation, "2026-03-01T01:00:00Z", 1).await;
    let real = connect(&real_network.register("SIM", false, dir.path()).await).await;
    let simulated = connect(&test_network.register("SIM", true, dir.path()).await).await;

    let refused = sync(&simulation, &real, "SIM", 50).await.unwrap_err();
    assert!(
        matches!(
            refused.error,
            CentralError::WrongPurpose {
                simulation: true,
                ..
            }
        ),
        "{}",
        refused.error
    );
    assert!(
        refused.error.to_string().contains(
            "this database holds a simulation's observations, and station SIM of the central store"
        ),
        "{}",
        refused.error
    );
    let refused = sync(&station, &simulated, "SIM", 50).await.unwrap_err();
    assert!(
        refused
            .error
            .to_string()
            .contains("is registered for simulations, and this database is the station's own"),
        "{}",
        refused.error
    );
    for network in [&real_network, &test_network] {
        let held: i64 = sqlx::query_scalar("SELECT count(*) FROM observations")
            .fetch_one(network.admin.pool())
            .await
            .unwrap();
        assert_eq!(held, 0, "nothing was sent by a refused sync");
    }

    // Each syncs into its own kind of station.
    let sent = sync(&station, &real, "SIM", 50).await.unwrap().sent;
    assert_eq!(sent.observations, 4);
    let sent = sync(&simulation, &simulated, "SIM", 50).await.unwrap().sent;
    assert_eq!(sent.observations, 1);
    assert_same(&simulation, &simulated, "SIM").await;
}

#[tokio::test]
async fn results_of_a_reprocess_are_sent_beside_the_old_ones() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "reprocess").await;
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;
    let config = db.station("SIM", dir.path()).await;
    let central = connect(&config).await;
    sync(&store, &central, "SIM", 50).await.unwrap();

    let first = store.observation_keys().await.unwrap()[0].clone();
    let sets = store.sets(first.id).await.unwrap();
    let later = ts("2026-06-01T00:00:00Z");
    for set in &sets {
        store
            .add_result(
                set.id,
                &result("exact", "2.0.0", later, VarOrientation::Hez),
            )
            .await
            .unwrap();
    }
    let report = sync(&store, &central, "SIM", 1).await.unwrap();
    assert_eq!(
        (report.sent, report.batches),
        (
            Counts {
                observations: 0,
                attempts: 0,
                results: 2
            },
            2
        )
    );
    let held = central
        .observation("SIM", first.uuid.parse().unwrap())
        .await
        .unwrap()
        .unwrap();
    for set in &held.sets {
        let versions: Vec<(&str, &str, u32)> = set
            .results
            .iter()
            .map(|r| {
                (
                    r.result.method.as_str(),
                    r.result.algorithm_version.as_str(),
                    r.seq,
                )
            })
            .collect();
        assert_eq!(
            versions,
            [
                ("exact", "1.0.0", 0),
                ("first-order", "1.0.0", 1),
                ("exact", "2.0.0", 2)
            ],
            "added, never overwritten; the newest last"
        );
    }
    assert_same(&store, &central, "SIM").await;
}

#[tokio::test]
async fn a_sync_cut_off_anywhere_and_run_again_leaves_one_copy() {
    let Some(url) = server_url() else { return };
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;

    // The bytes a whole sync sends, from connecting to its last commit.
    let whole = {
        let db = fresh_database(&url, "cut_whole").await;
        let relay = Relay::start(db.port).await;
        let config = CentralConfig {
            port: relay.port,
            batch_size: 2,
            ..db.station("SIM", dir.path()).await
        };
        let central = Central::connect_station(&config).await.unwrap();
        sync(&store, &central, "SIM", 2).await.unwrap();
        central.close().await;
        relay.bytes_sent()
    };
    // Cut at points spread over the whole exchange, each on a fresh store; then sync again
    // without the cut.
    let points = 16;
    let mut failed_between_batches = 0;
    for i in 1..points {
        let cut = whole * i / points;
        let db = fresh_database(&url, "cut").await;
        let relay = Relay::start(db.port).await;
        let config = CentralConfig {
            port: relay.port,
            ..db.station("SIM", dir.path()).await
        };
        relay.cut_after(cut);
        let first = match Central::connect_station(&config).await {
            Ok(central) => {
                let r = sync(&store, &central, "SIM", 2).await;
                central.close().await;
                r
            }
            Err(e) => Err(SyncError {
                report: SyncReport::default(),
                error: e,
            }),
        };
        let done_first = match first {
            Ok(_) => panic!("a sync cut after {cut} of {whole} bytes ended well"),
            Err(e) => e.report.sent,
        };
        if !done_first.is_empty() {
            failed_between_batches += 1;
        }
        relay.heal();
        let central = Central::connect_station(&config).await.unwrap();
        let second = sync(&store, &central, "SIM", 2).await.unwrap();
        assert_eq!(
            second.sent.observations + second.already_there.observations,
            4,
            "cut after {cut} bytes"
        );
        assert_same(&store, &central, "SIM").await;
        central.close().await;
    }
    assert!(
        failed_between_batches > 0,
        "some cuts came after a committed batch"
    );
}

#[tokio::test]
async fn weeks_of_backlog_go_in_order_in_bounded_batches() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "backlog").await;
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("station.sqlite"))
        .await
        .unwrap();
    // Three weeks cut off: two observations a night, and a skipped run every third night.
    let start: Timestamp = ts("2026-05-01T01:00:00Z");
    for night in 0..21 {
        let t = start + SignedDuration::from_hours(24 * night);
        store_complete(&store, &t.to_string(), 1).await;
        store_complete(&store, &(t + SignedDuration::from_hours(2)).to_string(), 1).await;
        if night % 3 == 0 {
            store
                .record_attempt(&Attempt {
                    scheduled_at: Some(t + SignedDuration::from_hours(4)),
                    at: t + SignedDuration::from_hours(4),
                    outcome: Outcome::Skipped,
                    stage: "schedule".into(),
                    reason: "field disturbed".into(),
                    observation_id: None,
                })
                .await
                .unwrap();
        }
    }
    let config = db.station("SIM", dir.path()).await;
    let central = connect(&config).await;
    let report = sync(&store, &central, "SIM", 8).await.unwrap();
    assert_eq!(report.sent.observations, 42);
    assert_eq!(report.sent.attempts, 7);
    assert_eq!(report.batches, 49_usize.div_ceil(8));
    assert_same(&store, &central, "SIM").await;

    // Each batch is one transaction: its rows share their arrival time, and the batches
    // arrived oldest first.
    let arrivals: Vec<(Instant, Instant)> = sqlx::query_as(
        "SELECT t, received_at FROM (SELECT started_at AS t, received_at FROM observations \
         UNION ALL SELECT at, received_at FROM attempts) x ORDER BY t",
    )
    .fetch_all(db.admin.pool())
    .await
    .unwrap();
    let received: Vec<Instant> = arrivals.iter().map(|a| a.1).collect();
    assert!(received.windows(2).all(|w| w[0] <= w[1]), "in order");
    let mut per_batch = std::collections::BTreeMap::new();
    for r in &received {
        *per_batch.entry(*r).or_insert(0) += 1;
    }
    assert_eq!(per_batch.len(), report.batches);
    assert!(per_batch.values().all(|n| *n <= 8), "{per_batch:?}");
}

#[tokio::test]
async fn a_station_role_inserts_and_reads_its_own_rows_only() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "roles").await;
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;
    let sim = db.station("SIM", dir.path()).await;
    let other = db.station("OTH", dir.path()).await;
    let central_sim = connect(&sim).await;
    sync(&store, &central_sim, "SIM", 50).await.unwrap();

    let central_other = connect(&other).await;
    // It sees none of SIM's rows and cannot send them as its own.
    assert_eq!(
        central_other.row_counts("SIM").await.unwrap(),
        RowCounts::default()
    );
    let e = sync(&store, &central_other, "SIM", 50).await.unwrap_err();
    assert!(
        matches!(&e.error, CentralError::WrongStation { registered, .. } if registered == "OTH"),
        "{e}"
    );
    let e = sync(&store, &central_other, "OTH", 50).await.unwrap_err();
    assert!(
        matches!(&e.error, CentralError::ForeignObservation { found, .. } if found == "SIM"),
        "{e}"
    );
    assert_eq!(
        central_other.row_counts("OTH").await.unwrap().observations,
        0
    );

    let pool = central_other.pool();
    let uuid: uuid::Uuid = central_sim.observation_uuids("SIM").await.unwrap()[0];
    let insert = sqlx::query(
        "INSERT INTO attempts (station, uuid, at, outcome, stage, reason) \
         VALUES ('SIM', gen_random_uuid(), now(), 'failed', 'mark', 'forged')",
    )
    .execute(pool)
    .await
    .unwrap_err();
    assert!(
        insert.to_string().contains("row-level security"),
        "{insert}"
    );
    for sql in [
        "UPDATE observations SET reason = 'altered' WHERE uuid = $1",
        "DELETE FROM observations WHERE uuid = $1",
        "UPDATE readings SET phi_rad = 0 WHERE observation_uuid = $1",
    ] {
        for central in [&central_other, &central_sim] {
            let e = sqlx::query(sql)
                .bind(uuid)
                .execute(central.pool())
                .await
                .unwrap_err();
            assert!(e.to_string().contains("permission denied"), "{sql}: {e}");
        }
    }
    let e = sqlx::query("INSERT INTO stations (code, role) VALUES ('NEW', 'x')")
        .execute(pool)
        .await
        .unwrap_err();
    assert!(e.to_string().contains("permission denied"), "{e}");
    // Its own rows it may insert.
    sqlx::query(
        "INSERT INTO attempts (station, uuid, at, outcome, stage, reason) \
         VALUES ('OTH', gen_random_uuid(), now(), 'failed', 'mark', 'its own')",
    )
    .execute(pool)
    .await
    .unwrap();
    assert_same(&store, &central_sim, "SIM").await;
}

#[tokio::test]
async fn an_unregistered_role_and_an_old_schema_are_refused() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "unregistered").await;
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;
    let role = format!("{}_nobody", db.name);
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "CREATE ROLE {role} LOGIN PASSWORD 'pw' IN ROLE diflux_station"
    )))
    .execute(db.admin.pool())
    .await
    .unwrap();
    let config = db.config_for(&role, "pw", dir.path());
    let central = Central::connect_station(&config).await.unwrap();
    let e = sync(&store, &central, "SIM", 50).await.unwrap_err();
    assert!(matches!(e.error, CentralError::NotRegistered { .. }), "{e}");
    assert!(e.to_string().contains("not registered"), "{e}");

    sqlx::query("DELETE FROM _sqlx_migrations")
        .execute(db.admin.pool())
        .await
        .unwrap();
    let e = sync(&store, &central, "SIM", 50).await.unwrap_err();
    assert!(
        matches!(
            e.error,
            CentralError::SchemaVersion {
                found: 0,
                expected
            } if expected == MIGRATIONS.last().unwrap().0
        ),
        "{e}"
    );
}

#[tokio::test]
async fn tls_with_the_server_certificate_checked() {
    let Some(url) = server_url() else { return };
    let Some(ca) = server_ca() else {
        panic!("DIFLUX_POSTGRES_CA is not set: scripts/test.sh sets it with the server's CA")
    };
    let db = fresh_database(&url, "tls").await;
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;
    let plain = db.station("SIM", dir.path()).await;
    let config = CentralConfig {
        host: "127.0.0.1".into(),
        tls: TlsMode::VerifyFull,
        ca_file: Some(ca),
        ..plain.clone()
    };
    let central = Central::connect_station(&config).await.unwrap();
    let encrypted: bool =
        sqlx::query_scalar("SELECT ssl FROM pg_stat_ssl WHERE pid = pg_backend_pid()")
            .fetch_one(central.pool())
            .await
            .unwrap();
    assert!(encrypted);
    sync(&store, &central, "SIM", 50).await.unwrap();
    assert_same(&store, &central, "SIM").await;

    // Without the CA the certificate is not trusted; with a CA file that is missing, said so.
    let untrusted = CentralConfig {
        ca_file: None,
        ..config.clone()
    };
    let e = Central::connect_station(&untrusted).await.unwrap_err();
    assert!(matches!(e, CentralError::Connect { .. }), "{e}");
    let missing = CentralConfig {
        ca_file: Some(dir.path().join("no-ca.pem")),
        ..config
    };
    let e = Central::connect_station(&missing)
        .await
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("central.ca_file") && e.contains("no-ca.pem"),
        "{e}"
    );
}

#[tokio::test]
async fn two_syncs_at_once_leave_one_copy() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "concurrent").await;
    let dir = tempfile::tempdir().unwrap();
    let store = station_with_history(dir.path()).await;
    let config = db.station("SIM", dir.path()).await;
    let (a, b) = (connect(&config).await, connect(&config).await);
    let (ra, rb) = tokio::join!(sync(&store, &a, "SIM", 1), sync(&store, &b, "SIM", 1));
    let (ra, rb) = (ra.unwrap(), rb.unwrap());
    assert_eq!(ra.sent.observations + rb.sent.observations, 4);
    assert_eq!(ra.sent.attempts + rb.sent.attempts, 3);
    assert_same(&store, &a, "SIM").await;
    let distinct: HashSet<_> = a
        .observation_uuids("SIM")
        .await
        .unwrap()
        .into_iter()
        .collect();
    assert_eq!(distinct.len(), 4);
}

/// What a batch of the sync reads from the station's database.
#[tokio::test]
async fn a_batch_read_of_the_station_database_holds_each_observation_as_read_alone() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("station.sqlite"))
        .await
        .unwrap();
    let a = store_complete(&store, "2026-03-01T01:00:00Z", 2).await;
    let failed = begin(&store, "2026-03-02T01:00:00Z").await;
    store
        .fail_observation(failed, ts("2026-03-02T01:05:00Z"), "mark", "no peak")
        .await
        .unwrap();
    let b = store_complete(&store, "2026-03-03T01:00:00Z", 1).await;
    // A reprocess adds a result beside the first ones, flags included.
    let set = store.sets(a).await.unwrap()[1].id;
    let mut later = result(
        "exact",
        "9.9",
        ts("2026-03-04T00:00:00Z"),
        VarOrientation::Hez,
    );
    later.flags.push(diflux_store::QualityFlag {
        code: "residual_rms".into(),
        severity: diflux_store::Severity::Bad,
        message: "too large".into(),
        value: Some(3.0),
        limit: Some(1.0),
    });
    store.add_result(set, &later).await.unwrap();
    let running = begin(&store, "2026-03-05T01:00:00Z").await;

    // In the order asked, an id without an observation left out.
    let ids = [b, 999, running, a, failed];
    let batch = store.observations_whole(&ids).await.unwrap();
    let mut alone = Vec::new();
    for id in [b, running, a, failed] {
        alone.push(store.observation(id).await.unwrap().unwrap());
    }
    assert_eq!(batch, alone);
    assert_eq!(batch[2].sets[1].results.len(), 3);
    assert_eq!(batch[2].sets[1].results[2].result, later);
    assert!(store.observations_whole(&[]).await.unwrap().is_empty());
}
