//! The network's view against a real PostgreSQL server: the status of every station (its
//! last observation and age, its latest baselines, its flagged sets, silence), and a
//! station's exports and night report read from the central store, which are the ones its
//! own database gives.

use crate::fixtures::{begin, store_complete, ts};
use diflux_central::testing::{fresh_database, server_url};
use diflux_central::*;
use diflux_reports::data::parse_date;
use diflux_reports::{DateRange, export, load_sets, report};
use diflux_store::{Baselines, Severity, Status, Store};
use jiff::SignedDuration;

/// A station database of `SIM` with two complete observations (2 sets on 1 March, 1 set on
/// 3 March) and a failed one after them, synced into the store of `db`.
async fn synced_station(db: &testing::TestDatabase, dir: &std::path::Path) -> Store {
    let store = Store::open(&dir.join("station.sqlite")).await.unwrap();
    store_complete(&store, "2026-03-01T01:00:00Z", 2).await;
    store_complete(&store, "2026-03-03T01:00:00Z", 1).await;
    let failed = begin(&store, "2026-03-03T03:00:00Z").await;
    store
        .fail_observation(failed, ts("2026-03-03T03:02:00Z"), "mark", "no mark found")
        .await
        .unwrap();
    let config = db.station("SIM", dir).await;
    let central = Central::connect_station(&config).await.unwrap();
    sync(&store, &central, "SIM", 50).await.unwrap();
    store
}

#[tokio::test]
async fn the_status_shows_each_station_its_last_observation_baselines_flags_and_silence() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "network_status").await;
    let dir = tempfile::tempdir().unwrap();
    synced_station(&db, dir.path()).await;
    // A station registered that has never sent anything.
    db.station("OTH", dir.path()).await;

    let options = StatusOptions::at(ts("2026-03-04T00:00:00Z"));
    let status = db.admin.network_status(&options).await.unwrap();
    let codes: Vec<&str> = status.iter().map(|s| s.code.as_str()).collect();
    assert_eq!(codes, ["OTH", "SIM"]);

    let oth = &status[0];
    assert_eq!(
        (
            &oth.last_observation,
            oth.age,
            &oth.last_baselines,
            oth.silent
        ),
        (&None, None, &None, true),
        "never heard of: silent"
    );
    assert!(oth.flags.is_empty());

    let sim = &status[1];
    assert!(!sim.silent);
    let last = sim.last_observation.as_ref().unwrap();
    assert_eq!(
        (last.started_at, last.status, last.reason.as_deref()),
        (
            ts("2026-03-03T03:00:00Z"),
            Status::Failed,
            Some("no mark found")
        )
    );
    assert_eq!(sim.age, Some(SignedDuration::from_hours(21)));
    // The baselines are the last result's, of the complete observation before the failure.
    let baselines = sim.last_baselines.as_ref().unwrap();
    assert_eq!(baselines.reference_time, ts("2026-03-03T01:02:00Z"));
    assert_eq!(
        baselines.baselines,
        Baselines::Hez {
            h_nt: 12.5,
            d_rad: -0.0012,
            z_nt: -3.25
        }
    );
    assert_eq!(baselines.baseline_f_nt, Some(-1.2));
    // Every set of the week carries the fixtures' warning; each set counts once, whatever
    // the number of methods that flagged it.
    assert_eq!(
        sim.flags,
        [FlagCount {
            code: "s0-halves".into(),
            severity: Severity::Warning,
            sets: 3
        }]
    );

    // Three days later, SIM has gone silent too, unless silence is measured more leniently;
    // a one-day window holds no flagged set.
    let later = StatusOptions::at(ts("2026-03-06T03:00:01Z"));
    let status = db.admin.network_status(&later).await.unwrap();
    assert!(status[1].silent, "72 h without an observation");
    let lenient = StatusOptions {
        silent_after: SignedDuration::from_hours(96),
        flag_window: SignedDuration::from_hours(24),
        ..later
    };
    let status = db.admin.network_status(&lenient).await.unwrap();
    assert!(!status[1].silent);
    assert!(status[1].flags.is_empty());
}

#[tokio::test]
async fn exports_and_reports_from_the_central_store_are_the_stations_own() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "central_export").await;
    let dir = tempfile::tempdir().unwrap();
    let store = synced_station(&db, dir.path()).await;
    let central = CentralStation::new(db.admin.clone(), "SIM");

    let range = DateRange::parse("2026-03-01", "2026-03-31").unwrap();
    let (here, here_count) = load_sets(&store, &range).await.unwrap();
    let (there, there_count) = load_sets(&central, &range).await.unwrap();
    assert_eq!(here.len(), 3);
    assert_eq!((&there, there_count), (&here, here_count));
    assert_eq!(export::csv(&there), export::csv(&here));
    assert_eq!(export::json(&there, &range), export::json(&here, &range));

    for night in ["2026-03-01", "2026-03-03"] {
        let night = parse_date(night).unwrap();
        assert_eq!(
            report::night(&central, night).await.unwrap(),
            report::night(&store, night).await.unwrap()
        );
    }
    let e = report::night(&central, parse_date("2026-03-02").unwrap())
        .await
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no observation started on 2026-03-02") && e.contains("station SIM"),
        "{e}"
    );

    let e = db
        .admin
        .check_readable("XYZ")
        .await
        .unwrap_err()
        .to_string();
    assert!(e.contains("has no station XYZ"), "{e}");
    db.admin.check_readable("SIM").await.unwrap();
}

#[tokio::test]
async fn the_background_sync_keeps_its_last_report_for_the_backlog() {
    let Some(url) = server_url() else { return };
    let db = fresh_database(&url, "backlog_report").await;
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("station.sqlite"))
        .await
        .unwrap();
    store_complete(&store, "2026-03-01T01:00:00Z", 2).await;
    let config = db.station("SIM", dir.path()).await;
    let background = BackgroundSync::new(config, store.clone(), "SIM");
    assert_eq!(
        background.last_report(),
        None,
        "nothing before the first sync"
    );

    let report = background.start().unwrap().await.unwrap().unwrap();
    assert_eq!(background.last_report(), Some(report));
    assert_eq!((report.sent.observations, report.backlog.total()), (1, 0));

    // The next observation goes with the next sync; the first is found there.
    store_complete(&store, "2026-03-02T01:00:00Z", 1).await;
    let report = background.start().unwrap().await.unwrap().unwrap();
    assert_eq!(
        (report.sent.observations, report.already_there.observations),
        (1, 1)
    );
    assert_eq!(background.last_report(), Some(report));
}
