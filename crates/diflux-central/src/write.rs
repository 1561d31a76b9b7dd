//! Inserting a batch into the central store: one statement per table for the whole batch
//! (columns bound as arrays and unnested), each skipping the rows the store already holds.

use std::collections::HashSet;

use diflux_store::{Baselines, SetResult};
use sqlx::PgConnection;
use uuid::Uuid;

use crate::error::{Ctx, Result};
use crate::instant::Instant;
use crate::{CentralAttempt, CentralObservation, CentralResult, LateResult};

fn ts(t: jiff::Timestamp) -> Instant {
    Instant(t)
}

fn int(v: u32) -> i32 {
    // Counts and indices of one observation; far below i32::MAX.
    i32::try_from(v).unwrap_or(i32::MAX)
}

/// Inserts the observations the store does not hold yet; returns the ids of those it inserted
/// (the others were already there, with everything they hold).
async fn insert_observation_rows(
    tx: &mut PgConnection,
    station: &str,
    observations: &[&CentralObservation],
) -> Result<HashSet<Uuid>> {
    let n = observations.len();
    let stations = vec![station.to_string(); n];
    let uuids: Vec<Uuid> = observations.iter().map(|o| o.uuid).collect();
    let rows: Vec<Uuid> = sqlx::query_scalar(
        "INSERT INTO observations (station, uuid, scheduled_at, trigger, attempt, started_at, \
         ended_at, status, reason, instrument, config_text, software_version, instrument_time_s, \
         moves, station_row) SELECT * FROM UNNEST($1::text[], $2::uuid[], $3::timestamptz[], \
         $4::text[], $5::int[], $6::timestamptz[], $7::timestamptz[], $8::text[], $9::text[], \
         $10::text[], $11::text[], $12::text[], $13::float8[], $14::int[], $15::int8[]) \
         ON CONFLICT DO NOTHING RETURNING uuid",
    )
    .bind(&stations)
    .bind(&uuids)
    .bind(
        observations
            .iter()
            .map(|o| o.summary.scheduled_at.map(ts))
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.trigger.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| int(o.summary.attempt))
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| ts(o.summary.started_at))
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.ended_at.map(ts))
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.status.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.reason.as_deref())
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.instrument.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.config_text.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.software_version.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.instrument_time_s)
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.moves.map(int))
            .collect::<Vec<_>>(),
    )
    .bind(
        observations
            .iter()
            .map(|o| o.summary.id)
            .collect::<Vec<_>>(),
    )
    .fetch_all(&mut *tx)
    .await
    .ctx("sending observations")?;
    Ok(rows.into_iter().collect())
}

async fn insert_plans(
    tx: &mut PgConnection,
    station: &str,
    observations: &[&CentralObservation],
) -> Result<()> {
    let planned: Vec<(&CentralObservation, &diflux_store::Plan)> = observations
        .iter()
        .filter_map(|o| o.plan.as_ref().map(|p| (*o, p)))
        .collect();
    if planned.is_empty() {
        return Ok(());
    }
    sqlx::query(
        "INSERT INTO plans (station, observation_uuid, basis, predicted_d_rad, predicted_i_rad, \
         sets, readings_per_position) SELECT $1, * FROM UNNEST($2::uuid[], $3::text[], \
         $4::float8[], $5::float8[], $6::int[], $7::int[]) ON CONFLICT DO NOTHING",
    )
    .bind(station)
    .bind(planned.iter().map(|(o, _)| o.uuid).collect::<Vec<_>>())
    .bind(
        planned
            .iter()
            .map(|(_, p)| p.basis.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        planned
            .iter()
            .map(|(_, p)| p.predicted_d_rad)
            .collect::<Vec<_>>(),
    )
    .bind(
        planned
            .iter()
            .map(|(_, p)| p.predicted_i_rad)
            .collect::<Vec<_>>(),
    )
    .bind(planned.iter().map(|(_, p)| int(p.sets)).collect::<Vec<_>>())
    .bind(
        planned
            .iter()
            .map(|(_, p)| int(p.readings_per_position))
            .collect::<Vec<_>>(),
    )
    .execute(&mut *tx)
    .await
    .ctx("sending plans")?;
    let positions: Vec<(Uuid, usize, &diflux_store::PlannedPosition)> = planned
        .iter()
        .flat_map(|(o, p)| {
            p.positions
                .iter()
                .enumerate()
                .map(|(seq, pos)| (o.uuid, seq, pos))
        })
        .collect();
    sqlx::query(
        "INSERT INTO plan_positions (station, observation_uuid, seq, set_index, position, \
         phi_rad, beta_rad) SELECT $1, * FROM UNNEST($2::uuid[], $3::int[], $4::int[], \
         $5::text[], $6::float8[], $7::float8[]) ON CONFLICT DO NOTHING",
    )
    .bind(station)
    .bind(positions.iter().map(|(u, _, _)| *u).collect::<Vec<_>>())
    .bind(
        positions
            .iter()
            .map(|(_, s, _)| *s as i32)
            .collect::<Vec<_>>(),
    )
    .bind(
        positions
            .iter()
            .map(|(_, _, p)| int(p.set_index))
            .collect::<Vec<_>>(),
    )
    .bind(
        positions
            .iter()
            .map(|(_, _, p)| p.position.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        positions
            .iter()
            .map(|(_, _, p)| p.phi_rad)
            .collect::<Vec<_>>(),
    )
    .bind(
        positions
            .iter()
            .map(|(_, _, p)| p.beta_rad)
            .collect::<Vec<_>>(),
    )
    .execute(&mut *tx)
    .await
    .ctx("sending planned positions")?;
    Ok(())
}

async fn insert_sets_and_readings(
    tx: &mut PgConnection,
    station: &str,
    observations: &[&CentralObservation],
) -> Result<()> {
    let sets: Vec<(Uuid, &crate::CentralSet)> = observations
        .iter()
        .flat_map(|o| o.sets.iter().map(|s| (o.uuid, s)))
        .collect();
    if sets.is_empty() {
        return Ok(());
    }
    sqlx::query(
        "INSERT INTO sets (station, observation_uuid, set_index, started_at, ended_at, \
         station_row) SELECT $1, * FROM UNNEST($2::uuid[], $3::int[], $4::timestamptz[], \
         $5::timestamptz[], $6::int8[]) \
         ON CONFLICT DO NOTHING",
    )
    .bind(station)
    .bind(sets.iter().map(|(u, _)| *u).collect::<Vec<_>>())
    .bind(
        sets.iter()
            .map(|(_, s)| int(s.set_index))
            .collect::<Vec<_>>(),
    )
    .bind(
        sets.iter()
            .map(|(_, s)| ts(s.started_at))
            .collect::<Vec<_>>(),
    )
    .bind(sets.iter().map(|(_, s)| ts(s.ended_at)).collect::<Vec<_>>())
    .bind(sets.iter().map(|(_, s)| s.station_row).collect::<Vec<_>>())
    .execute(&mut *tx)
    .await
    .ctx("sending sets")?;
    let readings: Vec<(Uuid, u32, usize, &diflux_store::Reading)> = sets
        .iter()
        .flat_map(|(u, s)| {
            s.readings
                .iter()
                .enumerate()
                .map(move |(seq, r)| (*u, s.set_index, seq, r))
        })
        .collect();
    let col = |f: fn(&diflux_store::Reading) -> Option<f64>| -> Vec<Option<f64>> {
        readings.iter().map(|(_, _, _, r)| f(r)).collect()
    };
    sqlx::query(
        "INSERT INTO readings (station, observation_uuid, set_index, seq, position, kind, \
         started_at, ended_at, phi_rad, beta_rad, fluxgate_mean_nt, fluxgate_std_nt, fluxgate_n, \
         dip_along_rad, dip_across_rad, inclinometer_reads, tilt_a_rad, tilt_b_rad, \
         var_orientation, var_h_x_nt, var_e_y_nt, var_z_nt, scalar_f_nt, repointed, detail) \
         SELECT $1, * FROM UNNEST($2::uuid[], $3::int[], $4::int[], $5::text[], $6::text[], \
         $7::timestamptz[], $8::timestamptz[], $9::float8[], $10::float8[], $11::float8[], \
         $12::float8[], $13::int[], $14::float8[], $15::float8[], $16::int[], $17::float8[], \
         $18::float8[], $19::text[], $20::float8[], $21::float8[], $22::float8[], $23::float8[], \
         $24::bool[], $25::text[]) ON CONFLICT DO NOTHING",
    )
    .bind(station)
    .bind(readings.iter().map(|(u, ..)| *u).collect::<Vec<_>>())
    .bind(
        readings
            .iter()
            .map(|(_, s, ..)| int(*s))
            .collect::<Vec<_>>(),
    )
    .bind(
        readings
            .iter()
            .map(|(_, _, q, _)| *q as i32)
            .collect::<Vec<_>>(),
    )
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.position.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.kind.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        readings
            .iter()
            .map(|(.., r)| ts(r.started_at))
            .collect::<Vec<_>>(),
    )
    .bind(
        readings
            .iter()
            .map(|(.., r)| ts(r.ended_at))
            .collect::<Vec<_>>(),
    )
    .bind(readings.iter().map(|(.., r)| r.phi_rad).collect::<Vec<_>>())
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.beta_rad)
            .collect::<Vec<_>>(),
    )
    .bind(col(|r| r.fluxgate.map(|f| f.mean_nt)))
    .bind(col(|r| r.fluxgate.map(|f| f.std_nt)))
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.fluxgate.map(|f| int(f.n)))
            .collect::<Vec<_>>(),
    )
    .bind(col(|r| r.dip_along_rad))
    .bind(col(|r| r.dip_across_rad))
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.inclinometer_reads.map(int))
            .collect::<Vec<_>>(),
    )
    .bind(col(|r| r.tilt_rad.map(|t| t.0)))
    .bind(col(|r| r.tilt_rad.map(|t| t.1)))
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.variometer.map(|v| v.orientation.as_str()))
            .collect::<Vec<_>>(),
    )
    .bind(col(|r| r.variometer.map(|v| v.h_x_nt)))
    .bind(col(|r| r.variometer.map(|v| v.e_y_nt)))
    .bind(col(|r| r.variometer.map(|v| v.z_nt)))
    .bind(col(|r| r.scalar_f_nt))
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.repointed)
            .collect::<Vec<_>>(),
    )
    .bind(
        readings
            .iter()
            .map(|(.., r)| r.detail.as_deref())
            .collect::<Vec<_>>(),
    )
    .execute(&mut *tx)
    .await
    .ctx("sending readings")?;
    Ok(())
}

/// A result to insert with the set it belongs to.
pub(crate) struct ResultOf<'a> {
    pub observation_uuid: Uuid,
    pub set_index: u32,
    pub result: &'a CentralResult,
}

/// Inserts the results the store does not hold yet, with their flags; returns how many it
/// inserted.
async fn insert_results(
    tx: &mut PgConnection,
    station: &str,
    results: &[ResultOf<'_>],
) -> Result<usize> {
    if results.is_empty() {
        return Ok(0);
    }
    let col = |f: fn(&SetResult) -> Option<f64>| -> Vec<Option<f64>> {
        results.iter().map(|r| f(&r.result.result)).collect()
    };
    let all = |f: fn(&SetResult) -> f64| -> Vec<f64> {
        results.iter().map(|r| f(&r.result.result)).collect()
    };
    let baseline = |r: &SetResult| match r.baselines {
        Baselines::Hez { h_nt, d_rad, z_nt } => ("HEZ", Some(h_nt), Some(d_rad), None, None, z_nt),
        Baselines::Xyz { x_nt, y_nt, z_nt } => ("XYZ", None, None, Some(x_nt), Some(y_nt), z_nt),
    };
    let inserted: Vec<Uuid> = sqlx::query_scalar(
        "INSERT INTO results (station, uuid, observation_uuid, set_index, method, \
         seq, algorithm_version, computed_at, reference_time, d_rad, i_rad, f_nt, h_nt, z_nt, \
         orientation, baseline_h_nt, baseline_d_rad, baseline_x_nt, baseline_y_nt, \
         baseline_z_nt, baseline_f_nt, s0_nt, delta_h_nt, epsilon_z_nt, s0_d_nt, s0_i_nt, \
         epsilon_z_d_nt, epsilon_z_i_nt, residual_rms_nt, tilt_a_rad, tilt_b_rad, sigma_d_rad, \
         sigma_i_rad, sigma_s0_nt, sigma_delta_h_nt, sigma_epsilon_z_nt, fluxgate_scale, \
         sigma_fluxgate_scale, station_row) SELECT $1, * FROM UNNEST($2::uuid[], $3::uuid[], $4::int[], \
         $5::text[], $6::int[], $7::text[], $8::timestamptz[], $9::timestamptz[], \
         $10::float8[], $11::float8[], $12::float8[], $13::float8[], $14::float8[], \
         $15::text[], $16::float8[], $17::float8[], $18::float8[], $19::float8[], \
         $20::float8[], $21::float8[], $22::float8[], $23::float8[], $24::float8[], \
         $25::float8[], $26::float8[], $27::float8[], $28::float8[], $29::float8[], \
         $30::float8[], $31::float8[], $32::float8[], $33::float8[], $34::float8[], \
         $35::float8[], $36::float8[], $37::float8[], $38::float8[], $39::int8[]) ON CONFLICT DO NOTHING \
         RETURNING uuid",
    )
    .bind(station)
    .bind(results.iter().map(|r| r.result.uuid).collect::<Vec<_>>())
    .bind(results.iter().map(|r| r.observation_uuid).collect::<Vec<_>>())
    .bind(results.iter().map(|r| int(r.set_index)).collect::<Vec<_>>())
    .bind(results.iter().map(|r| r.result.result.method.as_str()).collect::<Vec<_>>())
    .bind(results.iter().map(|r| int(r.result.seq)).collect::<Vec<_>>())
    .bind(
        results
            .iter()
            .map(|r| r.result.result.algorithm_version.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(results.iter().map(|r| ts(r.result.result.computed_at)).collect::<Vec<_>>())
    .bind(results.iter().map(|r| ts(r.result.result.reference_time)).collect::<Vec<_>>())
    .bind(all(|r| r.d_rad))
    .bind(all(|r| r.i_rad))
    .bind(all(|r| r.f_nt))
    .bind(all(|r| r.h_nt))
    .bind(all(|r| r.z_nt))
    .bind(results.iter().map(|r| baseline(&r.result.result).0).collect::<Vec<_>>())
    .bind(results.iter().map(|r| baseline(&r.result.result).1).collect::<Vec<_>>())
    .bind(results.iter().map(|r| baseline(&r.result.result).2).collect::<Vec<_>>())
    .bind(results.iter().map(|r| baseline(&r.result.result).3).collect::<Vec<_>>())
    .bind(results.iter().map(|r| baseline(&r.result.result).4).collect::<Vec<_>>())
    .bind(results.iter().map(|r| baseline(&r.result.result).5).collect::<Vec<_>>())
    .bind(col(|r| r.baseline_f_nt))
    .bind(col(|r| r.s0_nt))
    .bind(col(|r| r.delta_h_nt))
    .bind(col(|r| r.epsilon_z_nt))
    .bind(col(|r| r.s0_d_nt))
    .bind(col(|r| r.s0_i_nt))
    .bind(col(|r| r.epsilon_z_d_nt))
    .bind(col(|r| r.epsilon_z_i_nt))
    .bind(col(|r| r.residual_rms_nt))
    .bind(col(|r| r.tilt_rad.map(|t| t.0)))
    .bind(col(|r| r.tilt_rad.map(|t| t.1)))
    .bind(col(|r| r.sigma_d_rad))
    .bind(col(|r| r.sigma_i_rad))
    .bind(col(|r| r.sigma_s0_nt))
    .bind(col(|r| r.sigma_delta_h_nt))
    .bind(col(|r| r.sigma_epsilon_z_nt))
    .bind(col(|r| r.fluxgate_scale))
    .bind(col(|r| r.sigma_fluxgate_scale))
    .bind(results.iter().map(|r| r.result.station_row).collect::<Vec<_>>())
    .fetch_all(&mut *tx)
    .await
    .ctx("sending results")?;
    let inserted: HashSet<Uuid> = inserted.into_iter().collect();
    let flags: Vec<(Uuid, usize, &diflux_store::QualityFlag)> = results
        .iter()
        .filter(|r| inserted.contains(&r.result.uuid))
        .flat_map(|r| {
            r.result
                .result
                .flags
                .iter()
                .enumerate()
                .map(|(seq, f)| (r.result.uuid, seq, f))
        })
        .collect();
    if !flags.is_empty() {
        sqlx::query(
            "INSERT INTO quality_flags (station, result_uuid, seq, code, severity, message, \
             value, limit_value) SELECT $1, * FROM UNNEST($2::uuid[], $3::int[], $4::text[], \
             $5::text[], $6::text[], $7::float8[], $8::float8[]) ON CONFLICT DO NOTHING",
        )
        .bind(station)
        .bind(flags.iter().map(|(u, ..)| *u).collect::<Vec<_>>())
        .bind(flags.iter().map(|(_, s, _)| *s as i32).collect::<Vec<_>>())
        .bind(
            flags
                .iter()
                .map(|(.., f)| f.code.as_str())
                .collect::<Vec<_>>(),
        )
        .bind(
            flags
                .iter()
                .map(|(.., f)| f.severity.as_str())
                .collect::<Vec<_>>(),
        )
        .bind(
            flags
                .iter()
                .map(|(.., f)| f.message.as_str())
                .collect::<Vec<_>>(),
        )
        .bind(flags.iter().map(|(.., f)| f.value).collect::<Vec<_>>())
        .bind(flags.iter().map(|(.., f)| f.limit).collect::<Vec<_>>())
        .execute(&mut *tx)
        .await
        .ctx("sending quality flags")?;
    }
    Ok(inserted.len())
}

/// Inserts the attempts the store does not hold yet; returns how many it inserted.
async fn insert_attempts(
    tx: &mut PgConnection,
    station: &str,
    attempts: &[&CentralAttempt],
) -> Result<usize> {
    if attempts.is_empty() {
        return Ok(0);
    }
    let inserted: Vec<Uuid> = sqlx::query_scalar(
        "INSERT INTO attempts (station, uuid, observation_uuid, scheduled_at, at, outcome, stage, \
         reason) SELECT $1, * FROM UNNEST($2::uuid[], $3::uuid[], $4::timestamptz[], \
         $5::timestamptz[], $6::text[], $7::text[], $8::text[]) ON CONFLICT DO NOTHING \
         RETURNING uuid",
    )
    .bind(station)
    .bind(attempts.iter().map(|a| a.uuid).collect::<Vec<_>>())
    .bind(
        attempts
            .iter()
            .map(|a| a.observation_uuid)
            .collect::<Vec<_>>(),
    )
    .bind(
        attempts
            .iter()
            .map(|a| a.scheduled_at.map(ts))
            .collect::<Vec<_>>(),
    )
    .bind(attempts.iter().map(|a| ts(a.at)).collect::<Vec<_>>())
    .bind(
        attempts
            .iter()
            .map(|a| a.outcome.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        attempts
            .iter()
            .map(|a| a.stage.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        attempts
            .iter()
            .map(|a| a.reason.as_str())
            .collect::<Vec<_>>(),
    )
    .fetch_all(&mut *tx)
    .await
    .ctx("sending attempts")?;
    Ok(inserted.len())
}

/// What one batch brought: how many rows of each kind were new, and how many the store held
/// already (sent by an earlier sync that was cut off before it could tell).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct BatchOutcome {
    pub observations_new: usize,
    pub observations_held: usize,
    pub attempts_new: usize,
    pub attempts_held: usize,
    pub results_new: usize,
    pub results_held: usize,
}

/// Inserts one batch (observations with everything they hold, attempts, later results) in
/// the transaction `tx`, parents before children.
pub(crate) async fn insert_batch(
    tx: &mut PgConnection,
    station: &str,
    observations: &[&CentralObservation],
    attempts: &[&CentralAttempt],
    late_results: &[&LateResult],
) -> Result<BatchOutcome> {
    let mut out = BatchOutcome::default();
    if !observations.is_empty() {
        let new = insert_observation_rows(tx, station, observations).await?;
        // An observation already held came with all it holds: its rows are not sent again.
        let fresh: Vec<&CentralObservation> = observations
            .iter()
            .copied()
            .filter(|o| new.contains(&o.uuid))
            .collect();
        out.observations_new = fresh.len();
        out.observations_held = observations.len() - fresh.len();
        insert_plans(tx, station, &fresh).await?;
        insert_sets_and_readings(tx, station, &fresh).await?;
        let results: Vec<ResultOf<'_>> = fresh
            .iter()
            .flat_map(|o| {
                o.sets.iter().flat_map(move |s| {
                    s.results.iter().map(move |r| ResultOf {
                        observation_uuid: o.uuid,
                        set_index: s.set_index,
                        result: r,
                    })
                })
            })
            .collect();
        let new = insert_results(tx, station, &results).await?;
        out.results_new += new;
        out.results_held += results.len() - new;
    }
    let new = insert_attempts(tx, station, attempts).await?;
    out.attempts_new = new;
    out.attempts_held = attempts.len() - new;
    let late: Vec<ResultOf<'_>> = late_results
        .iter()
        .map(|l| ResultOf {
            observation_uuid: l.observation_uuid,
            set_index: l.set_index,
            result: &l.result,
        })
        .collect();
    let new = insert_results(tx, station, &late).await?;
    out.results_new += new;
    out.results_held += late.len() - new;
    Ok(out)
}
