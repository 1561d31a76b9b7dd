//! Reading a station's rows back from the central store, into the same types the sync sends.

use std::collections::HashMap;

use diflux_store::{
    Baselines, FluxgateStats, Outcome, Plan, PlanBasis, PlannedPosition, QualityFlag, Reading,
    ReadingKind, SetResult, Severity, Status, Trigger, VarOrientation, VariometerSample,
};
use sqlx::postgres::PgRow;
use sqlx::{Postgres, Row};
use uuid::Uuid;

use crate::error::{Ctx, Result};
use crate::instant::Instant;
use crate::{Central, CentralAttempt, CentralError, CentralObservation, CentralResult, CentralSet};

/// Reads one column, turning a missing or mistyped value into [`CentralError::Corrupt`].
fn col<'r, T>(r: &'r PgRow, name: &str) -> Result<T>
where
    T: sqlx::Decode<'r, Postgres> + sqlx::Type<Postgres>,
{
    r.try_get(name)
        .map_err(|e| CentralError::Corrupt(format!("column {name}: {e}")))
}

fn ts(r: &PgRow, name: &str) -> Result<jiff::Timestamp> {
    Ok(col::<Instant>(r, name)?.0)
}

fn opt_ts(r: &PgRow, name: &str) -> Result<Option<jiff::Timestamp>> {
    Ok(col::<Option<Instant>>(r, name)?.map(|i| i.0))
}

fn uint(r: &PgRow, name: &str) -> Result<u32> {
    let v: i32 = col(r, name)?;
    u32::try_from(v).map_err(|_| CentralError::Corrupt(format!("column {name}: {v}")))
}

fn opt_uint(r: &PgRow, name: &str) -> Result<Option<u32>> {
    col::<Option<i32>>(r, name)?
        .map(|v| u32::try_from(v).map_err(|_| CentralError::Corrupt(format!("column {name}: {v}"))))
        .transpose()
}

fn text_enum<T>(r: &PgRow, name: &str, parse: fn(&str) -> Option<T>) -> Result<T> {
    let s: &str = col(r, name)?;
    parse(s).ok_or_else(|| CentralError::Corrupt(format!("column {name}: {s:?}")))
}

/// Both columns or neither.
fn pair(r: &PgRow, a: &str, b: &str) -> Result<Option<(f64, f64)>> {
    Ok(
        match (col::<Option<f64>>(r, a)?, col::<Option<f64>>(r, b)?) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        },
    )
}

/// How many rows of each table the central store holds of a station.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RowCounts {
    /// Observations.
    pub observations: i64,
    /// Plans.
    pub plans: i64,
    /// Planned positions.
    pub plan_positions: i64,
    /// Sets.
    pub sets: i64,
    /// Raw readings.
    pub readings: i64,
    /// Results.
    pub results: i64,
    /// Quality flags.
    pub quality_flags: i64,
    /// Attempts.
    pub attempts: i64,
}

fn reading_from_row(r: &PgRow) -> Result<Reading> {
    let fluxgate = match col::<Option<f64>>(r, "fluxgate_mean_nt")? {
        Some(mean_nt) => Some(FluxgateStats {
            mean_nt,
            std_nt: col::<Option<f64>>(r, "fluxgate_std_nt")?.unwrap_or(f64::NAN),
            n: opt_uint(r, "fluxgate_n")?.unwrap_or(0),
        }),
        None => None,
    };
    let variometer = match col::<Option<&str>>(r, "var_orientation")? {
        Some(o) => Some(VariometerSample {
            orientation: VarOrientation::parse(o)
                .ok_or_else(|| CentralError::Corrupt(format!("variometer orientation {o:?}")))?,
            h_x_nt: col(r, "var_h_x_nt")?,
            e_y_nt: col(r, "var_e_y_nt")?,
            z_nt: col(r, "var_z_nt")?,
        }),
        None => None,
    };
    Ok(Reading {
        position: col(r, "position")?,
        kind: text_enum(r, "kind", ReadingKind::parse)?,
        started_at: ts(r, "started_at")?,
        ended_at: ts(r, "ended_at")?,
        phi_rad: col(r, "phi_rad")?,
        beta_rad: col(r, "beta_rad")?,
        fluxgate,
        dip_along_rad: col(r, "dip_along_rad")?,
        dip_across_rad: col(r, "dip_across_rad")?,
        inclinometer_reads: opt_uint(r, "inclinometer_reads")?,
        tilt_rad: pair(r, "tilt_a_rad", "tilt_b_rad")?,
        variometer,
        scalar_f_nt: col(r, "scalar_f_nt")?,
        repointed: col(r, "repointed")?,
        detail: col(r, "detail")?,
    })
}

fn result_from_row(r: &PgRow, flags: Vec<QualityFlag>) -> Result<SetResult> {
    let baselines = match col::<&str>(r, "orientation")? {
        "HEZ" => Baselines::Hez {
            h_nt: col(r, "baseline_h_nt")?,
            d_rad: col(r, "baseline_d_rad")?,
            z_nt: col(r, "baseline_z_nt")?,
        },
        "XYZ" => Baselines::Xyz {
            x_nt: col(r, "baseline_x_nt")?,
            y_nt: col(r, "baseline_y_nt")?,
            z_nt: col(r, "baseline_z_nt")?,
        },
        o => return Err(CentralError::Corrupt(format!("result orientation {o:?}"))),
    };
    Ok(SetResult {
        method: col(r, "method")?,
        algorithm_version: col(r, "algorithm_version")?,
        computed_at: ts(r, "computed_at")?,
        reference_time: ts(r, "reference_time")?,
        d_rad: col(r, "d_rad")?,
        i_rad: col(r, "i_rad")?,
        f_nt: col(r, "f_nt")?,
        h_nt: col(r, "h_nt")?,
        z_nt: col(r, "z_nt")?,
        baselines,
        baseline_f_nt: col(r, "baseline_f_nt")?,
        s0_nt: col(r, "s0_nt")?,
        delta_h_nt: col(r, "delta_h_nt")?,
        epsilon_z_nt: col(r, "epsilon_z_nt")?,
        s0_d_nt: col(r, "s0_d_nt")?,
        s0_i_nt: col(r, "s0_i_nt")?,
        epsilon_z_d_nt: col(r, "epsilon_z_d_nt")?,
        epsilon_z_i_nt: col(r, "epsilon_z_i_nt")?,
        residual_rms_nt: col(r, "residual_rms_nt")?,
        tilt_rad: pair(r, "tilt_a_rad", "tilt_b_rad")?,
        sigma_d_rad: col(r, "sigma_d_rad")?,
        sigma_i_rad: col(r, "sigma_i_rad")?,
        sigma_s0_nt: col(r, "sigma_s0_nt")?,
        sigma_delta_h_nt: col(r, "sigma_delta_h_nt")?,
        sigma_epsilon_z_nt: col(r, "sigma_epsilon_z_nt")?,
        fluxgate_scale: col(r, "fluxgate_scale")?,
        sigma_fluxgate_scale: col(r, "sigma_fluxgate_scale")?,
        flags,
    })
}

impl Central {
    /// The ids of the observations of `station` the store holds, oldest first.
    pub async fn observation_uuids(&self, station: &str) -> Result<Vec<Uuid>> {
        sqlx::query_scalar(
            "SELECT uuid FROM observations WHERE station = $1 ORDER BY started_at, uuid",
        )
        .bind(station)
        .fetch_all(&self.pool)
        .await
        .ctx("listing observations")
    }

    /// One observation of `station` with everything it holds, or `None`.
    pub async fn observation(
        &self,
        station: &str,
        uuid: Uuid,
    ) -> Result<Option<CentralObservation>> {
        let Some(o) = sqlx::query("SELECT * FROM observations WHERE station = $1 AND uuid = $2")
            .bind(station)
            .bind(uuid)
            .fetch_optional(&self.pool)
            .await
            .ctx("reading an observation")?
        else {
            return Ok(None);
        };
        Ok(Some(CentralObservation {
            station: col(&o, "station")?,
            uuid,
            instrument: col(&o, "instrument")?,
            scheduled_at: opt_ts(&o, "scheduled_at")?,
            trigger: text_enum(&o, "trigger", Trigger::parse)?,
            attempt: uint(&o, "attempt")?,
            started_at: ts(&o, "started_at")?,
            ended_at: opt_ts(&o, "ended_at")?,
            status: text_enum(&o, "status", Status::parse)?,
            reason: col(&o, "reason")?,
            config_text: col(&o, "config_text")?,
            software_version: col(&o, "software_version")?,
            instrument_time_s: col(&o, "instrument_time_s")?,
            moves: opt_uint(&o, "moves")?,
            plan: self.plan(station, uuid).await?,
            sets: self.sets(station, uuid).await?,
        }))
    }

    async fn plan(&self, station: &str, uuid: Uuid) -> Result<Option<Plan>> {
        let Some(p) =
            sqlx::query("SELECT * FROM plans WHERE station = $1 AND observation_uuid = $2")
                .bind(station)
                .bind(uuid)
                .fetch_optional(&self.pool)
                .await
                .ctx("reading a plan")?
        else {
            return Ok(None);
        };
        let positions = sqlx::query(
            "SELECT * FROM plan_positions WHERE station = $1 AND observation_uuid = $2 \
             ORDER BY seq",
        )
        .bind(station)
        .bind(uuid)
        .fetch_all(&self.pool)
        .await
        .ctx("reading planned positions")?
        .iter()
        .map(|r| {
            Ok(PlannedPosition {
                set_index: uint(r, "set_index")?,
                position: col(r, "position")?,
                phi_rad: col(r, "phi_rad")?,
                beta_rad: col(r, "beta_rad")?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
        Ok(Some(Plan {
            basis: text_enum(&p, "basis", PlanBasis::parse)?,
            predicted_d_rad: col(&p, "predicted_d_rad")?,
            predicted_i_rad: col(&p, "predicted_i_rad")?,
            sets: uint(&p, "sets")?,
            readings_per_position: uint(&p, "readings_per_position")?,
            positions,
        }))
    }

    async fn sets(&self, station: &str, uuid: Uuid) -> Result<Vec<CentralSet>> {
        let sets = sqlx::query(
            "SELECT * FROM sets WHERE station = $1 AND observation_uuid = $2 ORDER BY set_index",
        )
        .bind(station)
        .bind(uuid)
        .fetch_all(&self.pool)
        .await
        .ctx("reading sets")?;
        let readings = sqlx::query(
            "SELECT * FROM readings WHERE station = $1 AND observation_uuid = $2 \
             ORDER BY set_index, seq",
        )
        .bind(station)
        .bind(uuid)
        .fetch_all(&self.pool)
        .await
        .ctx("reading raw readings")?;
        let results = sqlx::query(
            "SELECT * FROM results WHERE station = $1 AND observation_uuid = $2 \
             ORDER BY set_index, seq",
        )
        .bind(station)
        .bind(uuid)
        .fetch_all(&self.pool)
        .await
        .ctx("reading results")?;
        let flags = sqlx::query(
            "SELECT f.* FROM quality_flags f JOIN results r ON r.station = f.station \
             AND r.uuid = f.result_uuid WHERE r.station = $1 AND r.observation_uuid = $2 \
             ORDER BY f.result_uuid, f.seq",
        )
        .bind(station)
        .bind(uuid)
        .fetch_all(&self.pool)
        .await
        .ctx("reading quality flags")?;
        let mut flags_of: HashMap<Uuid, Vec<QualityFlag>> = HashMap::new();
        for f in &flags {
            flags_of
                .entry(col(f, "result_uuid")?)
                .or_default()
                .push(QualityFlag {
                    code: col(f, "code")?,
                    severity: text_enum(f, "severity", Severity::parse)?,
                    message: col(f, "message")?,
                    value: col(f, "value")?,
                    limit: col(f, "limit_value")?,
                });
        }
        let mut out = Vec::with_capacity(sets.len());
        for s in &sets {
            let set_index = uint(s, "set_index")?;
            let readings = readings
                .iter()
                .filter(|r| uint(r, "set_index").ok() == Some(set_index))
                .map(reading_from_row)
                .collect::<Result<Vec<_>>>()?;
            let results = results
                .iter()
                .filter(|r| uint(r, "set_index").ok() == Some(set_index))
                .map(|r| {
                    let uuid: Uuid = col(r, "uuid")?;
                    let flags = flags_of.remove(&uuid).unwrap_or_default();
                    Ok(CentralResult {
                        uuid,
                        seq: uint(r, "seq")?,
                        result: result_from_row(r, flags)?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            out.push(CentralSet {
                set_index,
                started_at: ts(s, "started_at")?,
                ended_at: ts(s, "ended_at")?,
                readings,
                results,
            });
        }
        Ok(out)
    }

    /// Every attempt of `station`, oldest first.
    pub async fn attempts(&self, station: &str) -> Result<Vec<CentralAttempt>> {
        let rows = sqlx::query("SELECT * FROM attempts WHERE station = $1 ORDER BY at, uuid")
            .bind(station)
            .fetch_all(&self.pool)
            .await
            .ctx("listing attempts")?;
        rows.iter()
            .map(|r| {
                Ok(CentralAttempt {
                    uuid: col(r, "uuid")?,
                    observation_uuid: col(r, "observation_uuid")?,
                    scheduled_at: opt_ts(r, "scheduled_at")?,
                    at: ts(r, "at")?,
                    outcome: text_enum(r, "outcome", Outcome::parse)?,
                    stage: col(r, "stage")?,
                    reason: col(r, "reason")?,
                })
            })
            .collect()
    }

    /// How many rows of each table the store holds of `station`.
    pub async fn row_counts(&self, station: &str) -> Result<RowCounts> {
        let r = sqlx::query(
            "SELECT (SELECT count(*) FROM observations WHERE station = $1) AS observations, \
             (SELECT count(*) FROM plans WHERE station = $1) AS plans, \
             (SELECT count(*) FROM plan_positions WHERE station = $1) AS plan_positions, \
             (SELECT count(*) FROM sets WHERE station = $1) AS sets, \
             (SELECT count(*) FROM readings WHERE station = $1) AS readings, \
             (SELECT count(*) FROM results WHERE station = $1) AS results, \
             (SELECT count(*) FROM quality_flags WHERE station = $1) AS quality_flags, \
             (SELECT count(*) FROM attempts WHERE station = $1) AS attempts",
        )
        .bind(station)
        .fetch_one(&self.pool)
        .await
        .ctx("counting rows")?;
        Ok(RowCounts {
            observations: col(&r, "observations")?,
            plans: col(&r, "plans")?,
            plan_positions: col(&r, "plan_positions")?,
            sets: col(&r, "sets")?,
            readings: col(&r, "readings")?,
            results: col(&r, "results")?,
            quality_flags: col(&r, "quality_flags")?,
            attempts: col(&r, "attempts")?,
        })
    }
}
