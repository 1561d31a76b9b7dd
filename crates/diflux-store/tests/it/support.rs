//! A realistic observation to store in tests, and the database set-up the tests share.
// The store benchmark and the crash tests include this file too and use only part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use diflux_store::*;
use jiff::{SignedDuration, Timestamp};
use sqlx::sqlite::SqlitePool;

pub fn ts(s: &str) -> Timestamp {
    s.parse().unwrap()
}

/// A new temporary directory and the path of a database in it that does not exist yet.
pub fn temp_db() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.sqlite");
    (dir, path)
}

/// A connection pool of its own on the database at `path`, bypassing the store.
pub async fn raw_pool(path: &Path) -> SqlitePool {
    SqlitePool::connect(&format!("sqlite://{}", path.display()))
        .await
        .unwrap()
}

/// Creates the database at `path` and records migration 99 in it, as a newer difluxd would.
pub async fn create_with_future_migration(path: &Path) {
    Store::open(path).await.unwrap().close().await;
    let pool = raw_pool(path).await;
    sqlx::query(
        "INSERT INTO _sqlx_migrations (version, description, success, checksum, execution_time) \
         VALUES (99, 'future', 1, x'00', 0)",
    )
    .execute(&pool)
    .await
    .unwrap();
    pool.close().await;
}

/// Begins an observation scheduled and started at `at`.
pub async fn begin(store: &Store, at: &str) -> ObservationId {
    store
        .begin_observation(&new_observation(at, at))
        .await
        .unwrap()
}

/// Begins an observation at `at` and completes it with `sets` HEZ sets.
pub async fn store_complete(store: &Store, at: &str, sets: u32) -> ObservationId {
    let id = begin(store, at).await;
    store
        .finish_observation(id, &completed(sets, ts(at), VarOrientation::Hez))
        .await
        .unwrap();
    id
}

pub fn new_observation(scheduled: &str, started: &str) -> NewObservation {
    NewObservation {
        scheduled_at: Some(ts(scheduled)),
        trigger: Trigger::Schedule,
        attempt: 1,
        started_at: ts(started),
        station: "SIM".into(),
        config_text: "[station]\nname = \"Simulated Observatory\"\n".into(),
        software_version: "0.1.0".into(),
    }
}

const POSITIONS: [(&str, ReadingKind, f64, f64); 10] = [
    ("MarkUp", ReadingKind::Mark, 2.85, 0.0),
    ("MarkDown", ReadingKind::Mark, 6.0, std::f64::consts::PI),
    ("D1", ReadingKind::Declination, 1.48, 0.0),
    ("D2", ReadingKind::Declination, 4.62, 0.0),
    ("D3", ReadingKind::Declination, 4.62, std::f64::consts::PI),
    ("D4", ReadingKind::Declination, 1.48, std::f64::consts::PI),
    ("I1", ReadingKind::Inclination, -0.09, 0.608),
    ("I2", ReadingKind::Inclination, -0.09, 3.75),
    ("I3", ReadingKind::Inclination, 3.05, -0.608),
    ("I4", ReadingKind::Inclination, 3.05, 2.53),
];

pub fn reading(k: usize, t0: Timestamp, orientation: VarOrientation) -> Reading {
    let (position, kind, phi, beta) = POSITIONS[k % POSITIONS.len()];
    let start = t0 + SignedDuration::from_secs(20 * k as i64);
    let is_mark = kind == ReadingKind::Mark;
    Reading {
        position: position.into(),
        kind,
        started_at: start,
        ended_at: start + SignedDuration::from_millis(1500),
        phi_rad: phi + 1e-4 * k as f64,
        beta_rad: beta - 2e-5 * k as f64,
        fluxgate: (!is_mark).then_some(FluxgateStats {
            mean_nt: 57.796 - 13.1 * k as f64,
            std_nt: 0.042,
            n: 20,
        }),
        dip_along_rad: (!is_mark).then_some(1.9e-3),
        dip_across_rad: (!is_mark).then_some(-2.5e-3),
        inclinometer_reads: (!is_mark).then_some(4),
        tilt_rad: (!is_mark).then_some((1.84e-3, 2.58e-3)),
        variometer: (!is_mark).then_some(VariometerSample {
            orientation,
            h_x_nt: 30325.26 + 0.1 * k as f64,
            e_y_nt: -12.5,
            z_nt: 43655.36,
        }),
        scalar_f_nt: (!is_mark).then_some(53154.6 + 0.01 * k as f64),
        repointed: k == 5,
        detail: is_mark.then(|| "{\"scan\":[0.1,0.5,0.9,0.5,0.1]}".to_string()),
    }
}

pub fn result(
    method: &str,
    version: &str,
    at: Timestamp,
    orientation: VarOrientation,
) -> SetResult {
    SetResult {
        method: method.into(),
        algorithm_version: version.into(),
        computed_at: at,
        reference_time: at - SignedDuration::from_mins(2),
        d_rad: -0.0936863,
        i_rad: 0.9636741,
        f_nt: 53154.6,
        h_nt: 30325.26,
        z_nt: 43655.36,
        baselines: match orientation {
            VarOrientation::Hez => Baselines::Hez {
                h_nt: 12.5,
                d_rad: -0.0012,
                z_nt: -3.25,
            },
            VarOrientation::Xyz => Baselines::Xyz {
                x_nt: 10.0,
                y_nt: -4.5,
                z_nt: -3.25,
            },
        },
        baseline_f_nt: Some(-1.2),
        s0_nt: Some(3.1),
        delta_h_nt: Some(-8.2),
        epsilon_z_nt: Some(5.5),
        s0_d_nt: Some(3.0),
        s0_i_nt: Some(3.2),
        epsilon_z_d_nt: Some(5.4),
        epsilon_z_i_nt: Some(5.6),
        residual_rms_nt: Some(0.21),
        tilt_rad: Some((1.84e-3, 2.58e-3)),
        sigma_d_rad: Some(1.2e-6),
        sigma_i_rad: Some(0.9e-6),
        sigma_s0_nt: Some(0.1),
        sigma_delta_h_nt: Some(0.2),
        sigma_epsilon_z_nt: None,
        fluxgate_scale: Some(1.0),
        sigma_fluxgate_scale: None,
        flags: vec![QualityFlag {
            code: "s0-halves".into(),
            severity: Severity::Warning,
            message: "S0 from the D and I halves differ by 0.2 nT".into(),
            value: Some(0.2),
            limit: Some(0.5),
        }],
    }
}

/// A complete observation of `sets` sets, each with the full ten readings.
pub fn completed(
    sets: u32,
    started: Timestamp,
    orientation: VarOrientation,
) -> CompletedObservation {
    let sets: Vec<SetRecord> = (0..sets)
        .map(|i| {
            let t0 = started + SignedDuration::from_mins(5 * i as i64);
            let readings: Vec<Reading> = (0..10).map(|k| reading(k, t0, orientation)).collect();
            SetRecord {
                set_index: i,
                started_at: readings[0].started_at,
                ended_at: readings[9].ended_at,
                readings,
                results: vec![
                    result(
                        "exact",
                        "1.0.0",
                        t0 + SignedDuration::from_mins(4),
                        orientation,
                    ),
                    result(
                        "first-order",
                        "1.0.0",
                        t0 + SignedDuration::from_mins(4),
                        orientation,
                    ),
                ],
            }
        })
        .collect();
    let n = sets.len() as u32;
    CompletedObservation {
        ended_at: started + SignedDuration::from_mins(5 * i64::from(n)),
        instrument_time_s: 281.5 * f64::from(n),
        moves: 10 * n,
        plan: Plan {
            basis: PlanBasis::Configured,
            predicted_d_rad: -0.0937,
            predicted_i_rad: 0.9637,
            sets: n,
            readings_per_position: 1,
            positions: (0..n)
                .flat_map(|s| {
                    POSITIONS
                        .iter()
                        .map(move |(p, _, phi, beta)| PlannedPosition {
                            set_index: s,
                            position: (*p).into(),
                            phi_rad: *phi,
                            beta_rad: *beta,
                        })
                })
                .collect(),
        },
        sets,
    }
}
