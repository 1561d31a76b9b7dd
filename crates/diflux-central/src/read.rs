//! Reading a station's rows back from the central store, into the same types the sync sends.

use std::collections::HashMap;

use diflux_store::{
    Baselines, ColumnError, Columns, Outcome, Plan, PlannedPosition, QualityFlag, Reading,
    baselines_from, flag_from, plan_from, planned_position_from, reading_from, result_from,
    summary_from,
};
use sqlx::postgres::PgRow;
use sqlx::{Postgres, Row};
use uuid::Uuid;

use crate::error::{Ctx, Result};
use crate::instant::Instant;
use crate::{Central, CentralAttempt, CentralError, CentralObservation, CentralResult, CentralSet};

/// Reads one column, turning a missing or mistyped value into [`CentralError::Corrupt`].
pub(crate) fn col<'r, T>(r: &'r PgRow, name: &str) -> Result<T>
where
    T: sqlx::Decode<'r, Postgres> + sqlx::Type<Postgres>,
{
    r.try_get(name)
        .map_err(|e| CentralError::Corrupt(format!("column {name}: {e}")))
}

pub(crate) fn ts(r: &PgRow, name: &str) -> Result<jiff::Timestamp> {
    Ok(col::<Instant>(r, name)?.0)
}

pub(crate) fn opt_ts(r: &PgRow, name: &str) -> Result<Option<jiff::Timestamp>> {
    Ok(col::<Option<Instant>>(r, name)?.map(|i| i.0))
}

fn uint(r: &PgRow, name: &str) -> Result<u32> {
    let v: i32 = col(r, name)?;
    u32::try_from(v).map_err(|_| CentralError::Corrupt(format!("column {name}: {v}")))
}

pub(crate) fn text_enum<T>(r: &PgRow, name: &str, parse: fn(&str) -> Option<T>) -> Result<T> {
    let s: &str = col(r, name)?;
    parse(s).ok_or_else(|| CentralError::Corrupt(format!("column {name}: {s:?}")))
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

/// The central store's rows as [`Columns`]: instants are `timestamptz`, integers 32 or 64
/// bits wide as the column is.
struct Pg<'r>(&'r PgRow);

fn get<'r, T>(r: &'r PgRow, column: &str) -> std::result::Result<T, ColumnError>
where
    T: sqlx::Decode<'r, Postgres> + sqlx::Type<Postgres>,
{
    r.try_get(column).map_err(|e| ColumnError::new(column, e))
}

impl Columns for Pg<'_> {
    fn real(&self, column: &str) -> std::result::Result<Option<f64>, ColumnError> {
        get(self.0, column)
    }

    fn integer(&self, column: &str) -> std::result::Result<Option<i64>, ColumnError> {
        match get::<Option<i32>>(self.0, column) {
            Ok(v) => Ok(v.map(i64::from)),
            Err(_) => get(self.0, column),
        }
    }

    fn text(&self, column: &str) -> std::result::Result<Option<String>, ColumnError> {
        get(self.0, column)
    }

    fn boolean(&self, column: &str) -> std::result::Result<Option<bool>, ColumnError> {
        get(self.0, column)
    }

    fn instant(&self, column: &str) -> std::result::Result<Option<jiff::Timestamp>, ColumnError> {
        Ok(get::<Option<Instant>>(self.0, column)?.map(|i| i.0))
    }
}

impl From<ColumnError> for CentralError {
    fn from(e: ColumnError) -> CentralError {
        CentralError::Corrupt(e.to_string())
    }
}

/// The baselines of a row of `results`, in the orientation it names.
pub(crate) fn baselines_from_row(r: &PgRow) -> Result<Baselines> {
    Ok(baselines_from(&Pg(r))?)
}

/// A quality flag from its row of `quality_flags`.
pub(crate) fn flag_from_row(r: &PgRow) -> Result<QualityFlag> {
    Ok(flag_from(&Pg(r))?)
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
        let rows = sqlx::query("SELECT * FROM observations WHERE station = $1 AND uuid = $2")
            .bind(station)
            .bind(uuid)
            .fetch_all(&self.pool)
            .await
            .ctx("reading an observation")?;
        Ok(self.complete(station, &rows).await?.pop())
    }

    /// Every observation of `station` started in `[from, to)`, oldest first, with everything
    /// each holds.
    pub async fn observations_between(
        &self,
        station: &str,
        from: jiff::Timestamp,
        to: jiff::Timestamp,
    ) -> Result<Vec<CentralObservation>> {
        let rows = sqlx::query(
            "SELECT * FROM observations WHERE station = $1 AND started_at >= $2 \
             AND started_at < $3 ORDER BY started_at, uuid",
        )
        .bind(station)
        .bind(Instant(from))
        .bind(Instant(to))
        .fetch_all(&self.pool)
        .await
        .ctx("listing observations")?;
        self.complete(station, &rows).await
    }

    /// The observations of `rows` (of `station`) with their plans, sets, readings, results
    /// and flags, each table read once for all of them.
    async fn complete(&self, station: &str, rows: &[PgRow]) -> Result<Vec<CentralObservation>> {
        let uuids = rows
            .iter()
            .map(|o| col::<Uuid>(o, "uuid"))
            .collect::<Result<Vec<_>>>()?;
        if uuids.is_empty() {
            return Ok(Vec::new());
        }
        let mut plans = self.plans(station, &uuids).await?;
        let mut sets = self.sets(station, &uuids).await?;
        rows.iter()
            .zip(&uuids)
            .map(|(o, uuid)| {
                Ok(CentralObservation {
                    uuid: *uuid,
                    instrument: col(o, "instrument")?,
                    summary: summary_from(&Pg(o), "station_row")?,
                    config_text: col(o, "config_text")?,
                    plan: plans.remove(uuid),
                    sets: sets.remove(uuid).unwrap_or_default(),
                })
            })
            .collect()
    }

    /// The rows of `table` (one of the schema's, never user input) that belong to the
    /// observations `uuids` of `station`, in `order`.
    async fn rows_of(
        &self,
        table: &str,
        station: &str,
        uuids: &[Uuid],
        order: &str,
    ) -> Result<Vec<PgRow>> {
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT * FROM {table} WHERE station = $1 AND observation_uuid = ANY($2) \
             ORDER BY observation_uuid, {order}"
        )))
        .bind(station)
        .bind(uuids)
        .fetch_all(&self.pool)
        .await
        .ctx("reading the rows of observations")
    }

    async fn plans(&self, station: &str, uuids: &[Uuid]) -> Result<HashMap<Uuid, Plan>> {
        let mut positions: HashMap<Uuid, Vec<PlannedPosition>> = HashMap::new();
        for r in &self
            .rows_of("plan_positions", station, uuids, "seq")
            .await?
        {
            positions
                .entry(col(r, "observation_uuid")?)
                .or_default()
                .push(planned_position_from(&Pg(r))?);
        }
        let mut plans = HashMap::new();
        for p in &self
            .rows_of("plans", station, uuids, "observation_uuid")
            .await?
        {
            let uuid: Uuid = col(p, "observation_uuid")?;
            let positions = positions.remove(&uuid).unwrap_or_default();
            plans.insert(uuid, plan_from(&Pg(p), positions)?);
        }
        Ok(plans)
    }

    async fn sets(&self, station: &str, uuids: &[Uuid]) -> Result<HashMap<Uuid, Vec<CentralSet>>> {
        let flags = sqlx::query(
            "SELECT f.* FROM quality_flags f JOIN results r ON r.station = f.station \
             AND r.uuid = f.result_uuid WHERE r.station = $1 AND r.observation_uuid = ANY($2) \
             ORDER BY f.result_uuid, f.seq",
        )
        .bind(station)
        .bind(uuids)
        .fetch_all(&self.pool)
        .await
        .ctx("reading quality flags")?;
        let mut flags_of: HashMap<Uuid, Vec<QualityFlag>> = HashMap::new();
        for f in &flags {
            flags_of
                .entry(col(f, "result_uuid")?)
                .or_default()
                .push(flag_from_row(f)?);
        }
        // Readings and results by (observation, set), each list in its stored order.
        let mut readings: HashMap<(Uuid, u32), Vec<Reading>> = HashMap::new();
        for r in &self
            .rows_of("readings", station, uuids, "set_index, seq")
            .await?
        {
            readings
                .entry((col(r, "observation_uuid")?, uint(r, "set_index")?))
                .or_default()
                .push(reading_from(&Pg(r))?);
        }
        let mut results: HashMap<(Uuid, u32), Vec<CentralResult>> = HashMap::new();
        for r in &self
            .rows_of("results", station, uuids, "set_index, seq")
            .await?
        {
            let uuid: Uuid = col(r, "uuid")?;
            let flags = flags_of.remove(&uuid).unwrap_or_default();
            results
                .entry((col(r, "observation_uuid")?, uint(r, "set_index")?))
                .or_default()
                .push(CentralResult {
                    uuid,
                    station_row: col(r, "station_row")?,
                    seq: uint(r, "seq")?,
                    result: result_from(&Pg(r), flags)?,
                });
        }
        let mut out: HashMap<Uuid, Vec<CentralSet>> = HashMap::new();
        for s in &self.rows_of("sets", station, uuids, "set_index").await? {
            let observation: Uuid = col(s, "observation_uuid")?;
            let set_index = uint(s, "set_index")?;
            let key = (observation, set_index);
            out.entry(observation).or_default().push(CentralSet {
                set_index,
                station_row: col(s, "station_row")?,
                started_at: ts(s, "started_at")?,
                ended_at: ts(s, "ended_at")?,
                readings: readings.remove(&key).unwrap_or_default(),
                results: results.remove(&key).unwrap_or_default(),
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
