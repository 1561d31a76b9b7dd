//! The database round trip, state transitions, queries and reprocessing, on temp files.

use crate::support::*;
use diflux_store::*;

/// A new database in a temporary directory, opened; keep the directory alive with it.
async fn fresh() -> (tempfile::TempDir, Store) {
    let (dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    (dir, store)
}

async fn count(store: &Store, table: &str) -> i64 {
    // Tables are fixed names from the tests themselves.
    let sql = match table {
        "sets" => "SELECT count(*) FROM sets",
        "readings" => "SELECT count(*) FROM readings",
        "results" => "SELECT count(*) FROM results",
        "quality_flags" => "SELECT count(*) FROM quality_flags",
        "plans" => "SELECT count(*) FROM plans",
        "attempts" => "SELECT count(*) FROM attempts",
        _ => unreachable!(),
    };
    let pool = raw_pool(store.path()).await;
    let n: i64 = sqlx::query_scalar(sql).fetch_one(&pool).await.unwrap();
    pool.close().await;
    n
}

#[tokio::test]
async fn whole_observation_round_trips() {
    let (_dir, store) = fresh().await;
    assert!(store.last_observation().await.unwrap().is_none());
    let started = ts("2026-12-12T17:00:02.250Z");
    let id = store
        .begin_observation(&new_observation(
            "2026-12-12T17:00Z",
            "2026-12-12T17:00:02.250Z",
        ))
        .await
        .unwrap();
    let running = store.last_observation().await.unwrap().unwrap();
    assert_eq!(
        (running.id, running.status, running.ended_at),
        (id, Status::Running, None)
    );

    let obs = completed(2, started, VarOrientation::Hez);
    store.finish_observation(id, &obs).await.unwrap();

    let rec = store.observation(id).await.unwrap().unwrap();
    assert_eq!(rec.summary.status, Status::Complete);
    assert_eq!(rec.summary.ended_at, Some(obs.ended_at));
    assert_eq!(rec.summary.instrument_time_s, Some(563.0));
    assert_eq!(rec.summary.moves, Some(20));
    assert_eq!(rec.summary.scheduled_at, Some(ts("2026-12-12T17:00Z")));
    assert_eq!(
        rec.config_text,
        new_observation("2026-12-12T17:00Z", "2026-12-12T17:00Z").config_text
    );
    assert_eq!(rec.plan.as_ref(), Some(&obs.plan));
    assert_eq!(rec.sets.len(), 2);
    for (stored, orig) in rec.sets.iter().zip(&obs.sets) {
        assert_eq!(stored.set_index, orig.set_index);
        assert_eq!(stored.started_at, orig.started_at);
        assert_eq!(
            stored.readings, orig.readings,
            "readings are stored exactly"
        );
        let results: Vec<SetResult> = stored.results.iter().map(|r| r.result.clone()).collect();
        assert_eq!(
            results, orig.results,
            "results and flags are stored exactly"
        );
        assert!(
            stored
                .results
                .iter()
                .all(|r| r.observation_id == id && r.set_id == stored.id)
        );
    }
    assert_eq!(count(&store, "readings").await, 20);
    assert_eq!(count(&store, "quality_flags").await, 4);
}

#[tokio::test]
async fn xyz_baselines_round_trip() {
    let (_dir, store) = fresh().await;
    let id = begin(&store, "2026-12-12T17:00Z").await;
    let obs = completed(1, ts("2026-12-12T17:00Z"), VarOrientation::Xyz);
    store.finish_observation(id, &obs).await.unwrap();
    let sets = store.sets(id).await.unwrap();
    assert_eq!(
        sets[0].results[0].result.baselines,
        Baselines::Xyz {
            x_nt: 10.0,
            y_nt: -4.5,
            z_nt: -3.25
        }
    );
    assert_eq!(
        sets[0].readings[2].variometer.unwrap().orientation,
        VarOrientation::Xyz
    );
}

#[tokio::test]
async fn database_is_in_wal_mode_and_reopens() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    store_complete(&store, "2026-12-12T17:00Z", 1).await;
    let pool = raw_pool(&path).await;
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(mode, "wal");
    pool.close().await;
    store.close().await;
    // Reopening applies no migration twice and keeps the data.
    let store = Store::open(&path).await.unwrap();
    assert_eq!(
        store.last_observation().await.unwrap().unwrap().status,
        Status::Complete
    );
}

#[tokio::test]
async fn a_database_from_a_newer_version_is_refused() {
    let (_dir, path) = temp_db();
    create_with_future_migration(&path).await;
    let err = Store::open(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::Migrate { .. }), "{err}");
    assert!(
        err.to_string().contains("cannot bring the database"),
        "{err}"
    );
}

#[tokio::test]
async fn every_migration_file_is_embedded() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../migrations");
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".sql"))
        .collect();
    files.sort();
    let embedded: Vec<String> = MIGRATIONS
        .iter()
        .map(|(v, name, _)| format!("{v:04}_{name}.sql"))
        .collect();
    assert_eq!(files, embedded);
}

#[tokio::test]
async fn finishing_requires_a_running_observation() {
    let (_dir, store) = fresh().await;
    let obs = completed(1, ts("2026-12-12T17:00Z"), VarOrientation::Hez);
    let err = store.finish_observation(42, &obs).await.unwrap_err();
    assert!(matches!(err, StoreError::NoSuchObservation(42)));
    let id = begin(&store, "2026-12-12T17:00Z").await;
    store.finish_observation(id, &obs).await.unwrap();
    let err = store.finish_observation(id, &obs).await.unwrap_err();
    assert_eq!(
        err.to_string(),
        format!("observation {id} is complete, not running")
    );
    assert_eq!(
        count(&store, "sets").await,
        1,
        "the second write added nothing"
    );
}

#[tokio::test]
async fn only_one_observation_runs_at_a_time() {
    let (_dir, store) = fresh().await;
    begin(&store, "2026-12-12T17:00Z").await;
    let err = store
        .begin_observation(&new_observation("2026-12-12T19:00Z", "2026-12-12T19:00Z"))
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::AlreadyRunning(1)), "{err}");
}

#[tokio::test]
async fn failed_and_aborted_observations_keep_no_readings_and_record_attempts() {
    let (_dir, store) = fresh().await;
    let a = begin(&store, "2026-12-12T17:00Z").await;
    store
        .fail_observation(
            a,
            ts("2026-12-12T17:01Z"),
            "declination",
            "fluxgate electronics did not answer on /dev/ttyUSB1 (timeout 500 ms)",
        )
        .await
        .unwrap();
    let b = begin(&store, "2026-12-12T19:00Z").await;
    store
        .abort_observation(
            b,
            ts("2026-12-12T19:02Z"),
            "inclination",
            "SIGTERM: parked and stopped",
        )
        .await
        .unwrap();
    let err = store
        .abort_observation(b, ts("2026-12-12T19:03Z"), "x", "y")
        .await
        .unwrap_err();
    assert!(matches!(
        err,
        StoreError::NotRunning {
            status: Status::Aborted,
            ..
        }
    ));

    let ra = store.observation(a).await.unwrap().unwrap();
    assert_eq!(ra.summary.status, Status::Failed);
    assert!(
        ra.summary
            .reason
            .as_deref()
            .unwrap()
            .contains("did not answer")
    );
    assert!(ra.sets.is_empty() && ra.plan.is_none());
    let attempts = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(attempts.len(), 2);
    assert_eq!(
        (
            attempts[0].outcome,
            attempts[0].stage.as_str(),
            attempts[0].observation_id
        ),
        (Outcome::Failed, "declination", Some(a))
    );
    assert_eq!(attempts[0].scheduled_at, Some(ts("2026-12-12T17:00Z")));
    assert_eq!(
        (attempts[1].outcome, attempts[1].observation_id),
        (Outcome::Aborted, Some(b))
    );
    assert_eq!(count(&store, "readings").await, 0);
}

#[tokio::test]
async fn attempts_without_observation() {
    let (_dir, store) = fresh().await;
    for (outcome, stage, reason, at) in [
        (
            Outcome::Failed,
            "pre-check",
            "variometer data are 2 h old (limit 120 s)",
            "2026-12-12T17:00:01Z",
        ),
        (
            Outcome::Postponed,
            "schedule",
            "disturbed field: 120 nT > 50 nT",
            "2026-12-12T19:00:00Z",
        ),
        (
            Outcome::Skipped,
            "schedule",
            "missed while the daemon was down",
            "2026-12-13T17:00:00Z",
        ),
    ] {
        store
            .record_attempt(&Attempt {
                scheduled_at: Some(ts(at).round(jiff::Unit::Hour).unwrap()),
                at: ts(at),
                outcome,
                stage: stage.into(),
                reason: reason.into(),
                observation_id: None,
            })
            .await
            .unwrap();
    }
    let all = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-14T00:00Z"))
        .await
        .unwrap();
    assert_eq!(
        all.iter().map(|a| a.outcome).collect::<Vec<_>>(),
        [Outcome::Failed, Outcome::Postponed, Outcome::Skipped]
    );
    let day1 = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(day1.len(), 2);
    assert_eq!(
        store.last_handled_schedule().await.unwrap(),
        Some(ts("2026-12-13T17:00Z"))
    );
}

#[tokio::test]
async fn recover_turns_running_into_aborted() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    let id = begin(&store, "2026-12-12T17:00Z").await;
    drop(store); // the daemon dies without finishing
    let store = Store::open(&path).await.unwrap();
    assert_eq!(
        store.recover(ts("2026-12-12T18:00Z")).await.unwrap(),
        vec![id]
    );
    let rec = store.observation(id).await.unwrap().unwrap();
    assert_eq!(rec.summary.status, Status::Aborted);
    assert_eq!(rec.summary.reason.as_deref(), Some(RECOVERED_REASON));
    assert_eq!(rec.summary.ended_at, None);
    let attempts = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(attempts.len(), 1);
    assert_eq!(
        (attempts[0].outcome, attempts[0].observation_id),
        (Outcome::Aborted, Some(id))
    );
    assert!(
        store
            .recover(ts("2026-12-12T18:01Z"))
            .await
            .unwrap()
            .is_empty(),
        "idempotent"
    );
    // The next observation runs normally.
    store_complete(&store, "2026-12-12T19:00Z", 1).await;
}

#[tokio::test]
async fn invalid_values_store_nothing() {
    let (_dir, store) = fresh().await;
    let id = begin(&store, "2026-12-12T17:00Z").await;
    let mut obs = completed(2, ts("2026-12-12T17:00Z"), VarOrientation::Hez);
    obs.sets[1].readings[4].fluxgate.as_mut().unwrap().mean_nt = f64::NAN;
    let err = store.finish_observation(id, &obs).await.unwrap_err();
    assert_eq!(
        err.to_string(),
        "cannot store reading D3 fluxgate mean = NaN"
    );
    assert_eq!(count(&store, "sets").await, 0);
    assert_eq!(count(&store, "readings").await, 0);
    assert_eq!(count(&store, "plans").await, 0);
    assert_eq!(
        store.last_observation().await.unwrap().unwrap().status,
        Status::Running
    );
}

#[tokio::test]
async fn queries_by_date_and_last() {
    let (_dir, store) = fresh().await;
    let mut ids = Vec::new();
    for day in 10..14 {
        let start = format!("2026-12-{day}T17:00:00Z");
        ids.push(store_complete(&store, &start, 1).await);
    }
    let mid = store
        .observations_between(ts("2026-12-11T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(mid.iter().map(|o| o.id).collect::<Vec<_>>(), &ids[1..3]);
    let edge = store
        .observations_between(ts("2026-12-11T17:00Z"), ts("2026-12-12T17:00Z"))
        .await
        .unwrap();
    assert_eq!(
        edge.iter().map(|o| o.id).collect::<Vec<_>>(),
        &ids[1..2],
        "from inclusive, to exclusive"
    );
    assert_eq!(store.last_observation().await.unwrap().unwrap().id, ids[3]);
    assert_eq!(
        store.last_handled_schedule().await.unwrap(),
        Some(ts("2026-12-13T17:00Z"))
    );
}

#[tokio::test]
async fn reprocessing_adds_results_and_keeps_old_ones() {
    let (_dir, store) = fresh().await;
    let id = store_complete(&store, "2026-12-12T17:00Z", 2).await;
    let sets = store.sets(id).await.unwrap();
    assert_eq!(
        sets[0].readings.len(),
        10,
        "raw readings are there to re-reduce"
    );
    let set_id = sets[0].id;
    let mut newer = result(
        "exact",
        "1.1.0",
        ts("2027-01-05T10:00Z"),
        VarOrientation::Hez,
    );
    newer.d_rad += 1e-6;
    newer.flags.clear();
    let rid = store.add_result(set_id, &newer).await.unwrap();
    let all = store.results_for_set(set_id).await.unwrap();
    assert_eq!(all.len(), 3);
    assert_eq!(all[0].result.algorithm_version, "1.0.0", "old result kept");
    assert_eq!((all[2].id, &all[2].result), (rid, &newer), "newest last");
    let err = store.add_result(set_id, &newer).await.unwrap_err();
    assert!(matches!(err, StoreError::DuplicateResult { .. }), "{err}");
    assert!(matches!(
        store.add_result(9999, &newer).await.unwrap_err(),
        StoreError::NoSuchSet(9999)
    ));
}

#[tokio::test]
async fn last_good_result_skips_bad_sets() {
    let (_dir, store) = fresh().await;
    assert!(store.last_good_result().await.unwrap().is_none());
    let id = begin(&store, "2026-12-12T17:00Z").await;
    let mut obs = completed(2, ts("2026-12-12T17:00Z"), VarOrientation::Hez);
    // The later set is bad: its current (last) result carries a bad flag.
    for r in &mut obs.sets[1].results {
        r.flags.push(QualityFlag {
            code: "residual-rms".into(),
            severity: Severity::Bad,
            message: "residual RMS 4.1 nT exceeds 1.0 nT".into(),
            value: Some(4.1),
            limit: Some(1.0),
        });
    }
    store.finish_observation(id, &obs).await.unwrap();
    let good = store.last_good_result().await.unwrap().unwrap();
    let sets = store.sets(id).await.unwrap();
    assert_eq!(good.set_id, sets[0].id);
    assert!(good.result.is_good());
    // Reprocessing the bad set without the flag makes it the latest good one.
    let mut fixed = obs.sets[1].results[0].clone();
    fixed.algorithm_version = "1.1.0".into();
    fixed.flags.clear();
    store.add_result(sets[1].id, &fixed).await.unwrap();
    assert_eq!(
        store.last_good_result().await.unwrap().unwrap().set_id,
        sets[1].id
    );
}

#[tokio::test]
async fn daemon_state_and_read_only_access() {
    let (_dir, path) = temp_db();
    // A read-only open never creates a database.
    let err = Store::open_read_only(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::Open { .. }), "{err}");
    assert!(!path.exists());

    let store = Store::open(&path).await.unwrap();
    assert!(store.daemon_state().await.unwrap().is_none());
    let mut state = DaemonState {
        pid: 4242,
        software_version: "0.1.0".into(),
        started_at: ts("2026-12-12T08:00Z"),
        heartbeat_at: ts("2026-12-12T08:00:30Z"),
        state: "idle".into(),
        detail: None,
        next_run_at: Some(ts("2026-12-12T17:00Z")),
    };
    store.set_daemon_state(&state).await.unwrap();
    state.state = "observing".into();
    state.detail = Some("set 1, D3".into());
    state.heartbeat_at = ts("2026-12-12T17:01:00Z");
    store.set_daemon_state(&state).await.unwrap();
    let id = begin(&store, "2026-12-12T17:00Z").await;

    // A second, read-only handle (as `difluxd status` uses) sees it while the daemon runs.
    let ro = Store::open_read_only(&path).await.unwrap();
    let seen = ro.daemon_state().await.unwrap().unwrap();
    assert_eq!(seen, state);
    assert!(seen.is_alive(
        ts("2026-12-12T17:01:30Z"),
        jiff::SignedDuration::from_secs(90)
    ));
    assert!(!seen.is_alive(
        ts("2026-12-12T17:05:00Z"),
        jiff::SignedDuration::from_secs(90)
    ));
    assert_eq!(ro.last_observation().await.unwrap().unwrap().id, id);
    let err = ro
        .record_attempt(&Attempt {
            scheduled_at: None,
            at: ts("2026-12-12T17:02Z"),
            outcome: Outcome::Skipped,
            stage: "schedule".into(),
            reason: "test".into(),
            observation_id: None,
        })
        .await
        .unwrap_err();
    assert!(
        err.to_string().contains("readonly") || err.to_string().contains("read-only"),
        "{err}"
    );
}

#[tokio::test]
async fn read_only_refuses_a_schema_it_does_not_know() {
    let (_dir, path) = temp_db();
    create_with_future_migration(&path).await;
    let err = Store::open_read_only(&path).await.unwrap_err();
    assert!(
        err.to_string().contains(&format!(
            "has schema version 99, this difluxd expects {}",
            MIGRATIONS.last().unwrap().0
        )),
        "{err}"
    );
}
