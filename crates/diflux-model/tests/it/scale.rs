//! The fluxgate scale value: estimated from deliberate-offset readings by both methods, and
//! what it does to D and I when it is not.

use diflux_model::angles::{ARCMIN, ARCSEC, DEG};
use diflux_model::paper::{SplitMix64, random_errors};
use diflux_model::synthetic::{synthetic_set_with_variometer, with_scale};
use diflux_model::{Baseline, Field, Method, Position, ReduceError, reduce};

fn baseline() -> Baseline {
    Baseline::Hez {
        n0: 27_100.0,
        d0: -5.0 * DEG,
        z0: 41_900.0,
    }
}

fn variometer(t: f64) -> [f64; 3] {
    [
        130.0 + 3.0 * (t / 250.0).sin(),
        -20.0 + 2.0 * (t / 180.0).cos(),
        40.0 - 0.01 * t,
    ]
}

/// A set with the near-zero method's stop errors (±10′), a probe of scale `scale`, and scale
/// readings at D1 + 30′ and I1 + 30′.
fn scaled_set(scale: f64, with_readings: bool) -> (diflux_model::ReadingSet, Baseline) {
    let b = baseline();
    let errors = random_errors(&mut SplitMix64::new(11), 10.0 * ARCMIN);
    let set = synthetic_set_with_variometer(&b, variometer, &errors, 0.0, 40.0, 1);
    let offsets: &[(Position, f64)] = if with_readings {
        &[(Position::D1, 30.0 * ARCMIN), (Position::I1, 30.0 * ARCMIN)]
    } else {
        &[]
    };
    let set = with_scale(set, scale, offsets, 8.0, &errors, &b, variometer);
    (set, b)
}

/// Errors of D and I (arcsec) the fitted baselines give in the field at the reference time.
fn errors_arcsec(r: &diflux_model::Reduction, b: &Baseline) -> (f64, f64) {
    let v = variometer(r.reference_time);
    let truth = Field::from_vector(&b.field_vector(v));
    let got = Field::from_vector(&r.baseline.unwrap().field_vector(v));
    (
        (got.declination - truth.declination) / ARCSEC,
        (got.inclination - truth.inclination) / ARCSEC,
    )
}

#[test]
fn exact_fit_recovers_the_scale_value_and_the_field() {
    let (set, b) = scaled_set(1.002, true);
    let r = reduce(&set, Method::Exact).unwrap();
    assert_eq!(r.fluxgate_scale.readings, 2);
    assert!(
        (r.fluxgate_scale.value - 1.002).abs() < 1e-9,
        "{:?}",
        r.fluxgate_scale
    );
    let (d, i) = errors_arcsec(&r, &b);
    assert!(d.abs() < 1e-4 && i.abs() < 1e-4, "D {d}″, I {i}″");
}

#[test]
fn first_order_estimates_the_scale_linearly() {
    let (set, b) = scaled_set(1.002, true);
    let r = reduce(&set, Method::FirstOrder).unwrap();
    assert!(
        (r.fluxgate_scale.value - 1.002).abs() < 2e-4,
        "{:?}",
        r.fluxgate_scale
    );
    // The scale readings change nothing else of the first-order answer but the scale.
    let (unscaled, _) = scaled_set(1.0, false);
    let plain = reduce(&unscaled, Method::FirstOrder).unwrap();
    let (d, i) = errors_arcsec(&r, &b);
    let (d0, i0) = errors_arcsec(&plain, &b);
    assert!(
        (d - d0).abs() < 0.05 && (i - i0).abs() < 0.05,
        "{d} {i} vs {d0} {i0}"
    );
}

#[test]
fn an_unmeasured_scale_error_biases_the_near_zero_readings() {
    // Without scale readings a 0.2 % scale error on residuals of tens of nT moves D and I by
    // tenths of an arcsecond; with the assumed scale set right it is gone.
    let (mut set, b) = scaled_set(1.002, false);
    let r = reduce(&set, Method::Exact).unwrap();
    assert_eq!(r.fluxgate_scale.readings, 0);
    assert_eq!(r.fluxgate_scale.value, 1.0);
    let (d, i) = errors_arcsec(&r, &b);
    assert!(d.abs().max(i.abs()) > 0.05, "D {d}″, I {i}″");
    set.fluxgate_scale = 1.002;
    let r = reduce(&set, Method::Exact).unwrap();
    let (d, i) = errors_arcsec(&r, &b);
    assert!(d.abs() < 1e-4 && i.abs() < 1e-4, "D {d}″, I {i}″");
}

#[test]
fn the_scale_has_an_uncertainty_from_noisy_readings() {
    let (mut set, _) = scaled_set(1.002, true);
    let mut rng = SplitMix64::new(3);
    for r in set.readings.iter_mut().chain(set.scale_readings.iter_mut()) {
        r.s_nt += 0.05 * (2.0 * rng.next_f64() - 1.0);
    }
    let r = reduce(&set, Method::Exact).unwrap();
    let sigma = r.uncertainty.unwrap().fluxgate_scale;
    assert!(sigma > 0.0 && sigma < 1e-3, "σ {sigma}");
    assert!((r.fluxgate_scale.value - 1.002).abs() < 5.0 * sigma.max(1e-5));
}

#[test]
fn bad_scale_readings_are_named() {
    let (good, _) = scaled_set(1.002, true);

    let mut set = good.clone();
    set.scale_readings[1].s_nt = f64::NAN;
    let err = reduce(&set, Method::Exact).unwrap_err();
    assert!(
        matches!(err, ReduceError::BadScaleReading { index: 1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("fluxgate S"), "{err}");

    // Too close to its position's reading to measure anything.
    let mut set = good.clone();
    set.scale_readings[0].pose.phi = set.readings[0].pose.phi + 1.0 * ARCMIN;
    let err = reduce(&set, Method::Exact).unwrap_err();
    assert!(
        matches!(err, ReduceError::BadScaleReading { index: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("at least 5′"), "{err}");

    // A scale reading that disagrees with the rest.
    let mut set = good.clone();
    set.scale_readings[0].s_nt += 40.0;
    let err = reduce(&set, Method::Exact).unwrap_err();
    assert!(err.to_string().contains("does not fit"), "{err}");

    let mut set = good;
    set.fluxgate_scale = 0.0;
    assert_eq!(
        reduce(&set, Method::Exact).unwrap_err(),
        ReduceError::BadAssumedScale { value: 0.0 }
    );
}
