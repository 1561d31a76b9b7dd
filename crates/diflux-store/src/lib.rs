//! The station's SQLite database: every observation with its plan, raw readings, per-set
//! results, quality flags and the configuration and software version it ran with, and every
//! attempt that did not produce one.
//!
//! Crash safety rests on two rules. An observation is first recorded as `running`
//! ([`Store::begin_observation`]); everything it measured is then written together with the
//! change to `complete` in one transaction ([`Store::finish_observation`]). So after a crash
//! the database holds either the whole observation or a `running` row without readings,
//! which [`Store::recover`] (called at start-up) turns into an explicit `aborted` record.
//!
//! The schema lives in `migrations/` at the repository root, is compiled into the binary and
//! applied by [`Store::open`]. The database runs in WAL mode with `synchronous = FULL`.
//! Queries are plain runtime SQL; building needs no database.

mod error;
mod imports;
mod instrument;
mod integrity;
mod journal;
mod lock;
mod migrations;
mod open;
mod purpose;
mod rows;
mod stable_ids;
mod types;

// Lets the unit tests share the integration tests' fixtures, which name the crate.
#[cfg(test)]
extern crate self as diflux_store;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use jiff::Timestamp;
use sqlx::sqlite::{SqlitePool, SqliteRow};
use sqlx::{Sqlite, Transaction};

use error::{Ctx, Result};
pub use error::{OpenProblem, StoreError};
pub use imports::{Imported, content_key};
pub use instrument::AUTOMATIC;
pub use journal::{Applied, Backoff, Entry, Journal, Kept, Replayed, Saved};
pub use lock::{Holder, InstrumentLock, LockError, LockState, Role};
pub use migrations::{MIGRATIONS, migrator_of};
pub use open::{MAX_CONNECTIONS, PAGE_CACHE_KIB, StoreOptions};
pub use purpose::{Holdings, Purpose, check_purpose, holdings};
pub use rows::format_ts;
use rows::{
    col, finite, insert_reading, insert_result, opt_ts, parse_enum, parse_ts, reading_from_row,
    result_from_row, summary_from_row,
};
use stable_ids::attempt_from_row;
pub use stable_ids::{AttemptKey, ObservationKey, ResultKey};
pub use types::*;

macro_rules! summary_select {
    () => {
        "SELECT id, scheduled_at, trigger, attempt, started_at, ended_at, status, reason, \
         station, software_version, instrument_time_s, moves, config_text FROM observations"
    };
}

macro_rules! result_select {
    () => {
        "SELECT r.*, s.observation_id AS observation_id FROM results r \
         JOIN sets s ON s.id = r.set_id JOIN observations o ON o.id = s.observation_id"
    };
}

/// The reason recorded for every observation found `running` at start-up.
pub const RECOVERED_REASON: &str =
    "the daemon stopped during the observation (found running at start-up)";

/// Test-only fault injection inside [`Store::finish_observation`].
#[cfg(test)]
#[derive(Debug, Clone, Copy)]
pub(crate) enum Fault {
    /// Wait forever after this many readings, so a timeout drops the future mid-transaction.
    HangAfterReadings(usize),
    /// Kill the process (no destructors, no rollback) after this many readings.
    AbortAfterReadings(usize),
}

/// The station's open database, a pool of SQLite connections.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    path: PathBuf,
    options: StoreOptions,
    journal: Arc<Journal>,
    lock: Option<Arc<InstrumentLock>>,
    #[cfg(test)]
    fault: Option<Fault>,
}

impl Store {
    fn from_pool(pool: SqlitePool, path: &Path, options: StoreOptions) -> Store {
        Store {
            pool,
            path: path.to_path_buf(),
            options,
            journal: Arc::new(Journal::beside(path)),
            lock: None,
            #[cfg(test)]
            fault: None,
        }
    }

    /// Gives the store the instrument lock of its database, which makes this process the one
    /// that owns its running observations (see [`Store::recover`]); the lock is held for as
    /// long as the store or a clone of it lives. Refuses the lock of another database.
    pub fn holding(mut self, lock: InstrumentLock) -> Result<Store> {
        let ours = InstrumentLock::lock_file(&self.path);
        let same = |a: &Path, b: &Path| match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(a), Ok(b)) => a == b,
            _ => a == b,
        };
        if !same(&ours, lock.path()) {
            return Err(StoreError::NotHolder {
                path: self.path.clone(),
            });
        }
        self.lock = Some(Arc::new(lock));
        Ok(self)
    }

    /// Opens the database whose instrument lock `lock` is, as [`Store::open`] does, and holds
    /// the lock (see [`Store::holding`]): the store of the process that observes.
    pub async fn open_holding(lock: InstrumentLock) -> Result<Store> {
        Store::open(lock.database()).await?.holding(lock)
    }

    /// Returns the journal that keeps the writes this database refused.
    pub fn journal(&self) -> &Journal {
        &self.journal
    }

    /// Begins a write transaction that holds the write lock from its start (`BEGIN
    /// IMMEDIATE`). A deferred transaction that reads and then writes cannot wait for another
    /// writer: SQLite refuses its upgrade at once, whatever the busy timeout.
    async fn write_tx(&self, context: &'static str) -> Result<Transaction<'static, Sqlite>> {
        self.pool.begin_with("BEGIN IMMEDIATE").await.ctx(context)
    }

    /// Records what the daemon is doing (one row, replaced each time).
    pub async fn set_daemon_state(&self, s: &DaemonState) -> Result<()> {
        sqlx::query(
            "INSERT OR REPLACE INTO daemon_state (id, pid, software_version, started_at, \
             heartbeat_at, state, detail, next_run_at) VALUES (1, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(i64::from(s.pid))
        .bind(&s.software_version)
        .bind(format_ts(s.started_at))
        .bind(format_ts(s.heartbeat_at))
        .bind(&s.state)
        .bind(s.detail.as_deref())
        .bind(s.next_run_at.map(format_ts))
        .execute(&self.pool)
        .await
        .ctx("recording the daemon's state")?;
        Ok(())
    }

    /// What the daemon last reported about itself (`None` if it never ran on this database).
    pub async fn daemon_state(&self) -> Result<Option<DaemonState>> {
        let Some(r) = sqlx::query("SELECT * FROM daemon_state WHERE id = 1")
            .fetch_optional(&self.pool)
            .await
            .ctx("reading the daemon's state")?
        else {
            return Ok(None);
        };
        Ok(Some(DaemonState {
            pid: col::<i64>(&r, "pid")? as u32,
            software_version: col(&r, "software_version")?,
            started_at: parse_ts(col(&r, "started_at")?)?,
            heartbeat_at: parse_ts(col(&r, "heartbeat_at")?)?,
            state: col(&r, "state")?,
            detail: col(&r, "detail")?,
            next_run_at: opt_ts(col(&r, "next_run_at")?)?,
        }))
    }

    /// Returns the path of the database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Closes every connection of the pool. When the last connection to the database closes,
    /// SQLite checkpoints the write-ahead log, so nothing is left pending in it.
    pub async fn close(self) {
        self.pool.close().await;
    }

    /// Marks every observation still `running` as `aborted` (it was interrupted by a crash or
    /// kill) and records an aborted attempt for each; call once at start-up, before any
    /// observation begins. Returns the ids it changed.
    ///
    /// Only the holder of the instrument lock may ([`Store::holding`]): every process that
    /// observes holds it while its observation runs, so while this one holds it, the process
    /// of every `running` row is gone. A second process on the same database is refused the
    /// lock instead of destroying the first one's observation.
    pub async fn recover(&self, now: Timestamp) -> Result<Vec<ObservationId>> {
        if self.lock.is_none() {
            return Err(StoreError::NotHolder {
                path: self.path.clone(),
            });
        }
        let mut tx = self.write_tx("starting recovery").await?;
        let rows = sqlx::query(
            "SELECT id, scheduled_at FROM observations WHERE status = 'running' ORDER BY id",
        )
        .fetch_all(&mut *tx)
        .await
        .ctx("finding running observations")?;
        let mut ids = Vec::new();
        for row in rows {
            let id: i64 = col(&row, "id")?;
            let scheduled: Option<String> = col(&row, "scheduled_at")?;
            // Leftovers of a partial write cannot exist (one transaction), but an aborted
            // record must never carry readings, so make sure.
            sqlx::query("DELETE FROM sets WHERE observation_id = ?")
                .bind(id)
                .execute(&mut *tx)
                .await
                .ctx("clearing an interrupted observation")?;
            sqlx::query("UPDATE observations SET status = 'aborted', reason = ? WHERE id = ?")
                .bind(RECOVERED_REASON)
                .bind(id)
                .execute(&mut *tx)
                .await
                .ctx("marking an observation aborted")?;
            sqlx::query(
                "INSERT INTO attempts (scheduled_at, at, outcome, stage, reason, observation_id) \
                 VALUES (?, ?, 'aborted', 'observation', ?, ?)",
            )
            .bind(scheduled)
            .bind(format_ts(now))
            .bind(RECOVERED_REASON)
            .bind(id)
            .execute(&mut *tx)
            .await
            .ctx("recording an aborted attempt")?;
            ids.push(id);
        }
        tx.commit().await.ctx("committing recovery")?;
        Ok(ids)
    }

    /// Records the start of an observation as `running` and returns its id. Fails if another
    /// observation is running (there is one instrument).
    pub async fn begin_observation(&self, obs: &NewObservation) -> Result<ObservationId> {
        let mut tx = self.write_tx("starting an observation record").await?;
        let running: Option<i64> =
            sqlx::query_scalar("SELECT id FROM observations WHERE status = 'running'")
                .fetch_optional(&mut *tx)
                .await
                .ctx("looking for a running observation")?;
        if let Some(other) = running {
            return Err(StoreError::AlreadyRunning(other));
        }
        let context = "recording the start of an observation";
        let id = Self::insert_begun(&mut tx, obs, Status::Running, context).await?;
        tx.commit()
            .await
            .ctx("committing the start of an observation")?;
        Ok(id)
    }

    /// Inserts the row of a begun observation, in state `status`, inside the caller's
    /// transaction and returns its id; `context` names the write in an error.
    pub(crate) async fn insert_begun(
        tx: &mut Transaction<'_, Sqlite>,
        obs: &NewObservation,
        status: Status,
        context: &'static str,
    ) -> Result<ObservationId> {
        Ok(sqlx::query(
            "INSERT INTO observations (scheduled_at, trigger, attempt, started_at, status, \
             station, config_text, software_version) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(obs.scheduled_at.map(format_ts))
        .bind(obs.trigger.as_str())
        .bind(i64::from(obs.attempt.max(1)))
        .bind(format_ts(obs.started_at))
        .bind(status.as_str())
        .bind(&obs.station)
        .bind(&obs.config_text)
        .bind(&obs.software_version)
        .execute(&mut **tx)
        .await
        .ctx(context)?
        .last_insert_rowid())
    }

    pub(crate) async fn status_of(
        tx: &mut Transaction<'_, Sqlite>,
        id: ObservationId,
    ) -> Result<Status> {
        let row = sqlx::query("SELECT status FROM observations WHERE id = ?")
            .bind(id)
            .fetch_optional(&mut **tx)
            .await
            .ctx("reading an observation's state")?
            .ok_or(StoreError::NoSuchObservation(id))?;
        parse_enum("status", col::<&str>(&row, "status")?, Status::parse)
    }

    /// Writes a finished observation (plan, sets, readings, results, flags) and marks it
    /// `complete`, all in one transaction: on any error, or if the task is cancelled or the
    /// process dies, nothing of it is stored and the observation stays `running`.
    pub async fn finish_observation(
        &self,
        id: ObservationId,
        obs: &CompletedObservation,
    ) -> Result<()> {
        let mut tx = self.write_tx("starting to store an observation").await?;
        let status = Self::status_of(&mut tx, id).await?;
        if status != Status::Running {
            return Err(StoreError::NotRunning { id, status });
        }
        self.write_completed(&mut tx, id, obs).await?;
        tx.commit().await.ctx("committing the observation")?;
        Ok(())
    }

    /// Writes the plan, sets, readings and results of the running observation `id` and marks
    /// it complete, inside the caller's transaction.
    pub(crate) async fn write_completed(
        &self,
        tx: &mut Transaction<'_, Sqlite>,
        id: ObservationId,
        obs: &CompletedObservation,
    ) -> Result<()> {
        self.write_contents(tx, id, obs).await?;
        let done = sqlx::query(
            "UPDATE observations SET status = 'complete', ended_at = ?, instrument_time_s = ?, \
             moves = ? WHERE id = ? AND status = 'running'",
        )
        .bind(format_ts(obs.ended_at))
        .bind(finite("instrument_time_s", obs.instrument_time_s)?)
        .bind(i64::from(obs.moves))
        .bind(id)
        .execute(&mut **tx)
        .await
        .ctx("marking the observation complete")?;
        if done.rows_affected() != 1 {
            let status = Self::status_of(tx, id).await?;
            return Err(StoreError::NotRunning { id, status });
        }
        Ok(())
    }

    /// Inserts a whole finished observation, its row complete from the start, inside the
    /// caller's transaction, and returns its id. It is never `running`, so it neither waits
    /// for nor disturbs an observation that is (imports, and writes kept for a database that
    /// lost their row).
    pub(crate) async fn insert_finished(
        &self,
        tx: &mut Transaction<'_, Sqlite>,
        began: &NewObservation,
        obs: &CompletedObservation,
    ) -> Result<ObservationId> {
        let id = sqlx::query(
            "INSERT INTO observations (scheduled_at, trigger, attempt, started_at, ended_at, \
             status, station, config_text, software_version, instrument_time_s, moves) \
             VALUES (?, ?, ?, ?, ?, 'complete', ?, ?, ?, ?, ?)",
        )
        .bind(began.scheduled_at.map(format_ts))
        .bind(began.trigger.as_str())
        .bind(i64::from(began.attempt.max(1)))
        .bind(format_ts(began.started_at))
        .bind(format_ts(obs.ended_at))
        .bind(&began.station)
        .bind(&began.config_text)
        .bind(&began.software_version)
        .bind(finite("instrument_time_s", obs.instrument_time_s)?)
        .bind(i64::from(obs.moves))
        .execute(&mut **tx)
        .await
        .ctx("recording a finished observation")?
        .last_insert_rowid();
        self.write_contents(tx, id, obs).await?;
        Ok(id)
    }

    /// Writes the plan, sets, readings and results of observation `id`, inside the caller's
    /// transaction.
    async fn write_contents(
        &self,
        tx: &mut Transaction<'_, Sqlite>,
        id: ObservationId,
        obs: &CompletedObservation,
    ) -> Result<()> {
        let p = &obs.plan;
        sqlx::query(
            "INSERT INTO plans (observation_id, basis, predicted_d_rad, predicted_i_rad, sets, \
             readings_per_position) VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(p.basis.as_str())
        .bind(finite("plan.predicted_d_rad", p.predicted_d_rad)?)
        .bind(finite("plan.predicted_i_rad", p.predicted_i_rad)?)
        .bind(i64::from(p.sets))
        .bind(i64::from(p.readings_per_position))
        .execute(&mut **tx)
        .await
        .ctx("storing the plan")?;
        for (seq, pos) in p.positions.iter().enumerate() {
            sqlx::query(
                "INSERT INTO plan_positions (observation_id, set_index, seq, position, phi_rad, \
                 beta_rad) VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(id)
            .bind(i64::from(pos.set_index))
            .bind(seq as i64)
            .bind(&pos.position)
            .bind(finite("planned phi", pos.phi_rad)?)
            .bind(finite("planned beta", pos.beta_rad)?)
            .execute(&mut **tx)
            .await
            .ctx("storing the planned positions")?;
        }
        let mut written = 0usize;
        for set in &obs.sets {
            let set_id = sqlx::query(
                "INSERT INTO sets (observation_id, set_index, started_at, ended_at) \
                 VALUES (?, ?, ?, ?)",
            )
            .bind(id)
            .bind(i64::from(set.set_index))
            .bind(format_ts(set.started_at))
            .bind(format_ts(set.ended_at))
            .execute(&mut **tx)
            .await
            .ctx("storing a set")?
            .last_insert_rowid();
            for (seq, r) in set.readings.iter().enumerate() {
                insert_reading(tx, set_id, seq, r).await?;
                written += 1;
                #[cfg(test)]
                match self.fault {
                    Some(Fault::HangAfterReadings(n)) if n == written => {
                        std::future::pending::<()>().await
                    }
                    Some(Fault::AbortAfterReadings(n)) if n == written => std::process::abort(),
                    _ => {}
                }
            }
            for res in &set.results {
                insert_result(tx, set_id, res).await?;
            }
        }
        let _ = written;
        Ok(())
    }

    async fn end_unsuccessfully(
        &self,
        id: ObservationId,
        at: Timestamp,
        outcome: Outcome,
        stage: &str,
        reason: &str,
    ) -> Result<()> {
        let mut tx = self.write_tx("starting to end an observation").await?;
        let current = Self::status_of(&mut tx, id).await?;
        if current != Status::Running {
            return Err(StoreError::NotRunning {
                id,
                status: current,
            });
        }
        Self::write_end(&mut tx, id, at, outcome, stage, reason).await?;
        tx.commit()
            .await
            .ctx("committing the end of an observation")?;
        Ok(())
    }

    /// Marks the running observation `id` failed or aborted and records the attempt, inside
    /// the caller's transaction.
    pub(crate) async fn write_end(
        tx: &mut Transaction<'_, Sqlite>,
        id: ObservationId,
        at: Timestamp,
        outcome: Outcome,
        stage: &str,
        reason: &str,
    ) -> Result<()> {
        let status = match outcome {
            Outcome::Failed => Status::Failed,
            _ => Status::Aborted,
        };
        let row = sqlx::query(
            "UPDATE observations SET status = ?, ended_at = ?, reason = ? WHERE id = ? \
             RETURNING scheduled_at",
        )
        .bind(status.as_str())
        .bind(format_ts(at))
        .bind(reason)
        .bind(id)
        .fetch_one(&mut **tx)
        .await
        .ctx("ending an observation")?;
        let scheduled: Option<String> = col(&row, "scheduled_at")?;
        sqlx::query(
            "INSERT INTO attempts (scheduled_at, at, outcome, stage, reason, observation_id) \
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(scheduled)
        .bind(format_ts(at))
        .bind(outcome.as_str())
        .bind(stage)
        .bind(reason)
        .bind(id)
        .execute(&mut **tx)
        .await
        .ctx("recording the attempt")?;
        Ok(())
    }

    /// Marks a running observation `failed` (a device, data or reduction problem at `stage`)
    /// and records the failed attempt; nothing it measured is kept.
    pub async fn fail_observation(
        &self,
        id: ObservationId,
        at: Timestamp,
        stage: &str,
        reason: &str,
    ) -> Result<()> {
        self.end_unsuccessfully(id, at, Outcome::Failed, stage, reason)
            .await
    }

    /// Marks a running observation `aborted` (e.g. SIGTERM: parked and stopped) and records
    /// the aborted attempt; nothing it measured is kept.
    pub async fn abort_observation(
        &self,
        id: ObservationId,
        at: Timestamp,
        stage: &str,
        reason: &str,
    ) -> Result<()> {
        self.end_unsuccessfully(id, at, Outcome::Aborted, stage, reason)
            .await
    }

    /// Records an attempt that started no observation (bad config, failed pre-check, skipped
    /// or postponed run). Returns its id.
    pub async fn record_attempt(&self, a: &Attempt) -> Result<i64> {
        let mut tx = self.write_tx("starting to record an attempt").await?;
        let id = Self::insert_attempt(&mut tx, a).await?;
        tx.commit().await.ctx("committing an attempt")?;
        Ok(id)
    }

    /// Inserts an attempt inside the caller's transaction and returns its id.
    pub(crate) async fn insert_attempt(
        tx: &mut Transaction<'_, Sqlite>,
        a: &Attempt,
    ) -> Result<i64> {
        Ok(sqlx::query(
            "INSERT INTO attempts (scheduled_at, at, outcome, stage, reason, observation_id) \
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(a.scheduled_at.map(format_ts))
        .bind(format_ts(a.at))
        .bind(a.outcome.as_str())
        .bind(&a.stage)
        .bind(&a.reason)
        .bind(a.observation_id)
        .execute(&mut **tx)
        .await
        .ctx("recording an attempt")?
        .last_insert_rowid())
    }

    /// Returns the attempts made in `[from, to)`, oldest first.
    pub async fn attempts_between(&self, from: Timestamp, to: Timestamp) -> Result<Vec<Attempt>> {
        let rows = sqlx::query(
            "SELECT scheduled_at, at, outcome, stage, reason, observation_id FROM attempts \
             WHERE at >= ? AND at < ? ORDER BY at, id",
        )
        .bind(format_ts(from))
        .bind(format_ts(to))
        .fetch_all(&self.pool)
        .await
        .ctx("listing attempts")?;
        rows.iter().map(attempt_from_row).collect()
    }

    /// Returns the latest scheduled time the daemon dealt with in any way (an observation of
    /// any state, or an attempt): the `last_handled` of the missed-run policy.
    pub async fn last_handled_schedule(&self) -> Result<Option<Timestamp>> {
        let row = sqlx::query(
            "SELECT max(t) AS t FROM (SELECT max(scheduled_at) AS t FROM observations \
             UNION ALL SELECT max(scheduled_at) FROM attempts)",
        )
        .fetch_one(&self.pool)
        .await
        .ctx("finding the last handled scheduled run")?;
        opt_ts(col(&row, "t")?)
    }

    /// Returns the observations that started in `[from, to)`, oldest first.
    pub async fn observations_between(
        &self,
        from: Timestamp,
        to: Timestamp,
    ) -> Result<Vec<ObservationSummary>> {
        let rows = sqlx::query(concat!(
            summary_select!(),
            " WHERE started_at >= ? AND started_at < ? ORDER BY started_at, id"
        ))
        .bind(format_ts(from))
        .bind(format_ts(to))
        .fetch_all(&self.pool)
        .await
        .ctx("listing observations")?;
        rows.iter().map(summary_from_row).collect()
    }

    /// Returns the most recently started observation, whatever its state.
    pub async fn last_observation(&self) -> Result<Option<ObservationSummary>> {
        let row = sqlx::query(concat!(
            summary_select!(),
            " ORDER BY started_at DESC, id DESC LIMIT 1"
        ))
        .fetch_optional(&self.pool)
        .await
        .ctx("finding the last observation")?;
        row.as_ref().map(summary_from_row).transpose()
    }

    /// Returns the current result (the newest of its set) of the most recent set of a complete
    /// observation whose current result has no `bad` flag: the baseline the next observation
    /// predicts its null from.
    pub async fn last_good_result(&self) -> Result<Option<StoredResult>> {
        let rows = sqlx::query(concat!(
            result_select!(),
            " WHERE r.id IN (SELECT max(id) FROM results GROUP BY set_id) \
             AND NOT EXISTS (SELECT 1 FROM quality_flags q WHERE q.result_id = r.id \
             AND q.severity = 'bad') AND o.status = 'complete' \
             ORDER BY r.reference_time DESC, r.id DESC LIMIT 1"
        ))
        .fetch_all(&self.pool)
        .await
        .ctx("finding the last good result")?;
        let mut out = self.results_from_rows(&rows).await?;
        Ok(out.pop())
    }

    /// Returns a whole observation: its row, configuration and plan, and its sets with their
    /// readings and all results; `None` if no observation has this id.
    pub async fn observation(&self, id: ObservationId) -> Result<Option<ObservationRecord>> {
        let Some(row) = sqlx::query(concat!(summary_select!(), " WHERE id = ?"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .ctx("reading an observation")?
        else {
            return Ok(None);
        };
        let summary = summary_from_row(&row)?;
        let config_text: String = col(&row, "config_text")?;
        let plan = self.plan(id).await?;
        let sets = self.sets(id).await?;
        Ok(Some(ObservationRecord {
            summary,
            config_text,
            plan,
            sets,
        }))
    }

    async fn plan(&self, id: ObservationId) -> Result<Option<Plan>> {
        let Some(p) = sqlx::query("SELECT * FROM plans WHERE observation_id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .ctx("reading a plan")?
        else {
            return Ok(None);
        };
        let rows = sqlx::query(
            "SELECT * FROM plan_positions WHERE observation_id = ? ORDER BY set_index, seq",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await
        .ctx("reading planned positions")?;
        let positions = rows
            .iter()
            .map(|r| {
                Ok(PlannedPosition {
                    set_index: col::<i64>(r, "set_index")? as u32,
                    position: col(r, "position")?,
                    phi_rad: col(r, "phi_rad")?,
                    beta_rad: col(r, "beta_rad")?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Some(Plan {
            basis: parse_enum("plan basis", col(&p, "basis")?, PlanBasis::parse)?,
            predicted_d_rad: col(&p, "predicted_d_rad")?,
            predicted_i_rad: col(&p, "predicted_i_rad")?,
            sets: col::<i64>(&p, "sets")? as u32,
            readings_per_position: col::<i64>(&p, "readings_per_position")? as u32,
            positions,
        }))
    }

    /// Returns the sets of an observation with their raw readings and all results (for
    /// reprocessing).
    pub async fn sets(&self, observation_id: ObservationId) -> Result<Vec<StoredSet>> {
        let set_rows =
            sqlx::query("SELECT * FROM sets WHERE observation_id = ? ORDER BY set_index")
                .bind(observation_id)
                .fetch_all(&self.pool)
                .await
                .ctx("reading sets")?;
        let mut out = Vec::with_capacity(set_rows.len());
        for s in &set_rows {
            let set_id: i64 = col(s, "id")?;
            let readings = sqlx::query("SELECT * FROM readings WHERE set_id = ? ORDER BY seq")
                .bind(set_id)
                .fetch_all(&self.pool)
                .await
                .ctx("reading raw readings")?
                .iter()
                .map(reading_from_row)
                .collect::<Result<Vec<_>>>()?;
            let results = self.results_for_set(set_id).await?;
            out.push(StoredSet {
                id: set_id,
                set_index: col::<i64>(s, "set_index")? as u32,
                started_at: parse_ts(col(s, "started_at")?)?,
                ended_at: parse_ts(col(s, "ended_at")?)?,
                readings,
                results,
            });
        }
        Ok(out)
    }

    /// Returns every result of a set, oldest first (the last is current).
    pub async fn results_for_set(&self, set_id: i64) -> Result<Vec<StoredResult>> {
        let rows = sqlx::query(concat!(
            result_select!(),
            " WHERE r.set_id = ? ORDER BY r.id"
        ))
        .bind(set_id)
        .fetch_all(&self.pool)
        .await
        .ctx("reading results")?;
        self.results_from_rows(&rows).await
    }

    /// Adds a result to an existing set (reprocessing with a newer algorithm) and returns the
    /// new result's id. Earlier results are kept; a second result of the same method and
    /// algorithm version is refused.
    pub async fn add_result(&self, set_id: i64, result: &SetResult) -> Result<i64> {
        let mut tx = self.write_tx("starting to add a result").await?;
        let exists = sqlx::query("SELECT 1 FROM sets WHERE id = ?")
            .bind(set_id)
            .fetch_optional(&mut *tx)
            .await
            .ctx("finding the set")?;
        if exists.is_none() {
            return Err(StoreError::NoSuchSet(set_id));
        }
        let dup = sqlx::query(
            "SELECT 1 FROM results WHERE set_id = ? AND method = ? AND algorithm_version = ?",
        )
        .bind(set_id)
        .bind(&result.method)
        .bind(&result.algorithm_version)
        .fetch_optional(&mut *tx)
        .await
        .ctx("checking for an existing result")?;
        if dup.is_some() {
            return Err(StoreError::DuplicateResult {
                set_id,
                method: result.method.clone(),
                version: result.algorithm_version.clone(),
            });
        }
        let id = insert_result(&mut tx, set_id, result).await?;
        tx.commit().await.ctx("committing a result")?;
        Ok(id)
    }

    async fn results_from_rows(&self, rows: &[SqliteRow]) -> Result<Vec<StoredResult>> {
        let mut out = Vec::with_capacity(rows.len());
        for r in rows {
            let id: i64 = col(r, "id")?;
            let flags = sqlx::query("SELECT * FROM quality_flags WHERE result_id = ? ORDER BY id")
                .bind(id)
                .fetch_all(&self.pool)
                .await
                .ctx("reading quality flags")?
                .iter()
                .map(|f| {
                    Ok(QualityFlag {
                        code: col(f, "code")?,
                        severity: parse_enum("severity", col(f, "severity")?, Severity::parse)?,
                        message: col(f, "message")?,
                        value: col(f, "value")?,
                        limit: col(f, "limit_value")?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            out.push(StoredResult {
                id,
                set_id: col(r, "set_id")?,
                observation_id: col(r, "observation_id")?,
                result: result_from_row(r, flags)?,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod crash_tests;
