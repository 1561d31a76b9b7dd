//! Raw readings stored by the pipeline rebuild the same set: reprocessing adds a result equal
//! to the stored one, beside it.

use crate::stored::{fresh_store, plan, store_completed};
use crate::synthetic;
use diflux_config::Config;
use diflux_model::angles::{ARCSEC, DEG};
use diflux_model::time::timestamp;
use diflux_model::{Limits, Orientation};
use diflux_pipeline::quality::QualityLimits;
use diflux_pipeline::reprocess::reprocess;
use diflux_pipeline::{self as pipeline, ReduceSettings};
use diflux_store::{self as store, Store};

/// Stores `completed` as an observation started at `started` whose results came from an
/// older reduction; returns its id.
async fn store_as_older(
    store: &Store,
    config: &Config,
    mut completed: store::CompletedObservation,
    started: f64,
) -> store::ObservationId {
    for s in &mut completed.sets {
        for r in &mut s.results {
            r.algorithm_version = "diflux-model 0.0.0".into();
        }
    }
    store_completed(store, config, &completed, started).await
}

/// How the synthetic station's sets are reduced, assuming `fluxgate_scale` where a set has no
/// scale readings.
fn settings(config: &Config, fluxgate_scale: f64) -> ReduceSettings {
    ReduceSettings {
        orientation: Orientation::Hez,
        delta_f_nt: config.pier.delta_f_nt,
        limits: Limits::default(),
        quality: QualityLimits::default(),
        fluxgate_scale,
    }
}

/// Reduces `observation` with `settings` and stores it as an older reduction's, started two
/// minutes before the synthetic reference time; its id and the reduced sets.
async fn reduce_and_store_as_older(
    store: &Store,
    config: &Config,
    observation: &diflux_sequencer::Observation,
    settings: &ReduceSettings,
) -> (store::ObservationId, Vec<pipeline::ReducedSet>) {
    let variometer = |t| Some(synthetic::variometer(t));
    let sets = pipeline::reduce_observation(observation, settings, &variometer, &[]);
    let t0 = synthetic::T0;
    let completed = pipeline::completed_observation(
        observation,
        &sets,
        plan(),
        settings,
        timestamp(t0 + 400.0),
        400.0,
    );
    let id = store_as_older(store, config, completed, t0 - 120.0).await;
    (id, sets)
}

/// The day around the synthetic reference time.
fn around_t0() -> (jiff::Timestamp, jiff::Timestamp) {
    (
        timestamp(synthetic::T0 - 86_400.0),
        timestamp(synthetic::T0 + 86_400.0),
    )
}

/// The exact results of the first stored set of observation `id`, oldest first.
async fn exact_results(store: &Store, id: store::ObservationId) -> Vec<store::SetResult> {
    store.sets(id).await.unwrap()[0]
        .results
        .iter()
        .map(|r| r.result.clone())
        .filter(|r| r.method == "exact")
        .collect()
}

#[tokio::test]
async fn reprocessing_rebuilds_the_stored_set_exactly() {
    let config = Config::simulated();
    let observation = synthetic::observation(&config);
    let (dir, store) = fresh_store("reprocess").await;
    let (id, sets) =
        reduce_and_store_as_older(&store, &config, &observation, &settings(&config, 1.0)).await;
    let first = sets[0].exact.as_ref().expect("reduces").clone();
    let got = first.baseline.unwrap().params();
    assert!(
        (got[0] - 27_100.0).abs() < 1e-3 && ((got[1] + 4.9 * DEG) / ARCSEC).abs() < 1e-2,
        "{got:?}"
    );

    let (from, to) = around_t0();
    let summary = reprocess(&store, from, to, &config).await.unwrap();
    assert_eq!(
        (summary.sets, summary.added, summary.current),
        (1, 1, 0),
        "{summary:?}"
    );
    let again = reprocess(&store, from, to, &config).await.unwrap();
    assert_eq!((again.added, again.current), (0, 1));

    let stored = store.sets(id).await.unwrap();
    let exact = exact_results(&store, id).await;
    assert_eq!(exact.len(), 2, "old and new side by side");
    let (old, new) = (&exact[0], &exact[1]);
    assert_eq!(new.algorithm_version, pipeline::ALGORITHM_VERSION);
    // The stored scalar baseline is F at the DI pier minus the scalar reading: the pier
    // difference (to the field's variation over the set).
    let f0 = old.baseline_f_nt.expect("scalar baseline stored");
    assert!((f0 - config.pier.delta_f_nt).abs() < 0.05, "{f0}");
    let f1 = new
        .baseline_f_nt
        .expect("reprocessing keeps the scalar baseline");
    assert!((f1 - f0).abs() < 1e-3, "{f1} vs {f0}");
    assert!(
        ((old.d_rad - new.d_rad) / ARCSEC).abs() < 1e-3,
        "{} vs {}",
        old.d_rad,
        new.d_rad
    );
    assert!(((old.i_rad - new.i_rad) / ARCSEC).abs() < 1e-3);
    // Judged again by the same checks: a clean set stays clean.
    assert_eq!(new.flags, old.flags);
    // The scale readings are stored as such and measure the probe again.
    assert_eq!(
        stored[0]
            .readings
            .iter()
            .filter(|r| r.kind == store::ReadingKind::Scale)
            .count(),
        2
    );
    for r in [old, new] {
        let k = r.fluxgate_scale.expect("scale stored");
        assert!((k - synthetic::FLUXGATE_SCALE).abs() < 1e-6, "{k}");
        assert!(r.sigma_fluxgate_scale.is_some());
    }
    match (old.baselines, new.baselines) {
        (
            store::Baselines::Hez {
                h_nt: a, z_nt: c, ..
            },
            store::Baselines::Hez {
                h_nt: x, z_nt: z, ..
            },
        ) => {
            assert!((a - x).abs() < 1e-3 && (c - z).abs() < 1e-3);
        }
        other => panic!("{other:?}"),
    }
    store.close().await;
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_set_without_scale_readings_is_reprocessed_with_the_scale_value_it_was_reduced_with() {
    // Reduced with the scale value recent sets had measured (plan.scale_interval_days), not
    // the configured 1: reprocessing must not fall back to the configuration's value.
    let config = Config::simulated();
    let mut observation = synthetic::observation(&config);
    for set in &mut observation.sets {
        set.readings.retain(|r| !r.scale);
    }
    let (dir, store) = fresh_store("reprocess-known-scale").await;
    let known = settings(&config, synthetic::FLUXGATE_SCALE);
    let (id, _) = reduce_and_store_as_older(&store, &config, &observation, &known).await;
    let (from, to) = around_t0();
    let summary = reprocess(&store, from, to, &config).await.unwrap();
    assert_eq!((summary.sets, summary.added), (1, 1), "{summary:?}");
    let exact = exact_results(&store, id).await;
    let (old, new) = (&exact[0], &exact[1]);
    for r in [old, new] {
        assert_eq!(r.fluxgate_scale, Some(synthetic::FLUXGATE_SCALE));
        assert_eq!(r.sigma_fluxgate_scale, None, "assumed, not measured");
    }
    assert!(((old.d_rad - new.d_rad) / ARCSEC).abs() < 1e-6);
    assert!(((old.i_rad - new.i_rad) / ARCSEC).abs() < 1e-6);
    store.close().await;
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn reprocessing_judges_a_set_against_the_nights_before_it() {
    let config = Config::simulated();
    let observation = synthetic::observation(&config);
    let settings = diflux_pipeline::reduce_settings(&config);
    let sets = pipeline::reduce_observation(
        &observation,
        &settings,
        &|t| Some(synthetic::variometer(t)),
        &[],
    );
    let t0 = synthetic::T0;
    let (dir, store) = fresh_store("rejudge").await;
    // The three nights before (the check needs three): the same set, its stored N0 8 nT
    // higher (over the 5 nT jump limit). Tonight: stored by an older reduction, no flags.
    let mut ids = Vec::new();
    let nights = [
        (t0 - 3.0 * 86_400.0, 8.0),
        (t0 - 2.0 * 86_400.0, 8.0),
        (t0 - 86_400.0, 8.0),
        (t0 - 120.0, 0.0),
    ];
    for (started, dn0) in nights {
        let mut completed = pipeline::completed_observation(
            &observation,
            &sets,
            plan(),
            &settings,
            timestamp(started + 500.0),
            400.0,
        );
        for s in &mut completed.sets {
            for r in &mut s.results {
                if let store::Baselines::Hez { h_nt, .. } = &mut r.baselines {
                    *h_nt += dn0;
                }
            }
        }
        let id = store_as_older(&store, &config, completed, started).await;
        ids.push(id);
    }
    let summary = reprocess(
        &store,
        timestamp(t0 - 3600.0),
        timestamp(t0 + 3600.0),
        &config,
    )
    .await
    .unwrap();
    assert_eq!(summary.added, 1, "{summary:?}");
    let tonight = store.sets(ids[3]).await.unwrap();
    let new = tonight[0]
        .results
        .iter()
        .map(|r| &r.result)
        .rfind(|r| r.method == "exact" && r.algorithm_version == pipeline::ALGORITHM_VERSION)
        .expect("a new result");
    let codes: Vec<&str> = new.flags.iter().map(|f| f.code.as_str()).collect();
    assert_eq!(codes, ["baseline_jump"], "{:?}", new.flags);
    store.close().await;
    let _ = std::fs::remove_dir_all(&dir);
}
