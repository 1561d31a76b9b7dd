//! The stable ids of observations, results and attempts (schema version 5): UUIDs that name
//! the station's rows wherever they are copied, such as the network's central store, without
//! SQLite's row numbers.

use jiff::Timestamp;
use sqlx::sqlite::SqliteRow;

use crate::rows::{col, opt_ts, parse_enum, parse_ts};
use crate::{Attempt, Ctx, ObservationId, Outcome, Result, Status, Store};

/// An observation's row number, stable id and state, which is what a copy elsewhere needs to
/// decide whether to send it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationKey {
    /// Row number in this database.
    pub id: ObservationId,
    /// The observation's UUID.
    pub uuid: String,
    /// Its state: only an observation that is no longer running is final.
    pub status: Status,
    /// When it started.
    pub started_at: Timestamp,
    /// The instrument that made it (`automatic`, `manual`).
    pub instrument: String,
}

/// A result's row number, stable id and the set it belongs to.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultKey {
    /// Row number of the result in this database.
    pub id: i64,
    /// The result's UUID.
    pub uuid: String,
    /// Row number of its set.
    pub set_id: i64,
    /// Row number of its observation.
    pub observation_id: ObservationId,
    /// Index of its set within the observation.
    pub set_index: u32,
    /// When it was computed (a reprocess computes results later than the observation).
    pub computed_at: Timestamp,
}

/// An attempt with its stable id and the stable id of its observation, when it has one.
#[derive(Debug, Clone, PartialEq)]
pub struct AttemptKey {
    /// Row number of the attempt in this database.
    pub id: i64,
    /// The attempt's UUID.
    pub uuid: String,
    /// The UUID of the observation it started, if any.
    pub observation_uuid: Option<String>,
    /// The attempt itself.
    pub attempt: Attempt,
}

/// An attempt from its columns (`scheduled_at`, `at`, `outcome`, `stage`, `reason`,
/// `observation_id`).
pub(crate) fn attempt_from_row(r: &SqliteRow) -> Result<Attempt> {
    Ok(Attempt {
        scheduled_at: opt_ts(col(r, "scheduled_at")?)?,
        at: parse_ts(col(r, "at")?)?,
        outcome: parse_enum("outcome", col(r, "outcome")?, Outcome::parse)?,
        stage: col(r, "stage")?,
        reason: col(r, "reason")?,
        observation_id: col(r, "observation_id")?,
    })
}

fn uuid_of(r: &SqliteRow, what: &str) -> Result<String> {
    col::<Option<String>>(r, "uuid")?
        .ok_or_else(|| crate::StoreError::Corrupt(format!("{what} without a uuid")))
}

impl Store {
    /// Every observation's key, oldest first (by start, then row number).
    pub async fn observation_keys(&self) -> Result<Vec<ObservationKey>> {
        let rows = sqlx::query(
            "SELECT id, uuid, status, started_at, instrument FROM observations \
             ORDER BY started_at, id",
        )
        .fetch_all(&self.pool)
        .await
        .ctx("listing the observations' ids")?;
        rows.iter()
            .map(|r| {
                Ok(ObservationKey {
                    id: col(r, "id")?,
                    uuid: uuid_of(r, "an observation")?,
                    status: parse_enum("status", col(r, "status")?, Status::parse)?,
                    started_at: parse_ts(col(r, "started_at")?)?,
                    instrument: col(r, "instrument")?,
                })
            })
            .collect()
    }

    /// Every result's key, in the order they were stored.
    pub async fn result_keys(&self) -> Result<Vec<ResultKey>> {
        let rows = sqlx::query(
            "SELECT r.id, r.uuid, r.set_id, r.computed_at, s.observation_id, s.set_index \
             FROM results r \
             JOIN sets s ON s.id = r.set_id ORDER BY r.id",
        )
        .fetch_all(&self.pool)
        .await
        .ctx("listing the results' ids")?;
        rows.iter()
            .map(|r| {
                Ok(ResultKey {
                    id: col(r, "id")?,
                    uuid: uuid_of(r, "a result")?,
                    set_id: col(r, "set_id")?,
                    observation_id: col(r, "observation_id")?,
                    set_index: col::<i64>(r, "set_index")? as u32,
                    computed_at: parse_ts(col(r, "computed_at")?)?,
                })
            })
            .collect()
    }

    /// Every attempt with its key, oldest first (by time, then row number).
    pub async fn attempt_keys(&self) -> Result<Vec<AttemptKey>> {
        let rows = sqlx::query(
            "SELECT a.id, a.uuid, a.scheduled_at, a.at, a.outcome, a.stage, a.reason, \
             a.observation_id, o.uuid AS observation_uuid FROM attempts a \
             LEFT JOIN observations o ON o.id = a.observation_id ORDER BY a.at, a.id",
        )
        .fetch_all(&self.pool)
        .await
        .ctx("listing the attempts' ids")?;
        rows.iter()
            .map(|r| {
                Ok(AttemptKey {
                    id: col(r, "id")?,
                    uuid: uuid_of(r, "an attempt")?,
                    observation_uuid: col(r, "observation_uuid")?,
                    attempt: attempt_from_row(r)?,
                })
            })
            .collect()
    }
}
