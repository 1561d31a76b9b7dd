//! Fitting a year of nightly baselines: `cargo bench -p diflux-adopt --bench adopt`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use diflux_adopt::calendar::unix_from_doy;
use diflux_adopt::{
    AdoptConfig, AutoSmoothing, Discontinuity, Method, Observation, Smoothing, fit,
};

fn year() -> Vec<Observation> {
    (1..=365)
        .map(|d| {
            let doy = f64::from(d) + 0.9;
            // A deterministic wiggle stands in for noise; every 50th set is an outlier.
            let wiggle = 0.3 * ((d * 7919 % 101) as f64 / 50.0 - 1.0);
            let outlier = if d % 50 == 0 { 5.0 } else { 0.0 };
            let v = 20_950.0 + 0.01 * doy + (doy / 58.0).sin() + wiggle + outlier;
            Observation::at_doy(2026, doy, v, "auto")
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let obs = year();
    let disc = [Discontinuity {
        time: unix_from_doy(2026, 180.5),
        reason: "instrument change".into(),
    }];
    let cases = [
        ("line", AdoptConfig::default()),
        (
            "cubic",
            AdoptConfig {
                degree: 3,
                ..AdoptConfig::default()
            },
        ),
        (
            "spline-30d",
            AdoptConfig {
                method: Method::Spline,
                ..AdoptConfig::default()
            },
        ),
        (
            "spline-30d-gcv",
            AdoptConfig {
                method: Method::Spline,
                smoothing: Smoothing::Auto(AutoSmoothing::Gcv),
                ..AdoptConfig::default()
            },
        ),
    ];
    let mut g = c.benchmark_group("fit a year of nightly sets, 2 segments");
    for (name, cfg) in &cases {
        g.bench_function(*name, |b| {
            b.iter(|| fit(black_box(&obs), black_box(&disc), cfg).unwrap())
        });
    }
    g.finish();
    let a = fit(&obs, &disc, &AdoptConfig::default()).unwrap();
    c.bench_function("daily values of a year", |b| {
        b.iter(|| black_box(&a).daily_values(2026))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
