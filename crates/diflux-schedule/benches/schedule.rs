//! Cost of finding the next scheduled run: `cargo bench -p diflux-schedule`.

use criterion::{Criterion, criterion_group, criterion_main};
use diflux_schedule::Schedule;
use jiff::Timestamp;
use jiff::tz::TimeZone;
use std::hint::black_box;

fn next_after(c: &mut Criterion) {
    let tz = TimeZone::get("Europe/Berlin").unwrap();
    // Just before the spring-forward gap, the worst place for the gap handling.
    let t: Timestamp = "2026-03-28T23:59:59Z".parse().unwrap();
    for (name, exprs) in [
        ("daily two times", vec!["01:30", "03:30"]),
        ("weekly", vec!["30 2 * * SUN"]),
        ("every minute", vec!["* * * * *"]),
    ] {
        let s = Schedule::parse(&exprs, tz.clone()).unwrap();
        c.bench_function(&format!("next_after {name}"), |b| {
            b.iter(|| s.next_after(black_box(t)))
        });
    }
}

criterion_group!(benches, next_after);
criterion_main!(benches);
