//! Cost of storing and reading a whole observation: `cargo bench -p diflux-store`.
//!
//! The write is dominated by the fsyncs of `synchronous = FULL`, so the figure depends on the
//! disk; it is the latency one nightly observation adds, not a throughput target.

#[path = "../tests/it/support.rs"]
mod support;

use criterion::{Criterion, criterion_group, criterion_main};
use diflux_store::{Store, VarOrientation};
use jiff::SignedDuration;
use support::*;

fn store(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let db = rt
        .block_on(Store::open(&dir.path().join("bench.sqlite")))
        .unwrap();
    let mut start = ts("2026-12-12T17:00Z");
    let mut last = 0;
    c.bench_function(
        "begin + finish observation (2 sets, 20 readings, 4 results)",
        |b| {
            b.iter(|| {
                start += SignedDuration::from_hours(1);
                let obs = completed(2, start, VarOrientation::Hez);
                rt.block_on(async {
                    let id = db
                        .begin_observation(&new_observation(
                            "2026-12-12T17:00Z",
                            "2026-12-12T17:00Z",
                        ))
                        .await
                        .unwrap();
                    db.finish_observation(id, &obs).await.unwrap();
                    last = id;
                })
            })
        },
    );
    c.bench_function("read whole observation", |b| {
        b.iter(|| rt.block_on(db.observation(last)).unwrap().unwrap())
    });
}

criterion_group!(benches, store);
criterion_main!(benches);
