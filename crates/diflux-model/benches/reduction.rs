//! Sets reduced per second, both methods, and a ten-year archive of nightly sets.
//!
//! `cargo bench -p diflux-model --bench reduction`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use diflux_model::angles::{ARCMIN, DEG};
use diflux_model::paper::{SplitMix64, random_errors};
use diflux_model::synthetic::synthetic_set_with_variometer;
use diflux_model::{Baseline, Method, ReadingSet, reduce};
use std::hint::black_box;

/// Nightly sets with a variometer and stop errors, tilts and collimations within ±10′.
fn nightly_sets(count: usize) -> Vec<ReadingSet> {
    let baseline = Baseline::Hez {
        n0: 30_150.0,
        d0: -5.2 * DEG,
        z0: 43_600.0,
    };
    let mut rng = SplitMix64::new(42);
    (0..count)
        .map(|night| {
            let t0 = night as f64 * 86_400.0;
            let errors = random_errors(&mut rng, 10.0 * ARCMIN);
            synthetic_set_with_variometer(
                &baseline,
                |t| {
                    [
                        20.0 * (t / 7000.0).sin(),
                        5.0 * (t / 3000.0).cos(),
                        0.001 * t,
                    ]
                },
                &errors,
                t0,
                45.0,
                1,
            )
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let sets = nightly_sets(256);
    let mut group = c.benchmark_group("reduce one set (8 readings, HEZ variometer)");
    group.throughput(Throughput::Elements(1));
    for (name, method) in [
        ("exact", Method::Exact),
        ("first-order", Method::FirstOrder),
    ] {
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % sets.len();
                black_box(reduce(black_box(&sets[k]), method).unwrap())
            })
        });
    }
    group.finish();

    let archive = nightly_sets(3653);
    let mut group = c.benchmark_group("re-reduce ten years of nightly sets (3653 sets)");
    group.sample_size(10);
    group.throughput(Throughput::Elements(archive.len() as u64));
    for (name, method) in [
        ("exact", Method::Exact),
        ("first-order", Method::FirstOrder),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                for set in &archive {
                    black_box(reduce(set, method).unwrap());
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
