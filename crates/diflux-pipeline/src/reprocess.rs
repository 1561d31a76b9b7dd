//! Re-reducing stored observations from their raw readings, with the reduction of this
//! version: results are added beside the old ones, never replacing them.

use crate::quality::{self, QualityLimits};
use crate::{ALGORITHM_VERSION, recent_sets, result_row, scalar_baseline};
use diflux_config::Config;
use diflux_model::angles::{DEG, circular_mean, wrap_pi, wrap_tau};
use diflux_model::time::unix_seconds;
use diflux_model::{
    Kind, Limits, Method, Orientation, Pose, Position, Reading, ReadingSet, reduce,
};
use diflux_store::{self as store, Store, StoreError, StoredSet};
use jiff::Timestamp;
use std::f64::consts::PI;

/// Raw circle + offset = true azimuth, from an observation's stored mark readings.
pub fn circle_offset(mark_set: &StoredSet, mark_azimuth: f64) -> Option<f64> {
    let up = mark_set
        .readings
        .iter()
        .find(|r| r.position == "MarkUp")?
        .phi_rad;
    let down = mark_set
        .readings
        .iter()
        .find(|r| r.position == "MarkDown")?
        .phi_rad;
    Some(wrap_pi(mark_azimuth - circular_mean([up, down - PI])))
}

/// The reduction's set rebuilt from a stored set: angles, fluxgate, tilt, variometer and
/// scalar values exactly as recorded, the pier difference of the configuration it ran with.
pub fn reading_set(
    set: &StoredSet,
    offset: f64,
    delta_f_nt: f64,
    fluxgate_scale: f64,
) -> Result<ReadingSet, String> {
    let mut readings = Vec::new();
    let mut scale_readings = Vec::new();
    let mut orientation = None;
    for r in &set.readings {
        let is_scale = r.kind == store::ReadingKind::Scale;
        if !matches!(
            r.kind,
            store::ReadingKind::Declination
                | store::ReadingKind::Inclination
                | store::ReadingKind::Scale
        ) {
            continue;
        }
        let position = Position::parse(&r.position)
            .ok_or_else(|| format!("reading {}: unknown position", r.position))?;
        let kind: Kind = position.kind();
        let f = r
            .fluxgate
            .ok_or_else(|| format!("{}: no fluxgate value", r.position))?;
        let (a, b) = r
            .tilt_rad
            .ok_or_else(|| format!("{}: no tilt", r.position))?;
        let var = r.variometer.map(|v| {
            orientation = Some(match v.orientation {
                store::VarOrientation::Hez => Orientation::Hez,
                store::VarOrientation::Xyz => Orientation::Xyz,
            });
            [v.h_x_nt, v.e_y_nt, v.z_nt]
        });
        let target = if is_scale {
            &mut scale_readings
        } else {
            &mut readings
        };
        target.push(Reading {
            kind,
            position: Some(position),
            time: 0.5 * (unix_seconds(r.started_at) + unix_seconds(r.ended_at)),
            pose: Pose {
                phi: wrap_tau(r.phi_rad + offset),
                beta: r.beta_rad,
                tilt_a: a,
                tilt_b: b,
            },
            s_nt: f.mean_nt,
            scalar_nt: r.scalar_f_nt.map(|x| x + delta_f_nt),
            variometer: var,
        });
    }
    Ok(ReadingSet {
        readings,
        scale_readings,
        fluxgate_scale,
        orientation,
        limits: Limits::default(),
    })
}

/// What a reprocessing pass did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Sets looked at.
    pub sets: usize,
    /// New results written.
    pub added: usize,
    /// Sets that already had a result of this version.
    pub current: usize,
    /// Sets that could not be re-reduced, with why.
    pub refused: Vec<(i64, String)>,
}

/// Re-reduces every complete observation that started in `[from, to)`.
pub async fn reprocess(
    store: &Store,
    from: Timestamp,
    to: Timestamp,
    fallback: &Config,
) -> Result<Summary, StoreError> {
    let mut summary = Summary::default();
    for obs in store.observations_between(from, to).await? {
        if obs.status != store::Status::Complete {
            continue;
        }
        let Some(record) = store.observation(obs.id).await? else {
            continue;
        };
        // Each observation is re-reduced with the station constants it ran with.
        let config = Config::from_toml(&record.config_text).unwrap_or_else(|_| fallback.clone());
        let Some(offset) = record
            .sets
            .first()
            .and_then(|s| circle_offset(s, config.mark.azimuth_deg * DEG))
        else {
            summary.refused.push((obs.id, "no mark readings".into()));
            continue;
        };
        for set in &record.sets {
            summary.sets += 1;
            if set.results.iter().any(|r| {
                r.result.method == "exact" && r.result.algorithm_version == ALGORITHM_VERSION
            }) {
                summary.current += 1;
                continue;
            }
            // A set that measured no scale value keeps the one it was reduced with: the
            // configured one, or the recent sets' measured one (`plan.scale_interval_days`).
            let assumed_scale = set
                .results
                .iter()
                .find(|r| r.result.sigma_fluxgate_scale.is_none())
                .and_then(|r| r.result.fluxgate_scale)
                .unwrap_or(config.instrument.fluxgate_scale);
            let result = reading_set(set, offset, config.pier.delta_f_nt, assumed_scale)
                .and_then(|input| reduce(&input, Method::Exact).map_err(|e| e.to_string()));
            match result {
                Ok(r) => {
                    let tilt = set.readings.iter().find_map(|x| x.tilt_rad);
                    // Judged as the observation was: its own limits, the nights before it.
                    let recent = recent_sets(store, obs.started_at).await?;
                    let flags = quality::check(&r, &recent, &QualityLimits::from(&config.quality));
                    let mut row = result_row(&r, &flags, tilt, Timestamp::now());
                    // The scalar baseline as the observation stored it.
                    row.baseline_f_nt = scalar_baseline(
                        &r,
                        set.readings.iter().filter_map(|x| {
                            let t = 0.5 * (unix_seconds(x.started_at) + unix_seconds(x.ended_at));
                            Some((t, x.scalar_f_nt?))
                        }),
                    );
                    store.add_result(set.id, &row).await?;
                    summary.added += 1;
                }
                Err(e) => summary.refused.push((set.id, e)),
            }
        }
    }
    Ok(summary)
}
