//! Raw readings stored by the pipeline rebuild the same set: reprocessing adds a result equal
//! to the stored one, beside it.

use diflux_config::Config;
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_tau};
use diflux_model::instrument::inclinometer_dips;
use diflux_model::paper::{SplitMix64, random_errors};
use diflux_model::synthetic::synthetic_set_with_variometer;
use diflux_model::{Baseline, Limits, Orientation};
use diflux_sequencer::{MarkScan, Measurement, Observation, PositionReading, SetRecord};
use diflux_station::pipeline::{self, ReduceSettings};
use diflux_station::quality::QualityLimits;
use diflux_station::reprocess::reprocess;
use diflux_store::{self as store, Store};

#[tokio::test]
async fn reprocessing_rebuilds_the_stored_set_exactly() {
    let config = Config::simulated();
    let mark_azimuth = config.mark.azimuth_deg * DEG;
    let offset = 123.4567 * DEG; // true azimuth = raw circle + offset
    let baseline = Baseline::Hez {
        n0: 27_100.0,
        d0: -4.9 * DEG,
        z0: 41_800.0,
    };
    let t0 = 1_796_000_000.0;
    let variometer = |t: f64| [3.0 * ((t - t0) / 300.0).sin(), 1.5, -2.0 + 0.001 * (t - t0)];
    let mut errors = random_errors(&mut SplitMix64::new(9), 10.0 * ARCMIN);
    let tilt = (25.0 * ARCSEC, -40.0 * ARCSEC);
    errors.tilt = [tilt; 8];
    let set = synthetic_set_with_variometer(&baseline, variometer, &errors, t0, 40.0, 1);
    let readings = set
        .readings
        .iter()
        .map(|r| {
            let (along, across) = inclinometer_dips(r.pose.phi, tilt.0, tilt.1);
            PositionReading {
                position: r.position.unwrap(),
                moves: 1,
                scale: false,
                measurement: Measurement {
                    time: r.time,
                    duration_s: 1.0,
                    phi: wrap_tau(r.pose.phi - offset),
                    beta: r.pose.beta,
                    s_nt: r.s_nt,
                    s_std_nt: 0.1,
                    samples: 10,
                    saturated: false,
                    dip_along: along + 5.0 * ARCSEC,
                    dip_across: across - 3.0 * ARCSEC,
                    scalar_nt: r.scalar_nt.map(|f| f - config.pier.delta_f_nt),
                },
            }
        })
        .collect();
    let up = wrap_tau(mark_azimuth - offset);
    let observation = Observation {
        mark_upright: MarkScan {
            times: (t0 - 100.0, t0 - 90.0),
            points: vec![(up, 0.0, 0.9)],
            peak_circle: up,
        },
        mark_inverted: MarkScan {
            times: (t0 - 80.0, t0 - 70.0),
            points: vec![(
                wrap_tau(up + std::f64::consts::PI),
                std::f64::consts::PI,
                0.9,
            )],
            peak_circle: wrap_tau(up + std::f64::consts::PI),
        },
        circle_offset: offset,
        sets: vec![SetRecord { readings }],
        moves: 8,
        rejected_readings: 0,
    };
    let settings = ReduceSettings {
        orientation: Orientation::Hez,
        delta_f_nt: config.pier.delta_f_nt,
        limits: Limits::default(),
        quality: QualityLimits::default(),
        fluxgate_scale: 1.0,
    };
    let sets = pipeline::reduce_observation(&observation, &settings, &|t| Some(variometer(t)), &[]);
    let first = sets[0].exact.as_ref().expect("reduces").clone();
    let got = first.baseline.unwrap().params();
    assert!(
        (got[0] - 27_100.0).abs() < 1e-3 && ((got[1] + 4.9 * DEG) / ARCSEC).abs() < 1e-2,
        "{got:?}"
    );

    let plan = store::Plan {
        basis: store::PlanBasis::Configured,
        predicted_d_rad: 0.0,
        predicted_i_rad: 1.0,
        sets: 1,
        readings_per_position: 1,
        positions: vec![],
    };
    let mut completed = pipeline::completed_observation(
        &observation,
        &sets,
        plan,
        &settings,
        pipeline::timestamp(t0 + 400.0),
        400.0,
    );
    // Pretend the stored results came from an older reduction.
    for s in &mut completed.sets {
        for r in &mut s.results {
            r.algorithm_version = "diflux-model 0.0.0".into();
        }
    }
    let dir = std::env::temp_dir().join(format!("difluxd-reprocess-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("test.sqlite");
    let _ = std::fs::remove_file(&db);
    let store = Store::open(&db).await.unwrap();
    let id = store
        .begin_observation(&store::NewObservation {
            scheduled_at: None,
            trigger: store::Trigger::Manual,
            attempt: 1,
            started_at: pipeline::timestamp(t0 - 120.0),
            station: "SIM".into(),
            config_text: config.source_text().into(),
            software_version: "test".into(),
        })
        .await
        .unwrap();
    store.finish_observation(id, &completed).await.unwrap();

    let from = pipeline::timestamp(t0 - 86_400.0);
    let to = pipeline::timestamp(t0 + 86_400.0);
    let summary = reprocess(&store, from, to, &config).await.unwrap();
    assert_eq!(
        (summary.sets, summary.added, summary.current),
        (1, 1, 0),
        "{summary:?}"
    );
    let again = reprocess(&store, from, to, &config).await.unwrap();
    assert_eq!((again.added, again.current), (0, 1));

    let stored = store.sets(id).await.unwrap();
    let exact: Vec<&store::SetResult> = stored[0]
        .results
        .iter()
        .map(|r| &r.result)
        .filter(|r| r.method == "exact")
        .collect();
    assert_eq!(exact.len(), 2, "old and new side by side");
    let (old, new) = (exact[0], exact[1]);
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
