//! Values to and from the database's rows: instants as text, checked numbers, and the
//! readings, results and observation summaries column by column.

use std::collections::HashMap;
use std::str::FromStr;

use jiff::Timestamp;
use sqlx::sqlite::SqliteRow;
use sqlx::{Row, Sqlite, Transaction};

use crate::error::{Ctx, Result};
use crate::{
    Baselines, ColumnError, Columns, ObservationId, ObservationRecord, ObservationSummary, Plan,
    QualityFlag, Reading, SetResult, Store, StoreError, StoredResult, StoredSet, flag_from,
    plan_from, planned_position_from, reading_from, result_from, summary_from,
};

/// Formats an instant as the database stores it: UTC with six fractional digits, so that the
/// order of the texts is the order of the times.
pub fn format_ts(t: Timestamp) -> String {
    jiff::fmt::temporal::DateTimePrinter::new()
        .precision(Some(6))
        .timestamp_to_string(&t)
}

pub(crate) fn parse_ts(s: &str) -> Result<Timestamp> {
    Timestamp::from_str(s).map_err(|e| StoreError::Corrupt(format!("instant {s:?}: {e}")))
}

pub(crate) fn opt_ts(s: Option<String>) -> Result<Option<Timestamp>> {
    s.as_deref().map(parse_ts).transpose()
}

pub(crate) fn finite(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(StoreError::Invalid(format!("{what} = {v}")))
    }
}

pub(crate) fn finite_opt(what: &str, v: Option<f64>) -> Result<Option<f64>> {
    v.map(|v| finite(what, v)).transpose()
}

/// Reads one column, turning a missing or mistyped value into [`StoreError::Corrupt`].
pub(crate) fn col<'r, T>(r: &'r SqliteRow, name: &str) -> Result<T>
where
    T: sqlx::Decode<'r, Sqlite> + sqlx::Type<Sqlite>,
{
    r.try_get(name)
        .map_err(|e| StoreError::Corrupt(format!("column {name}: {e}")))
}

pub(crate) fn parse_enum<T>(what: &str, s: &str, f: fn(&str) -> Option<T>) -> Result<T> {
    f(s).ok_or_else(|| StoreError::Corrupt(format!("{what} {s:?}")))
}

/// The station database's rows as [`Columns`]: instants are text, integers 64 bits wide.
impl Columns for SqliteRow {
    fn real(&self, column: &str) -> std::result::Result<Option<f64>, ColumnError> {
        get(self, column)
    }

    fn integer(&self, column: &str) -> std::result::Result<Option<i64>, ColumnError> {
        get(self, column)
    }

    fn text(&self, column: &str) -> std::result::Result<Option<String>, ColumnError> {
        get(self, column)
    }

    fn boolean(&self, column: &str) -> std::result::Result<Option<bool>, ColumnError> {
        get(self, column)
    }

    fn instant(&self, column: &str) -> std::result::Result<Option<Timestamp>, ColumnError> {
        get::<Option<String>>(self, column)?
            .map(|s| {
                Timestamp::from_str(&s)
                    .map_err(|e| ColumnError::new(column, format!("instant {s:?}: {e}")))
            })
            .transpose()
    }
}

fn get<'r, T>(r: &'r SqliteRow, column: &str) -> std::result::Result<T, ColumnError>
where
    T: sqlx::Decode<'r, Sqlite> + sqlx::Type<Sqlite>,
{
    r.try_get(column).map_err(|e| ColumnError::new(column, e))
}

impl From<ColumnError> for StoreError {
    fn from(e: ColumnError) -> StoreError {
        StoreError::Corrupt(e.to_string())
    }
}

pub(crate) fn summary_from_row(r: &SqliteRow) -> Result<ObservationSummary> {
    Ok(summary_from(r, "id")?)
}

pub(crate) async fn insert_reading(
    tx: &mut Transaction<'_, Sqlite>,
    set_id: i64,
    seq: usize,
    r: &Reading,
) -> Result<()> {
    let what = |f: &str| format!("reading {} {f}", r.position);
    sqlx::query(
        "INSERT INTO readings (set_id, seq, position, kind, started_at, ended_at, phi_rad, \
         beta_rad, fluxgate_mean_nt, fluxgate_std_nt, fluxgate_n, dip_along_rad, dip_across_rad, \
         inclinometer_reads, tilt_a_rad, tilt_b_rad, var_orientation, var_h_x_nt, var_e_y_nt, \
         var_z_nt, scalar_f_nt, repointed, detail) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(set_id)
    .bind(seq as i64)
    .bind(&r.position)
    .bind(r.kind.as_str())
    .bind(format_ts(r.started_at))
    .bind(format_ts(r.ended_at))
    .bind(finite(&what("phi"), r.phi_rad)?)
    .bind(finite(&what("beta"), r.beta_rad)?)
    .bind(finite_opt(
        &what("fluxgate mean"),
        r.fluxgate.map(|f| f.mean_nt),
    )?)
    .bind(finite_opt(
        &what("fluxgate std"),
        r.fluxgate.map(|f| f.std_nt),
    )?)
    .bind(r.fluxgate.map(|f| i64::from(f.n)))
    .bind(finite_opt(&what("dip along"), r.dip_along_rad)?)
    .bind(finite_opt(&what("dip across"), r.dip_across_rad)?)
    .bind(r.inclinometer_reads.map(i64::from))
    .bind(finite_opt(&what("tilt A"), r.tilt_rad.map(|t| t.0))?)
    .bind(finite_opt(&what("tilt B"), r.tilt_rad.map(|t| t.1))?)
    .bind(r.variometer.map(|v| v.orientation.as_str()))
    .bind(finite_opt(
        &what("variometer"),
        r.variometer.map(|v| v.h_x_nt),
    )?)
    .bind(finite_opt(
        &what("variometer"),
        r.variometer.map(|v| v.e_y_nt),
    )?)
    .bind(finite_opt(
        &what("variometer"),
        r.variometer.map(|v| v.z_nt),
    )?)
    .bind(finite_opt(&what("scalar F"), r.scalar_f_nt)?)
    .bind(r.repointed)
    .bind(r.detail.as_deref())
    .execute(&mut **tx)
    .await
    .ctx("storing a reading")?;
    Ok(())
}

pub(crate) fn reading_from_row(r: &SqliteRow) -> Result<Reading> {
    Ok(reading_from(r)?)
}

pub(crate) async fn insert_result(
    tx: &mut Transaction<'_, Sqlite>,
    set_id: i64,
    res: &SetResult,
) -> Result<i64> {
    let (orientation, bh, bd, bx, by, bz) = match res.baselines {
        Baselines::Hez { h_nt, d_rad, z_nt } => ("HEZ", Some(h_nt), Some(d_rad), None, None, z_nt),
        Baselines::Xyz { x_nt, y_nt, z_nt } => ("XYZ", None, None, Some(x_nt), Some(y_nt), z_nt),
    };
    let id = sqlx::query(
        "INSERT INTO results (set_id, method, algorithm_version, computed_at, reference_time, \
         d_rad, i_rad, f_nt, h_nt, z_nt, orientation, baseline_h_nt, baseline_d_rad, \
         baseline_x_nt, baseline_y_nt, baseline_z_nt, baseline_f_nt, s0_nt, delta_h_nt, \
         epsilon_z_nt, s0_d_nt, s0_i_nt, epsilon_z_d_nt, epsilon_z_i_nt, residual_rms_nt, \
         tilt_a_rad, tilt_b_rad, sigma_d_rad, sigma_i_rad, sigma_s0_nt, sigma_delta_h_nt, \
         sigma_epsilon_z_nt, fluxgate_scale, sigma_fluxgate_scale) VALUES (?, ?, ?, ?, ?, ?, ?, \
         ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(set_id)
    .bind(&res.method)
    .bind(&res.algorithm_version)
    .bind(format_ts(res.computed_at))
    .bind(format_ts(res.reference_time))
    .bind(finite("D", res.d_rad)?)
    .bind(finite("I", res.i_rad)?)
    .bind(finite("F", res.f_nt)?)
    .bind(finite("H", res.h_nt)?)
    .bind(finite("Z", res.z_nt)?)
    .bind(orientation)
    .bind(finite_opt("baseline H0", bh)?)
    .bind(finite_opt("baseline D0", bd)?)
    .bind(finite_opt("baseline X0", bx)?)
    .bind(finite_opt("baseline Y0", by)?)
    .bind(finite("baseline Z0", bz)?)
    .bind(finite_opt("scalar baseline", res.baseline_f_nt)?)
    .bind(finite_opt("S0", res.s0_nt)?)
    .bind(finite_opt("delta H", res.delta_h_nt)?)
    .bind(finite_opt("epsilon Z", res.epsilon_z_nt)?)
    .bind(finite_opt("S0 (D half)", res.s0_d_nt)?)
    .bind(finite_opt("S0 (I half)", res.s0_i_nt)?)
    .bind(finite_opt("epsilon Z (D half)", res.epsilon_z_d_nt)?)
    .bind(finite_opt("epsilon Z (I half)", res.epsilon_z_i_nt)?)
    .bind(finite_opt("residual RMS", res.residual_rms_nt)?)
    .bind(finite_opt("tilt A", res.tilt_rad.map(|t| t.0))?)
    .bind(finite_opt("tilt B", res.tilt_rad.map(|t| t.1))?)
    .bind(finite_opt("sigma D", res.sigma_d_rad)?)
    .bind(finite_opt("sigma I", res.sigma_i_rad)?)
    .bind(finite_opt("sigma S0", res.sigma_s0_nt)?)
    .bind(finite_opt("sigma delta H", res.sigma_delta_h_nt)?)
    .bind(finite_opt("sigma epsilon Z", res.sigma_epsilon_z_nt)?)
    .bind(finite_opt("fluxgate scale", res.fluxgate_scale)?)
    .bind(finite_opt(
        "sigma fluxgate scale",
        res.sigma_fluxgate_scale,
    )?)
    .execute(&mut **tx)
    .await
    .ctx("storing a result")?
    .last_insert_rowid();
    for f in &res.flags {
        sqlx::query(
            "INSERT INTO quality_flags (result_id, code, severity, message, value, limit_value) \
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(&f.code)
        .bind(f.severity.as_str())
        .bind(&f.message)
        .bind(f.value)
        .bind(f.limit)
        .execute(&mut **tx)
        .await
        .ctx("storing a quality flag")?;
    }
    Ok(id)
}

pub(crate) fn result_from_row(r: &SqliteRow, flags: Vec<QualityFlag>) -> Result<SetResult> {
    Ok(result_from(r, flags)?)
}

/// The rows of `sql` for the observations whose ids are the JSON array bound to its one
/// parameter.
async fn rows_of(
    store: &Store,
    sql: &'static str,
    ids: &str,
    context: &'static str,
) -> Result<Vec<SqliteRow>> {
    sqlx::query(sql)
        .bind(ids)
        .fetch_all(&store.pool)
        .await
        .ctx(context)
}

/// The rows of one kind of several observations, by the id their rows are grouped under.
fn grouped<T>(
    rows: &[SqliteRow],
    key: &str,
    mut make: impl FnMut(&SqliteRow) -> Result<T>,
) -> Result<HashMap<i64, Vec<T>>> {
    let mut out: HashMap<i64, Vec<T>> = HashMap::new();
    for r in rows {
        out.entry(col(r, key)?).or_default().push(make(r)?);
    }
    Ok(out)
}

impl Store {
    /// Returns the observations `ids`, each whole as [`Store::observation`] returns it, in
    /// the order of `ids`; an id with no observation is left out. Each table is read once for
    /// all of them, which is what a batch of the central store's sync needs.
    pub async fn observations_whole(
        &self,
        ids: &[ObservationId],
    ) -> Result<Vec<ObservationRecord>> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let list = format!(
            "[{}]",
            ids.iter().map(i64::to_string).collect::<Vec<_>>().join(",")
        );
        let list = list.as_str();
        let summaries = rows_of(
            self,
            "SELECT id, scheduled_at, trigger, attempt, started_at, ended_at, status, reason, \
             station, software_version, instrument_time_s, moves, config_text FROM observations \
             WHERE id IN (SELECT value FROM json_each(?))",
            list,
            "reading observations",
        )
        .await?;
        let mut plans = self.plans_of(list).await?;
        let mut sets = self.sets_of(list).await?;
        let mut by_id = HashMap::new();
        for row in &summaries {
            let summary = summary_from_row(row)?;
            let id = summary.id;
            let record = ObservationRecord {
                config_text: col(row, "config_text")?,
                plan: plans.remove(&id),
                sets: sets.remove(&id).unwrap_or_default(),
                summary,
            };
            by_id.insert(id, record);
        }
        Ok(ids.iter().filter_map(|id| by_id.remove(id)).collect())
    }

    /// The plans of the observations of the JSON array `list`, by observation.
    async fn plans_of(&self, list: &str) -> Result<HashMap<ObservationId, Plan>> {
        let positions = rows_of(
            self,
            "SELECT * FROM plan_positions WHERE observation_id IN (SELECT value FROM json_each(?)) \
             ORDER BY observation_id, set_index, seq",
            list,
            "reading planned positions",
        )
        .await?;
        let mut positions = grouped(&positions, "observation_id", |r| {
            Ok(planned_position_from(r)?)
        })?;
        let plans = rows_of(
            self,
            "SELECT * FROM plans WHERE observation_id IN (SELECT value FROM json_each(?))",
            list,
            "reading plans",
        )
        .await?;
        let mut out = HashMap::new();
        for p in &plans {
            let id: ObservationId = col(p, "observation_id")?;
            let positions = positions.remove(&id).unwrap_or_default();
            out.insert(id, plan_from(p, positions)?);
        }
        Ok(out)
    }

    /// The sets of the observations of the JSON array `list` with their readings and
    /// results, by observation.
    async fn sets_of(&self, list: &str) -> Result<HashMap<ObservationId, Vec<StoredSet>>> {
        let results = rows_of(
            self,
            "SELECT r.*, s.observation_id AS observation_id FROM results r \
             JOIN sets s ON s.id = r.set_id \
             WHERE s.observation_id IN (SELECT value FROM json_each(?)) ORDER BY r.id",
            list,
            "reading results",
        )
        .await?;
        // A result and its flags are written in one transaction: the flags read after the
        // results are all those of the results read.
        let flags = rows_of(
            self,
            "SELECT f.* FROM quality_flags f JOIN results r ON r.id = f.result_id \
             JOIN sets s ON s.id = r.set_id \
             WHERE s.observation_id IN (SELECT value FROM json_each(?)) ORDER BY f.id",
            list,
            "reading quality flags",
        )
        .await?;
        let mut flags = grouped(&flags, "result_id", |f| Ok(flag_from(f)?))?;
        let mut results = grouped(&results, "set_id", |r| {
            let id: i64 = col(r, "id")?;
            Ok(StoredResult {
                id,
                set_id: col(r, "set_id")?,
                observation_id: col(r, "observation_id")?,
                result: result_from_row(r, flags.remove(&id).unwrap_or_default())?,
            })
        })?;
        let readings = rows_of(
            self,
            "SELECT r.* FROM readings r JOIN sets s ON s.id = r.set_id \
             WHERE s.observation_id IN (SELECT value FROM json_each(?)) ORDER BY r.set_id, r.seq",
            list,
            "reading raw readings",
        )
        .await?;
        let mut readings = grouped(&readings, "set_id", reading_from_row)?;
        let sets = rows_of(
            self,
            "SELECT * FROM sets WHERE observation_id IN (SELECT value FROM json_each(?)) \
             ORDER BY observation_id, set_index",
            list,
            "reading sets",
        )
        .await?;
        grouped(&sets, "observation_id", |s| {
            let id: i64 = col(s, "id")?;
            Ok(StoredSet {
                id,
                set_index: col::<i64>(s, "set_index")? as u32,
                started_at: parse_ts(col(s, "started_at")?)?,
                ended_at: parse_ts(col(s, "ended_at")?)?,
                readings: readings.remove(&id).unwrap_or_default(),
                results: results.remove(&id).unwrap_or_default(),
            })
        })
    }
}
