//! Cost of one scrape and one page view on a station with a year of nightly observations
//! (365 nights, 2 sets each): `cargo bench -p diflux-web`.
//!
//! "cold" reads the database as after a new observation (a fresh monitor, nothing reused);
//! "warm" reuses the stored data, as scrapes between two observations do.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use diflux_reports::synthetic::{YearSpec, write_year};
use diflux_store::Store;
use diflux_web::{DeviceLink, Monitor, StationInfo, SyncBacklog, metrics, page};

fn monitor(store: &Store) -> Monitor {
    Monitor::new(
        store.clone(),
        StationInfo {
            code: "TST".into(),
            name: "Test".into(),
            version: "0".into(),
        },
        vec![DeviceLink {
            name: "fluxgate".into(),
            link: "/dev/ttyX".into(),
        }],
        SyncBacklog::default(),
    )
}

fn status(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let store = rt.block_on(async {
        let store = Store::open(&dir.path().join("year.sqlite")).await.unwrap();
        write_year(&store, &YearSpec::default(), 0..365)
            .await
            .unwrap();
        store
    });
    c.bench_function(
        "cold: gather the status (90 days) and render the metrics",
        |b| {
            b.iter(|| {
                let m = monitor(&store);
                metrics::render(&rt.block_on(m.status()).unwrap())
            })
        },
    );
    let warm = Arc::new(monitor(&store));
    rt.block_on(warm.status()).unwrap();
    c.bench_function("warm: gather the status and render the metrics", |b| {
        b.iter(|| metrics::render(&rt.block_on(warm.status()).unwrap()))
    });
    let status = rt.block_on(warm.status()).unwrap();
    c.bench_function("render the page (90 days plotted)", |b| {
        b.iter(|| page::render(&status))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = status
}
criterion_main!(benches);
