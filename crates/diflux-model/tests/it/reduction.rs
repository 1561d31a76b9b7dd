//! Both reductions against the exact forward model: variometer sets, repeats, signs of every
//! first-order term, uncertainties, and the sets that must be refused.

use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi};
use diflux_model::paper::{SplitMix64, random_errors, table3_field};
use diflux_model::synthetic::{SetErrors, synthetic_set, synthetic_set_with_variometer};
use diflux_model::{Baseline, InstrumentErrors, Method, ReduceError, reduce};
use proptest::prelude::*;

fn station_baseline_hez() -> Baseline {
    Baseline::Hez {
        n0: 30_150.0,
        d0: -5.2 * DEG,
        z0: 43_600.0,
    }
}

/// A variometer record with a few nT of change over a set.
fn variometer(t: f64) -> [f64; 3] {
    [
        120.0 + 4.0 * (t / 300.0).sin(),
        -35.0 + 3.0 * (t / 200.0).cos(),
        55.0 - 0.01 * t,
    ]
}

fn arcsec(a: f64) -> f64 {
    a / ARCSEC
}

#[test]
fn exact_recovers_hez_baselines_in_a_changing_field() {
    let b = station_baseline_hez();
    let errors = random_errors(&mut SplitMix64::new(7), 10.0 * ARCMIN);
    let set = synthetic_set_with_variometer(&b, variometer, &errors, 0.0, 45.0, 1);
    let r = reduce(&set, Method::Exact).unwrap();
    let Some(Baseline::Hez { n0, d0, z0 }) = r.baseline else {
        panic!("no HEZ baseline: {:?}", r.baseline)
    };
    let [tn0, td0, tz0] = b.params();
    assert!((n0 - tn0).abs() < 1e-5, "N0 {n0} vs {tn0}");
    assert!(arcsec(d0 - td0).abs() < 1e-3, "D0 {d0} vs {td0}");
    assert!((z0 - tz0).abs() < 1e-5, "Z0 {z0} vs {tz0}");
    assert!((r.sensor_offset_nt - errors.instrument.offset_nt).abs() < 1e-5);
    assert!(arcsec(r.gamma - errors.instrument.gamma).abs() < 1e-3);
    assert!(arcsec(r.epsilon - errors.instrument.epsilon).abs() < 1e-3);
    // D, I, F refer to the reading nearest the mean time (the earlier of the two middle ones),
    // with its own variometer values.
    assert!((r.reference_time - 3.0 * 45.0).abs() < 1e-9);
}

#[test]
fn exact_recovers_xyz_baselines_with_repeated_readings() {
    let b = Baseline::Xyz {
        x0: 30_000.0,
        y0: -2_800.0,
        z0: 43_600.0,
    };
    let errors = random_errors(&mut SplitMix64::new(8), 10.0 * ARCMIN);
    let set = synthetic_set_with_variometer(&b, variometer, &errors, 1000.0, 30.0, 2);
    assert_eq!(set.readings.len(), 16);
    let r = reduce(&set, Method::Exact).unwrap();
    let got = r.baseline.unwrap().params();
    for (g, t) in got.iter().zip(b.params()) {
        assert!((g - t).abs() < 1e-5, "{got:?} vs {:?}", b.params());
    }
}

#[test]
fn first_order_uses_each_readings_variometer_value() {
    // A field change of several nT during the set: first-order with the variometer stays close;
    // exact is exact.
    let b = station_baseline_hez();
    let errors = SetErrors::default();
    let set = synthetic_set_with_variometer(&b, variometer, &errors, 0.0, 60.0, 1);
    let fo = reduce(&set, Method::FirstOrder).unwrap();
    let ex = reduce(&set, Method::Exact).unwrap();
    let Some(Baseline::Hez { d0: fo_d0, .. }) = fo.baseline else {
        panic!()
    };
    let Some(Baseline::Hez { d0: ex_d0, .. }) = ex.baseline else {
        panic!()
    };
    assert!(
        arcsec(fo_d0 - (-5.2 * DEG)).abs() < 1.0,
        "first-order D0 off by {}″",
        arcsec(fo_d0 + 5.2 * DEG)
    );
    assert!(arcsec(ex_d0 - (-5.2 * DEG)).abs() < 1e-3);
}

#[test]
fn every_first_order_term_has_the_sign_of_the_forward_model() {
    // One error at a time, 10′ each: with a wrong sign a term would leave ~2 × its effect
    // (hundreds of arcseconds); with the right sign only second-order remains.
    let truth = table3_field();
    let e = 10.0 * ARCMIN;
    let mut cases: Vec<(String, SetErrors)> = Vec::new();
    for k in 0..8 {
        let mut s = SetErrors::default();
        s.dphi[k] = e;
        cases.push((format!("dphi[{k}]"), s));
        let mut s = SetErrors::default();
        s.dbeta[k] = e;
        cases.push((format!("dbeta[{k}]"), s));
    }
    for (name, tilt) in [("A", (e, 0.0)), ("B", (0.0, e))] {
        let s = SetErrors {
            tilt: [tilt; 8],
            ..SetErrors::default()
        };
        cases.push((format!("tilt {name}"), s));
    }
    for (name, inst) in [
        ("gamma", InstrumentErrors::collimation(e, 0.0, 0.0)),
        ("epsilon", InstrumentErrors::collimation(0.0, e, 0.0)),
        ("S0", InstrumentErrors::collimation(0.0, 0.0, 40.0)),
    ] {
        cases.push((
            name.to_string(),
            SetErrors {
                instrument: inst,
                ..SetErrors::default()
            },
        ));
    }
    for (name, errors) in cases {
        let set = synthetic_set(&truth, &errors);
        let r = reduce(&set, Method::FirstOrder).unwrap();
        let d = arcsec(wrap_pi(r.field.declination - truth.declination));
        let i = arcsec(r.field.inclination - truth.inclination);
        assert!(
            d.abs() < 0.5 && i.abs() < 0.5,
            "{name}: D error {d}″, I error {i}″"
        );
    }
}

#[test]
fn halves_estimate_offset_and_collimation_separately() {
    let truth = table3_field();
    let mut errors = random_errors(&mut SplitMix64::new(3), 5.0 * ARCMIN);
    errors.instrument = InstrumentErrors::collimation(3.0 * ARCMIN, -4.0 * ARCMIN, 12.5);
    let set = synthetic_set(&truth, &errors);
    for method in [Method::Exact, Method::FirstOrder] {
        let r = reduce(&set, method).unwrap();
        let tol = if method == Method::Exact { 1e-4 } else { 0.5 };
        let eps_z = -4.0 * ARCMIN * truth.vertical();
        for half in [r.d_half, r.i_half] {
            assert!(
                (half.sensor_offset_nt - 12.5).abs() < tol,
                "{method:?} {half:?}"
            );
            assert!(
                (half.epsilon_z_nt - eps_z).abs() < tol * 2.0,
                "{method:?} {half:?} vs {eps_z}"
            );
        }
        assert!(
            (r.delta_h_nt - 3.0 * ARCMIN * truth.horizontal()).abs() < tol * 2.0,
            "{method:?}"
        );
    }
}

#[test]
fn unlabelled_readings_reduce_like_labelled_ones() {
    let truth = table3_field();
    let errors = random_errors(&mut SplitMix64::new(11), 10.0 * ARCMIN);
    let labelled = synthetic_set(&truth, &errors);
    let mut unlabelled = labelled.clone();
    for r in &mut unlabelled.readings {
        r.position = None;
    }
    let a = reduce(&labelled, Method::Exact).unwrap();
    let b = reduce(&unlabelled, Method::Exact).unwrap();
    assert_eq!(a.positions, b.positions);
    assert!(arcsec(a.field.declination - b.field.declination).abs() < 1e-9);
}

#[test]
fn unlabelled_readings_exactly_on_the_nulls_are_ambiguous() {
    let mut set = synthetic_set(&table3_field(), &SetErrors::default());
    for r in &mut set.readings {
        r.position = None;
    }
    assert_eq!(
        reduce(&set, Method::Exact).unwrap_err(),
        ReduceError::AmbiguousSense
    );
}

#[test]
fn uncertainties_match_the_scatter_of_noisy_sets() {
    // Monte Carlo: 300 sets with 0.3 nT fluxgate noise; the reported σ of D and I should match
    // the observed scatter to within a factor of 1.5.
    let mut rng = SplitMix64::new(99);
    let (mut d_err, mut i_err, mut d_sigma, mut i_sigma) = (Vec::new(), Vec::new(), 0.0, 0.0);
    let n = 300;
    for _ in 0..n {
        let errors = random_errors(&mut rng, 10.0 * ARCMIN);
        let mut set = synthetic_set_with_variometer(
            &station_baseline_hez(),
            |_| [0.0; 3],
            &errors,
            0.0,
            60.0,
            2,
        );
        set.orientation = None;
        for r in &mut set.readings {
            r.variometer = None;
            // Box–Muller from two uniforms.
            let (u1, u2) = (rng.next_f64().max(1e-12), rng.next_f64());
            r.s_nt += 0.3 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        }
        let field =
            diflux_model::Field::from_vector(&station_baseline_hez().field_vector([0.0; 3]));
        let r = reduce(&set, Method::Exact).unwrap();
        let u = r.uncertainty.expect("redundant set has uncertainties");
        d_err.push(arcsec(r.field.declination - field.declination));
        i_err.push(arcsec(r.field.inclination - field.inclination));
        d_sigma += arcsec(u.declination) / n as f64;
        i_sigma += arcsec(u.inclination) / n as f64;
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let (d_rms, i_rms) = (rms(&d_err), rms(&i_err));
    assert!(
        d_sigma / d_rms > 0.66 && d_sigma / d_rms < 1.5,
        "D: σ {d_sigma}″ vs scatter {d_rms}″"
    );
    assert!(
        i_sigma / i_rms > 0.66 && i_sigma / i_rms < 1.5,
        "I: σ {i_sigma}″ vs scatter {i_rms}″"
    );
}

#[test]
fn refused_sets_name_the_reading() {
    let truth = table3_field();
    let errors = random_errors(&mut SplitMix64::new(5), 10.0 * ARCMIN);
    let good = synthetic_set(&truth, &errors);

    let mut set = good.clone();
    set.readings.remove(2);
    let err = reduce(&set, Method::Exact).unwrap_err();
    assert!(
        matches!(
            err,
            ReduceError::MissingPosition {
                position: diflux_model::Position::D3,
                ..
            }
        ),
        "{err}"
    );

    let mut set = good.clone();
    set.readings[5].s_nt = f64::NAN;
    let err = reduce(&set, Method::Exact).unwrap_err();
    assert_eq!(
        err,
        ReduceError::NotFinite {
            index: 5,
            quantity: "fluxgate S"
        }
    );

    let mut set = good.clone();
    set.readings[1].pose.phi += 20.0 * DEG;
    let err = reduce(&set, Method::FirstOrder).unwrap_err();
    assert!(
        matches!(err, ReduceError::OffPosition { index: 1, .. }),
        "{err}"
    );

    let mut set = good.clone();
    set.readings[6].s_nt += 60.0;
    let err = reduce(&set, Method::Exact).unwrap_err();
    assert!(
        matches!(err, ReduceError::ReadingDoesNotFit { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("does not fit"));

    let mut set = good.clone();
    for r in &mut set.readings {
        r.scalar_nt = None;
    }
    assert_eq!(
        reduce(&set, Method::Exact).unwrap_err(),
        ReduceError::NoScalar
    );

    let mut set = good.clone();
    set.orientation = Some(diflux_model::Orientation::Hez);
    assert_eq!(
        reduce(&set, Method::Exact).unwrap_err(),
        ReduceError::MissingVariometer { index: 0 }
    );
}

/// One wrong variometer value shifts both its reading's S and its F; the fit then spreads the
/// misfit over the set, and its largest residual may sit on a good reading (an E value 30 nT
/// off at D4 was blamed on D3, an H value 100 nT off at D2 on D1). Either method must name
/// the reading whose value is wrong.
#[test]
fn a_wrong_variometer_value_is_blamed_on_its_own_reading() {
    let b = station_baseline_hez();
    let mut refused = 0;
    for seed in 0..3 {
        let errors = random_errors(&mut SplitMix64::new(seed), 10.0 * ARCMIN);
        for readings_per_position in [1, 2] {
            let good = synthetic_set_with_variometer(
                &b,
                variometer,
                &errors,
                0.0,
                30.0,
                readings_per_position,
            );
            for bad in 0..good.readings.len() {
                for (component, shift_nt) in [(1, 30.0), (0, 100.0), (2, -10.0)] {
                    for method in [Method::Exact, Method::FirstOrder] {
                        let mut set = good.clone();
                        set.readings[bad]
                            .variometer
                            .as_mut()
                            .expect("a variometer value")[component] += shift_nt;
                        let err = match reduce(&set, method) {
                            // Within the limits: nothing to blame.
                            Ok(_) => continue,
                            Err(err) => err,
                        };
                        let blamed = match err {
                            ReduceError::ReadingDoesNotFit { index, .. }
                            | ReduceError::ScalarDoesNotFit { index, .. } => index,
                            ref other => panic!("{method:?}: not a misfit: {other}"),
                        };
                        assert_eq!(
                            blamed, bad,
                            "seed {seed}, {method:?}, component {component} of reading {bad} \
                             off by {shift_nt} nT: {err}"
                        );
                        refused += 1;
                    }
                }
            }
        }
    }
    assert!(refused > 100, "only {refused} sets refused");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, .. ProptestConfig::default() })]

    /// Any stop errors, tilts and collimations within ±60′: the exact reduction is exact.
    #[test]
    fn exact_is_exact_within_sixty_arcminutes(seed in any::<u64>(), bound_arcmin in 1.0f64..60.0) {
        let truth = table3_field();
        let errors = random_errors(&mut SplitMix64::new(seed), bound_arcmin * ARCMIN);
        let set = synthetic_set(&truth, &errors);
        let r = reduce(&set, Method::Exact).unwrap();
        prop_assert!(arcsec(wrap_pi(r.field.declination - truth.declination)).abs() < 1e-3);
        prop_assert!(arcsec(r.field.inclination - truth.inclination).abs() < 1e-3);
        prop_assert!((r.field.intensity - truth.intensity).abs() < 1e-4);
    }

    /// The same with a variometer and a field changing during the set.
    #[test]
    fn exact_baselines_are_exact_within_sixty_arcminutes(seed in any::<u64>(), bound_arcmin in 1.0f64..60.0) {
        let b = station_baseline_hez();
        let errors = random_errors(&mut SplitMix64::new(seed), bound_arcmin * ARCMIN);
        let set = synthetic_set_with_variometer(&b, variometer, &errors, 0.0, 40.0, 1);
        let r = reduce(&set, Method::Exact).unwrap();
        let got = r.baseline.unwrap().params();
        let want = b.params();
        prop_assert!((got[0] - want[0]).abs() < 1e-4);
        prop_assert!(arcsec(got[1] - want[1]).abs() < 1e-3);
        prop_assert!((got[2] - want[2]).abs() < 1e-4);
    }
}
