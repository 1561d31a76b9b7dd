//! The adopted-baseline fit against curves it must recover.

use diflux_adopt::calendar::{DAY, unix_from_doy};
use diflux_adopt::{
    AdoptConfig, AdoptError, AutoSmoothing, ComponentFit, Continuity, Curve, Discontinuity,
    Extrapolation, Method, Observation, Smoothing, Status, WeightFunction, describe, fit,
};
use diflux_model::random::SplitMix64;

const YEAR: i32 = 2026;

/// Nightly observations at 22:00 of every day in `days`, truth + N(0, sigma).
fn nightly(
    days: std::ops::Range<u32>,
    truth: impl Fn(f64) -> f64,
    sigma: f64,
    seed: u64,
) -> Vec<Observation> {
    // Seeded, so the tests never flake; each observation takes the first deviate of a fresh
    // pair, the series that the tolerances below were set against.
    let mut noise = SplitMix64::new(seed);
    days.map(|d| {
        let t = unix_from_doy(YEAR, f64::from(d) + 22.0 / 24.0);
        Observation::new(t, truth(t) + sigma * noise.normal_pair().0, "auto")
    })
    .collect()
}

fn doy_of(t: f64) -> f64 {
    (t - unix_from_doy(YEAR, 1.0)) / DAY + 1.0
}

#[test]
fn robust_polynomial_recovers_a_quadratic_through_noise_and_outliers() {
    let truth = |t: f64| {
        let d = doy_of(t);
        20_950.0 + 0.02 * d - 4e-5 * d * d
    };
    let mut obs = nightly(1..366, truth, 0.5, 7);
    let outliers = [20usize, 95, 180, 250, 300];
    for (k, &i) in outliers.iter().enumerate() {
        obs[i].value += if k % 2 == 0 { 8.0 } else { -6.0 };
    }
    for weight in [
        WeightFunction::Tukey,
        WeightFunction::Huber,
        WeightFunction::None,
    ] {
        let cfg = AdoptConfig {
            degree: 2,
            weight,
            ..AdoptConfig::default()
        };
        let a = fit(&obs, &[], &cfg).unwrap();
        for &i in &outliers {
            assert_eq!(
                a.residuals[i].status,
                Status::Rejected,
                "{weight:?} outlier {i}"
            );
        }
        let rejected = a.rejected().count();
        // A 3-sigma cut of 360 normal values rejects about one; allow a few.
        assert!(
            rejected <= outliers.len() + 4,
            "{weight:?} rejected {rejected}"
        );
        for dv in a.daily_values(YEAR) {
            let t = unix_from_doy(YEAR, f64::from(dv.doy) + 0.5);
            let err = (dv.value.unwrap() - truth(t)).abs();
            assert!(err < 0.25, "{weight:?} day {} error {err}", dv.doy);
        }
        let seg = &a.segments[0];
        assert!(
            (seg.robust_sigma - 0.5).abs() < 0.08,
            "{weight:?} sigma {}",
            seg.robust_sigma
        );
        assert!((seg.rms - 0.5).abs() < 0.08, "{weight:?} rms {}", seg.rms);
        assert_eq!(seg.degree, Some(2));
        assert!(seg.converged);
        assert_eq!(seg.used + seg.rejected, obs.len());
    }
}

#[test]
fn spline_recovers_a_seasonal_curve() {
    let truth = |t: f64| {
        let d = doy_of(t);
        -2.0 + 0.01 * d + 1.5 * (std::f64::consts::TAU * d / 365.0).sin()
    };
    let mut obs = nightly(1..366, truth, 0.3, 11);
    for i in [40usize, 41, 200, 310] {
        obs[i].value += 5.0;
    }
    for smoothing in [Smoothing::Fixed(1.0), Smoothing::Auto(AutoSmoothing::Gcv)] {
        let cfg = AdoptConfig {
            method: Method::Spline,
            knot_spacing_days: 30.0,
            smoothing,
            ..AdoptConfig::default()
        };
        let a = fit(&obs, &[], &cfg).unwrap();
        for i in [40usize, 41, 200, 310] {
            assert_eq!(a.residuals[i].status, Status::Rejected, "{smoothing:?}");
        }
        let max_err = a
            .daily_values(YEAR)
            .iter()
            .map(|dv| {
                let t = unix_from_doy(YEAR, f64::from(dv.doy) + 0.5);
                (dv.value.unwrap() - truth(t)).abs()
            })
            .fold(0.0, f64::max);
        assert!(max_err < 0.2, "{smoothing:?} max error {max_err}");
        let seg = &a.segments[0];
        assert!(seg.degree.is_none());
        assert!(seg.effective_parameters > 3.0 && seg.effective_parameters < 16.0);
        assert!((seg.robust_sigma - 0.3).abs() < 0.06);
    }
    // A polynomial of degree 1 cannot follow the season: the spline's scatter is smaller.
    let line = fit(&obs, &[], &AdoptConfig::default()).unwrap();
    let worst = line
        .daily_values(YEAR)
        .iter()
        .map(|dv| (dv.value.unwrap() - truth(unix_from_doy(YEAR, f64::from(dv.doy) + 0.5))).abs())
        .fold(0.0, f64::max);
    assert!(worst > 1.0, "{worst}");
}

#[test]
fn spline_bridges_a_gap_even_unpenalised() {
    // Two months without sets: knots there have no data of their own. Unpenalised, the
    // bridge hangs on the poorly determined end coefficients (an error of about 1 nT here);
    // any real penalty bridges it well.
    let mut obs = nightly(1..100, |t| 20_000.0 + 0.01 * doy_of(t), 0.1, 31);
    obs.extend(nightly(170..366, |t| 20_000.0 + 0.01 * doy_of(t), 0.1, 32));
    for (smoothing, tolerance) in [(0.0, 3.0), (1.0, 0.15), (100.0, 0.15)] {
        let cfg = AdoptConfig {
            method: Method::Spline,
            knot_spacing_days: 10.0,
            smoothing: Smoothing::Fixed(smoothing),
            ..AdoptConfig::default()
        };
        let a = fit(&obs, &[], &cfg).unwrap();
        for d in [100.0, 120.0, 135.0, 150.0, 169.0] {
            let v = a.value_at(unix_from_doy(YEAR, d)).unwrap();
            let truth = 20_000.0 + 0.01 * d;
            assert!(
                (v - truth).abs() < tolerance,
                "smoothing {smoothing}, day {d}: {v}"
            );
        }
    }
}

#[test]
fn discontinuity_splits_segments_and_gives_a_jump() {
    let change = unix_from_doy(YEAR, 152.5); // instrument change at noon, day 152
    let truth = move |t: f64| {
        if t < change {
            10.0 + 1e-8 * (t - change)
        } else {
            4.0
        }
    };
    let obs = nightly(1..366, truth, 0.2, 3);
    let disc = [Discontinuity {
        time: change,
        reason: "new fluxgate".into(),
    }];
    let a = fit(&obs, &disc, &AdoptConfig::default()).unwrap();
    assert_eq!(a.segments.len(), 2);
    let before = a.value_at(change - 1.0).unwrap();
    let after = a.value_at(change).unwrap();
    assert!((before - 10.0).abs() < 0.1, "before {before}");
    assert!((after - 4.0).abs() < 0.1, "after {after}");
    let daily = a.daily_values(YEAR);
    let flagged: Vec<u32> = daily
        .iter()
        .filter(|d| d.continuity == Continuity::Discontinuous)
        .map(|d| d.doy)
        .collect();
    assert_eq!(flagged, vec![152]);
    assert_eq!(daily[150].continuity.as_char(), 'c');
    assert_eq!(daily[151].continuity.as_char(), 'd');
    // The same data without the declared discontinuity gives one line through both levels.
    let bridged = fit(&obs, &[], &AdoptConfig::default()).unwrap();
    assert!(bridged.segments[0].rms > 1.0);
    // Plot polylines break at the jump.
    let lines = a.polylines(unix_from_doy(YEAR, 1.0), unix_from_doy(YEAR + 1, 1.0), DAY);
    assert_eq!(lines.len(), 2);
    assert!(lines[0].last().unwrap().0 < change);
    assert_eq!(lines[1][0].0, change);
    // Observations on either side are assigned to their own segment.
    assert!(
        a.residuals
            .iter()
            .all(|r| (r.segment == 1) == (r.time >= change))
    );
}

#[test]
fn flagged_sets_do_not_move_the_fit() {
    let truth = |_t: f64| 3.0;
    let mut obs = nightly(1..100, truth, 0.1, 5);
    let clean = fit(&obs, &[], &AdoptConfig::default()).unwrap();
    // Flag a third of them and make them absurd: nothing may change.
    for o in obs.iter_mut().step_by(3) {
        o.value = 1e4;
        o.flagged = true;
    }
    let a = fit(&obs, &[], &AdoptConfig::default()).unwrap();
    assert_eq!(a.segments[0].flagged, 33);
    assert_eq!(a.rejected().count(), 0);
    for (i, r) in a.residuals.iter().enumerate() {
        assert_eq!(r.status == Status::Flagged, i % 3 == 0);
    }
    let t = unix_from_doy(YEAR, 50.0);
    assert!((a.value_at(t).unwrap() - 3.0).abs() < 0.05);
    assert!((clean.value_at(t).unwrap() - 3.0).abs() < 0.05);
}

#[test]
fn other_instruments_are_carried_but_not_fitted() {
    let mut obs = nightly(1..60, |_| 1.0, 0.05, 9);
    for d in [10.0, 30.0, 50.0] {
        obs.push(Observation::at_doy(YEAR, d, 1.3, "manual"));
    }
    let cfg = AdoptConfig {
        sources: vec!["auto".into()],
        ..AdoptConfig::default()
    };
    let a = fit(&obs, &[], &cfg).unwrap();
    let manual: Vec<_> = a
        .residuals
        .iter()
        .filter(|r| r.status == Status::OtherSource)
        .collect();
    assert_eq!(manual.len(), 3);
    for r in manual {
        assert!((r.residual.unwrap() - 0.3).abs() < 0.05);
    }
    assert_eq!(a.segments[0].other_source, 3);
}

#[test]
fn degenerate_inputs() {
    let cfg = AdoptConfig {
        degree: 3,
        ..AdoptConfig::default()
    };
    // One point: a constant at its value, everywhere in its segment.
    let one = [Observation::at_doy(YEAR, 100.0, 7.25, "auto")];
    let a = fit(&one, &[], &cfg).unwrap();
    assert_eq!(a.segments[0].degree, Some(0));
    assert_eq!(a.value_at(unix_from_doy(YEAR, 1.0)), Some(7.25));
    assert_eq!(a.value_at(unix_from_doy(YEAR, 300.0)), Some(7.25));
    assert_eq!(a.segments[0].robust_sigma, 0.0);

    // Two points and a configured cubic: a straight line through both, held at the ends.
    let two = [
        Observation::at_doy(YEAR, 10.0, 1.0, "auto"),
        Observation::at_doy(YEAR, 20.0, 2.0, "auto"),
    ];
    let a = fit(&two, &[], &cfg).unwrap();
    assert_eq!(a.segments[0].degree, Some(1));
    assert!((a.value_at(unix_from_doy(YEAR, 15.0)).unwrap() - 1.5).abs() < 1e-9);
    assert!((a.value_at(unix_from_doy(YEAR, 40.0)).unwrap() - 2.0).abs() < 1e-9);
    let extend = AdoptConfig {
        extrapolation: Extrapolation::Extend,
        ..cfg.clone()
    };
    let a = fit(&two, &[], &extend).unwrap();
    assert!((a.value_at(unix_from_doy(YEAR, 40.0)).unwrap() - 4.0).abs() < 1e-9);

    // A spline with two points falls back to a line too.
    let spline = AdoptConfig {
        method: Method::Spline,
        ..AdoptConfig::default()
    };
    let a = fit(&two, &[], &spline).unwrap();
    assert_eq!(a.segments[0].degree, Some(1));

    // A segment with no observation: no curve there, daily values missing.
    let disc = [
        Discontinuity {
            time: unix_from_doy(YEAR, 100.0),
            reason: "pier change".into(),
        },
        Discontinuity {
            time: unix_from_doy(YEAR, 200.0),
            reason: "instrument back".into(),
        },
    ];
    let mut obs = nightly(1..100, |_| 5.0, 0.1, 1);
    obs.extend(nightly(200..366, |_| 6.0, 0.1, 2));
    let a = fit(&obs, &disc, &AdoptConfig::default()).unwrap();
    assert_eq!(a.segments[1].curve, Curve::Empty);
    let daily = a.daily_values(YEAR);
    assert!(daily[99..199].iter().all(|d| d.value.is_none()));
    assert!(daily[..99].iter().all(|d| d.value.is_some()));
    assert!(daily[199..].iter().all(|d| d.value.is_some()));

    // Nothing usable: a clear error.
    let all_flagged: Vec<_> = nightly(1..10, |_| 1.0, 0.1, 4)
        .into_iter()
        .map(Observation::flagged)
        .collect();
    let err = fit(&all_flagged, &[], &AdoptConfig::default()).unwrap_err();
    assert_eq!(
        err,
        AdoptError::NoUsableObservations {
            total: 9,
            flagged: 9,
            other_source: 0
        }
    );
    assert!(err.to_string().contains("9 flagged"));
    assert!(matches!(
        fit(&[], &[], &AdoptConfig::default()),
        Err(AdoptError::NoUsableObservations { total: 0, .. })
    ));

    // Non-finite input is named.
    let bad = [Observation::at_doy(YEAR, 1.0, f64::NAN, "auto")];
    assert_eq!(
        fit(&bad, &[], &AdoptConfig::default()).unwrap_err(),
        AdoptError::NonFinite {
            index: 0,
            field: "value"
        }
    );
}

#[test]
fn exact_data_with_one_outlier() {
    // Noise-free line: the MAD is zero, yet the outlier must be rejected and the line exact.
    let mut obs = nightly(1..30, |t| 2.0 + doy_of(t) * 0.1, 0.0, 1);
    obs[10].value += 1.0;
    let a = fit(&obs, &[], &AdoptConfig::default()).unwrap();
    assert_eq!(a.residuals[10].status, Status::Rejected);
    assert_eq!(a.rejected().count(), 1);
    assert!(a.segments[0].rms < 1e-9);

    // Exact zeros with outliers either side: the first least-squares fit leaves every good
    // residual at the same offset, which must not pass for a perfect fit.
    let mut obs: Vec<Observation> = (0..120)
        .map(|i| Observation::at_doy(YEAR, 1.0 + 3.0 * f64::from(i), 0.0, "auto"))
        .collect();
    let outliers = [9usize, 20, 21, 30, 47, 61, 90];
    for (k, &i) in outliers.iter().enumerate() {
        obs[i].value = if k % 2 == 0 { 20.0 } else { -20.0 };
    }
    for weight in [
        WeightFunction::Tukey,
        WeightFunction::Huber,
        WeightFunction::None,
    ] {
        let cfg = AdoptConfig {
            weight,
            ..AdoptConfig::default()
        };
        let a = fit(&obs, &[], &cfg).unwrap();
        assert_eq!(a.rejected().count(), outliers.len(), "{weight:?}");
        assert!(a.value_at(unix_from_doy(YEAR, 100.0)).unwrap().abs() < 1e-9);
    }
}

#[test]
fn configuration_from_toml() {
    let cfg: AdoptConfig = toml::from_str(
        r#"
        method = "spline"
        knot_spacing_days = 20
        smoothing = "gcv"
        weight = "huber"
        reject_sigma = 2.5
        sources = ["autodif"]
        "#,
    )
    .unwrap();
    assert_eq!(cfg.method, Method::Spline);
    assert_eq!(cfg.knot_spacing_days, 20.0);
    assert_eq!(cfg.smoothing, Smoothing::Auto(AutoSmoothing::Gcv));
    assert_eq!(cfg.weight, WeightFunction::Huber);
    assert_eq!(cfg.tuning_constant(), 1.345);
    assert_eq!(cfg.degree, 1);
    let cfg: AdoptConfig = toml::from_str("smoothing = 3.5").unwrap();
    assert_eq!(cfg.smoothing, Smoothing::Fixed(3.5));
    let never: AdoptConfig = toml::from_str("reject_sigma = inf").unwrap();
    never.validate().unwrap();
    let empty: AdoptConfig = toml::from_str("").unwrap();
    assert_eq!(empty, AdoptConfig::default());

    let typo = toml::from_str::<AdoptConfig>("degre = 2").unwrap_err();
    assert!(typo.to_string().contains("degre"), "{typo}");
    let bad_method = toml::from_str::<AdoptConfig>("method = \"lowess\"").unwrap_err();
    assert!(bad_method.to_string().contains("lowess"), "{bad_method}");

    let cfg = AdoptConfig {
        degree: 4,
        ..AdoptConfig::default()
    };
    let err = fit(&[Observation::new(0.0, 1.0, "a")], &[], &cfg).unwrap_err();
    assert!(err.to_string().contains("degree = 4"), "{err}");
    for (field, cfg) in [
        (
            "reject_sigma",
            AdoptConfig {
                reject_sigma: 0.0,
                ..AdoptConfig::default()
            },
        ),
        (
            "knot_spacing_days",
            AdoptConfig {
                knot_spacing_days: -1.0,
                ..AdoptConfig::default()
            },
        ),
        (
            "smoothing",
            AdoptConfig {
                smoothing: Smoothing::Fixed(-1.0),
                ..AdoptConfig::default()
            },
        ),
        (
            "tuning",
            AdoptConfig {
                tuning: Some(0.0),
                ..AdoptConfig::default()
            },
        ),
        (
            "max_iterations",
            AdoptConfig {
                max_iterations: 0,
                ..AdoptConfig::default()
            },
        ),
    ] {
        match cfg.validate() {
            Err(AdoptError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}

#[test]
fn comments_describe_the_adoption_within_53_characters() {
    let change = unix_from_doy(YEAR, 152.5);
    let disc = [Discontinuity {
        time: change,
        reason: "fluxgate replaced".into(),
    }];
    let mut h = nightly(1..366, |_| 20_950.0, 0.5, 21);
    h[5].flagged = true;
    h[100].value += 10.0;
    let d = nightly(1..366, |_| 12.5, 0.02, 22);
    let cfg = AdoptConfig::default();
    let fh = fit(&h, &disc, &cfg).unwrap();
    let fd = fit(&d, &disc, &cfg).unwrap();
    let lines = describe(&[
        ComponentFit {
            name: "H",
            unit: "nT",
            fit: &fh,
        },
        ComponentFit {
            name: "D",
            unit: "min",
            fit: &fd,
        },
    ]);
    assert!(lines.iter().all(|l| l.chars().count() <= 53), "{lines:#?}");
    let text = lines.join(" ");
    assert!(text.contains("robust straight line"), "{text}");
    assert!(text.contains("Tukey biweight"), "{text}");
    assert!(text.contains("3 robust sigma rejected"), "{text}");
    assert!(text.contains("2026-06-01 (fluxgate replaced)"), "{text}");
    assert!(
        text.contains("H segment 1: 149 used, 1 rejected, 1 flagged"),
        "{text}"
    );
    assert!(text.contains("D segment 2:"), "{text}");
    assert!(text.contains("robust sigma"), "{text}");
}
