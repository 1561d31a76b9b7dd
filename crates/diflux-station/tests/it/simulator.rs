//! Observations on the simulated instrument over the real protocol links.

use diflux_config::Config;
use diflux_formats::file_pattern::FilePattern;
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig};
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi};
use diflux_model::{Limits, Method, Orientation, reduce};
use diflux_sequencer::{InputOptions, Note, Plan, Prediction, Sequencer, reading_set};
use diflux_station::observation::{ExpectedMark, Outcome, mark_plan};
use diflux_station::{Clock, Progress, RunSettings, axis_travel, run_sequence};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_observation_on_the_simulator() {
    let bench = crate::support::start("observation", 20.0).await;
    let (sim, devices) = (&bench.sim, &bench.devices);
    let t = sim.devices();
    let truth = sim.truth();
    let clock = diflux_station::simulated::SimulatedClock(sim.clock());
    // The station's mark scans, around where the mark is.
    let station = Config::simulated();
    let mut mark = mark_plan(
        &station.mark,
        ExpectedMark {
            upright: truth.mark_azimuth() - truth.azimuth_zero(),
            inverted: None,
        },
    );
    mark.azimuth = truth.mark_azimuth();
    let mut plan = Plan::with_mark(mark);
    // The simulated controllers count from the encoders' zeros (to the last stop's scatter).
    plan.travel = axis_travel(devices).await.unwrap();
    for end in [plan.travel.phi_end, plan.travel.beta_end] {
        let end = wrap_pi(end.expect("the controllers position within one turn"));
        assert!(end.abs() < 0.5 * DEG, "{}", end / DEG);
    }
    let now = clock.now();
    let field = truth.field_at(now);
    let prediction = Prediction {
        declination: field.declination + 3.0 * ARCMIN,
        inclination: field.inclination - 2.0 * ARCMIN,
        intensity: field.intensity,
    };
    let (_tx, rx) = tokio::sync::watch::channel(false);
    let mut wide_scans = 0;
    let settings = RunSettings {
        settle_s: 1.0,
        mark_settle_s: station.mark.settle_time_s,
        fluxgate_samples: 10,
        inclinometer_interval_s: station.instrument.inclinometer_interval_s,
        residual_sign: 1.0,
    };
    let outcome = run_sequence(
        Sequencer::new(plan, prediction),
        devices,
        &clock,
        settings,
        rx,
        |p| {
            if let Progress::Sequence(n) = p {
                wide_scans += usize::from(matches!(n, Note::MarkWideScan { .. }));
                eprintln!("{n:?}");
            }
        },
    )
    .await;
    if outcome.error.is_some() {
        for p in &outcome.observation.mark_upright.points {
            eprintln!("{:.4} {:.4} {:.4}", p.0 / DEG, p.1 / DEG, p.2);
        }
    }
    assert!(outcome.error.is_none(), "{:?}", outcome.error);
    let obs = outcome.observation;
    // The inclinometer is read throughout each 1 s fluxgate reading, every 0.25 s: the first
    // as it starts, then as the interval allows until it ends.
    for r in obs.sets.iter().flat_map(|s| &s.readings) {
        let reads = r.measurement.dip_reads;
        assert!(
            (3..=5).contains(&reads),
            "{}: {reads} inclinometer readings in {:.2} s",
            r.position,
            r.measurement.duration_s
        );
    }
    // The mark is where it was expected: the fine scans find it in both faces.
    assert_eq!(wide_scans, 0);
    let fine = station.mark.fine_scan_steps as usize;
    assert_eq!(
        (
            obs.mark_upright.points.len(),
            obs.mark_inverted.points.len()
        ),
        (fine, fine)
    );
    assert!(
        (wrap_pi(obs.circle_offset - truth.azimuth_zero()) / ARCSEC).abs() < 30.0,
        "circle offset {}",
        obs.circle_offset / DEG
    );
    let variometer = std::cell::RefCell::new(Variometer::new(VariometerConfig {
        dir: t.variometer_dir.clone(),
        pattern: FilePattern::parse("{iaga}%Y%m%dvsec.sec").unwrap(),
        iaga: "SIM".into(),
        gaps: GapLimits::default(),
    }));
    let var_at = |time: f64| {
        variometer
            .borrow_mut()
            .vector_at(diflux_model::time::timestamp(time))
            .ok()
            .map(|v| v.vector)
    };
    let options = InputOptions {
        circle_offset: obs.circle_offset,
        orientation: Some(Orientation::Hez),
        delta_f_nt: truth.pier_difference_nt(),
        limits: Limits::default(),
        fluxgate_scale: 1.0,
    };
    let set = reading_set(&obs.sets[0], &options, var_at).unwrap();
    for method in [Method::Exact, Method::FirstOrder] {
        let r = reduce(&set, method).unwrap();
        let f = truth.field_at(r.reference_time);
        let d_err = wrap_pi(r.field.declination - f.declination) / ARCSEC;
        let i_err = (r.field.inclination - f.inclination) / ARCSEC;
        let b = r.baseline.unwrap().params();
        let tb = diflux_model::Baseline::from(truth.baseline_at(r.reference_time)).params();
        eprintln!(
            "{method:?}: D error {d_err:.2}″, I error {i_err:.2}″, ΔN0 {:.2} nT, ΔD0 {:.2}″, ΔZ0 {:.2} nT, rms {:?}, instrument time {:.0} s",
            b[0] - tb[0],
            (b[1] - tb[1]) / ARCSEC,
            b[2] - tb[2],
            r.residual_rms_nt,
            outcome.instrument_time_s
        );
        assert!(d_err.abs() < 3.0 && i_err.abs() < 3.0);
    }
}

/// The scale readings, and the result's scale value with its uncertainty, of each set of the
/// one observation stored in `store`'s observation `id`.
async fn scale_of(
    store: &diflux_store::Store,
    id: diflux_store::ObservationId,
) -> Vec<(usize, Option<f64>, Option<f64>)> {
    let sets = store.sets(id).await.unwrap();
    sets.iter()
        .map(|set| {
            let readings = set
                .readings
                .iter()
                .filter(|r| r.kind == diflux_store::ReadingKind::Scale)
                .count();
            let exact = set
                .results
                .iter()
                .rev()
                .find(|r| r.result.method == "exact")
                .expect("an exact result");
            (
                readings,
                exact.result.fluxgate_scale,
                exact.result.sigma_fluxgate_scale,
            )
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_measured_scale_value_stands_for_the_configured_days() {
    // The first observation has no measured scale value to go by and takes its scale
    // readings; the next one, within plan.scale_interval_days, takes none and is reduced with
    // the value the first measured.
    let bench = crate::support::start("scale-interval", 20.0).await;
    let mut config = crate::support::config_for(&bench);
    config.plan.sets_per_observation = 1;
    config.plan.scale_interval_days = 7.0;
    let id_of = |outcome: &Outcome| match outcome {
        Outcome::Complete { id, .. } => *id,
        other => panic!("not complete: {other:?}"),
    };
    let (first, store) = crate::support::attempt(&bench, &config, "scale.sqlite").await;
    let measured = scale_of(&store, id_of(&first)).await;
    let [(2, Some(k), Some(sigma))] = measured[..] else {
        panic!("first observation: {measured:?}");
    };
    assert!(
        (k - bench.config.fluxgate.scale).abs() < 5e-4,
        "{k} ± {sigma}"
    );
    store.close().await;

    let (second, store) = crate::support::attempt(&bench, &config, "scale.sqlite").await;
    let known = scale_of(&store, id_of(&second)).await;
    assert_eq!(known, [(0, Some(k), None)], "second observation");
    store.close().await;
}
