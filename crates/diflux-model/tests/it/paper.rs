//! The seed paper's check values and the accuracy claims of `docs/reduction.md`.

use diflux_model::angles::{ARCMIN, ARCSEC, DEG};
use diflux_model::paper::{
    SweptStops, random_sweep, sweep_two_stops, synthetic_set, table3_field, table5_errors,
};
use diflux_model::{Method, reduce};

#[test]
fn forward_model_reproduces_the_notes_check_values() {
    let set = synthetic_set(&table3_field(), &table5_errors());
    let expected = [
        57.796, -159.026, 84.885, -163.247, 19.190, -77.791, 9.107, 130.206,
    ];
    for (r, e) in set.readings.iter().zip(expected) {
        assert!(
            (r.s_nt - e).abs() < 0.0015,
            "{:?}: S = {:.4}, expected {e}",
            r.position,
            r.s_nt
        );
    }
}

#[test]
fn first_order_matches_the_notes_on_table5() {
    let truth = table3_field();
    let set = synthetic_set(&truth, &table5_errors());
    let r = reduce(&set, Method::FirstOrder).unwrap();
    let d_err = (r.field.declination - truth.declination) / ARCSEC;
    let i_err = (r.field.inclination - truth.inclination) / ARCSEC;
    // The notes' independent implementation: +0.51″ and +0.04″.
    assert!((d_err - 0.51).abs() < 0.02, "D error {d_err}″");
    assert!((i_err - 0.04).abs() < 0.02, "I error {i_err}″");
    assert!(d_err.abs() < 1.0 && i_err.abs() < 1.0);
}

#[test]
fn exact_reduction_recovers_table5_to_a_thousandth_of_an_arcsecond() {
    let truth = table3_field();
    let set = synthetic_set(&truth, &table5_errors());
    let r = reduce(&set, Method::Exact).unwrap();
    assert!(((r.field.declination - truth.declination) / ARCSEC).abs() < 1e-3);
    assert!(((r.field.inclination - truth.inclination) / ARCSEC).abs() < 1e-3);
    assert!((r.field.intensity - truth.intensity).abs() < 1e-6);
    assert!(r.residual_rms_nt.unwrap() < 1e-6);
    assert!(r.sensor_offset_nt.abs() < 1e-6);
}

#[test]
fn two_stop_sweeps_stay_within_the_paper_figures() {
    let d = sweep_two_stops(SweptStops::DeclinationPhi12, 30.0 * ARCMIN, 7).unwrap();
    let i = sweep_two_stops(SweptStops::InclinationBeta12, 30.0 * ARCMIN, 7).unwrap();
    // Seed Figs. 4 and 5: below 1″ with compensation, ~900″ without.
    assert!(d.first_order < 1.0 && i.first_order < 1.0, "{d:?} {i:?}");
    assert!(d.exact < 1e-3 && i.exact < 1e-3, "{d:?} {i:?}");
    assert!(d.uncompensated > 800.0 && i.uncompensated > 800.0);
}

#[test]
fn random_sweep_growth_matches_the_notes() {
    // The notes: first-order max D/I error 2.1″/0.9″ at ±10′, 66″/15″ at ±60′.
    let r10 = random_sweep(10.0 * ARCMIN, 200, 1).unwrap();
    assert!(
        r10.first_order.0 < 3.0 && r10.first_order.1 < 1.5,
        "{r10:?}"
    );
    let r60 = random_sweep(60.0 * ARCMIN, 200, 2).unwrap();
    assert!(
        r60.first_order.0 > 10.0 && r60.first_order.0 < 100.0,
        "{r60:?}"
    );
    assert!(r60.exact.0 < 1e-3 && r60.exact.1 < 1e-3, "{r60:?}");
    let _ = DEG;
}
