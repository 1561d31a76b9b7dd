//! Cost of a sync into the central store: a station's 100 nights (200 observations of two
//! sets, 20 readings and 4 results each) sent to an empty store, and a sync that finds
//! nothing new. Needs the PostgreSQL server of `scripts/test.sh` (`DIFLUX_POSTGRES_URL`):
//! `DIFLUX_POSTGRES_URL=... cargo bench -p diflux-central`.
//!
//! The figures are those of one station on a loopback link, the starting point of the
//! network-scale benchmark, not a target.

#[path = "../../diflux-store/tests/it/support.rs"]
mod fixtures;

use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use diflux_central::testing::{fresh_database, server_url};
use diflux_central::{Central, sync};
use diflux_store::Store;
use fixtures::{store_complete, ts};
use jiff::SignedDuration;

const OBSERVATIONS: i64 = 200;

fn sync_bench(c: &mut Criterion) {
    let Some(url) = server_url() else { return };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let store = rt.block_on(async {
        let store = Store::open(&dir.path().join("station.sqlite"))
            .await
            .unwrap();
        let start = ts("2026-01-01T01:00:00Z");
        for i in 0..OBSERVATIONS {
            let at = start + SignedDuration::from_hours(12 * i);
            store_complete(&store, &at.to_string(), 2).await;
        }
        store
    });
    let mut group = c.benchmark_group("sync");
    group.sample_size(10);
    group.bench_function("200 observations into an empty store, batches of 50", |b| {
        b.iter_custom(|iterations| {
            let mut spent = Duration::ZERO;
            for _ in 0..iterations {
                rt.block_on(async {
                    let db = fresh_database(&url, "bench").await;
                    let config = db.station("SIM", dir.path()).await;
                    let central = Central::connect_station(&config).await.unwrap();
                    let t0 = Instant::now();
                    let report = sync(&store, &central, "SIM", 50).await.unwrap();
                    spent += t0.elapsed();
                    assert_eq!(report.sent.observations, OBSERVATIONS as usize);
                    central.close().await;
                })
            }
            spent
        })
    });
    let (db, central) = rt.block_on(async {
        let db = fresh_database(&url, "bench_nothing").await;
        let config = db.station("SIM", dir.path()).await;
        let central = Central::connect_station(&config).await.unwrap();
        sync(&store, &central, "SIM", 50).await.unwrap();
        (db, central)
    });
    group.bench_function("nothing new (200 observations held)", |b| {
        b.iter(|| rt.block_on(sync(&store, &central, "SIM", 50)).unwrap())
    });
    group.finish();
    drop(db);
}

criterion_group!(benches, sync_bench);
criterion_main!(benches);
