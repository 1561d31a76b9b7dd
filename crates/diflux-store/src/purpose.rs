//! A database is either a station's or a simulation's (schema version 7): observations of the
//! simulated instrument never go into a station's database, and the real instrument's never
//! into a simulation's. The first simulated run on a new or empty database marks it as a
//! simulation's; a simulated run refuses any other database that holds something, and a run
//! on the real instrument refuses a marked one.

use std::path::Path;

use jiff::Timestamp;
use sqlx::sqlite::SqlitePool;

use crate::Store;
use crate::error::{Ctx, Result, StoreError};
use crate::open::read_only_unchecked;
use crate::rows::{format_ts, parse_ts};

/// What a database is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// The station's observations with the real instrument.
    Station,
    /// Observations of the simulated instrument.
    Simulation,
}

/// What a database holds, as far as its purpose goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Holdings {
    /// Nothing yet (a new file, or one no run has stored into): either purpose may take it.
    Nothing,
    /// A station's records: what a simulated run must not mix with.
    Station {
        /// Its observations (automatic and manual).
        observations: i64,
        /// Its attempts that produced no observation.
        attempts: i64,
        /// Whether a daemon has recorded its state in it.
        daemon_state: bool,
    },
    /// It is a simulation's, since the instant its first simulated run claimed it.
    Simulation {
        /// When it was claimed.
        since: Timestamp,
    },
}

impl Holdings {
    /// Whether a run for `purpose` may store into a database holding this.
    pub fn admits(&self, purpose: Purpose) -> bool {
        matches!(
            (self, purpose),
            (Holdings::Nothing, _)
                | (Holdings::Station { .. }, Purpose::Station)
                | (Holdings::Simulation { .. }, Purpose::Simulation)
        )
    }
}

/// Says what the database at `path` holds, reading only: nothing is created, migrated or
/// written, so that a run may be refused before it touches the file (or its lock and
/// journal). A missing or empty file holds nothing.
pub async fn holdings(path: &Path) -> Result<Holdings> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() && m.len() > 0 => {}
        // Missing or empty: nothing yet. Anything else (a directory, no permission) is the
        // writing open's to report, in its words.
        _ => return Ok(Holdings::Nothing),
    }
    let pool = read_only_unchecked(path).await?;
    let found = holdings_in(&pool).await;
    pool.close().await;
    found
}

/// Refuses, before anything is written, a run for `purpose` on the database at `path` when
/// that database serves the other purpose (see [`Holdings::admits`]).
pub async fn check_purpose(path: &Path, purpose: Purpose) -> Result<()> {
    let found = holdings(path).await?;
    if found.admits(purpose) {
        Ok(())
    } else {
        Err(StoreError::WrongPurpose {
            path: path.to_path_buf(),
            wanted: purpose,
            found,
        })
    }
}

/// What an unmarked database holds: its observations, its attempts, its daemon state rows.
const COUNTS: &str = "SELECT (SELECT count(*) FROM observations), (SELECT count(*) FROM attempts), \
                      (SELECT count(*) FROM daemon_state)";

/// What an unmarked database holds, from [`COUNTS`].
fn unmarked((observations, attempts, states): (i64, i64, i64)) -> Holdings {
    if observations == 0 && attempts == 0 && states == 0 {
        Holdings::Nothing
    } else {
        Holdings::Station {
            observations,
            attempts,
            daemon_state: states > 0,
        }
    }
}

async fn holdings_in(pool: &SqlitePool) -> Result<Holdings> {
    let tables: Vec<String> = sqlx::query_scalar(
        "SELECT name FROM sqlite_master WHERE type = 'table' \
         AND name IN ('observations', 'simulation')",
    )
    .fetch_all(pool)
    .await
    .ctx("reading the database's tables")?;
    // Not difluxd's (or not yet): the writing open says what it is.
    if !tables.iter().any(|t| t == "observations") {
        return Ok(Holdings::Nothing);
    }
    if tables.iter().any(|t| t == "simulation") {
        let since: Option<String> =
            sqlx::query_scalar("SELECT marked_at FROM simulation WHERE id = 1")
                .fetch_optional(pool)
                .await
                .ctx("reading whether the database is a simulation's")?;
        if let Some(since) = since {
            return Ok(Holdings::Simulation {
                since: parse_ts(&since)?,
            });
        }
    }
    let counts = sqlx::query_as(COUNTS)
        .fetch_one(pool)
        .await
        .ctx("counting what the database holds")?;
    Ok(unmarked(counts))
}

impl Store {
    /// Makes sure this database serves `purpose`: a database serving the other purpose is
    /// refused with [`StoreError::WrongPurpose`], nothing written; a new or empty database
    /// taken by a simulation is marked as a simulation's, in one write transaction that looks
    /// again (so that two runs starting together cannot both decide). Only that marking
    /// writes: a station's database is checked by reading, so a database another program
    /// holds locked does not hold the daemon's start back.
    pub async fn dedicate(&self, purpose: Purpose, now: Timestamp) -> Result<()> {
        let found = holdings_in(&self.pool).await?;
        let refuse = |found| StoreError::WrongPurpose {
            path: self.path.clone(),
            wanted: purpose,
            found,
        };
        if !found.admits(purpose) {
            return Err(refuse(found));
        }
        if found != Holdings::Nothing || purpose != Purpose::Simulation {
            return Ok(());
        }
        let mut tx = self
            .write_tx("marking the database as a simulation's")
            .await?;
        let marked: Option<String> =
            sqlx::query_scalar("SELECT marked_at FROM simulation WHERE id = 1")
                .fetch_optional(&mut *tx)
                .await
                .ctx("reading whether the database is a simulation's")?;
        if marked.is_some() {
            return Ok(());
        }
        let found = unmarked(
            sqlx::query_as(COUNTS)
                .fetch_one(&mut *tx)
                .await
                .ctx("counting what the database holds")?,
        );
        if found != Holdings::Nothing {
            return Err(refuse(found));
        }
        sqlx::query("INSERT INTO simulation (id, marked_at) VALUES (1, ?)")
            .bind(format_ts(now))
            .execute(&mut *tx)
            .await
            .ctx("marking the database as a simulation's")?;
        tx.commit()
            .await
            .ctx("marking the database as a simulation's")?;
        Ok(())
    }

    /// Says what this database holds (see [`holdings`]).
    pub async fn holdings(&self) -> Result<Holdings> {
        holdings_in(&self.pool).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{InstrumentLock, Role};

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "diflux-store-purpose-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn now() -> Timestamp {
        Timestamp::from_second(1_797_000_000).unwrap()
    }

    #[tokio::test]
    async fn a_new_database_becomes_a_simulations_and_refuses_the_instrument() {
        let dir = scratch("new");
        let db = dir.join("sim.sqlite");
        assert_eq!(holdings(&db).await.unwrap(), Holdings::Nothing);
        check_purpose(&db, Purpose::Simulation).await.unwrap();
        // Looking created nothing.
        assert!(!db.exists());
        let lock = InstrumentLock::acquire(&db, Role::Observing).unwrap();
        let store = Store::open_holding(lock).await.unwrap();
        store.dedicate(Purpose::Simulation, now()).await.unwrap();
        store.dedicate(Purpose::Simulation, now()).await.unwrap();
        assert_eq!(
            store.holdings().await.unwrap(),
            Holdings::Simulation { since: now() }
        );
        let err = store.dedicate(Purpose::Station, now()).await.unwrap_err();
        assert!(err.to_string().contains("a simulation's"), "{err}");
        store.close().await;
        let err = check_purpose(&db, Purpose::Station).await.unwrap_err();
        assert!(matches!(err, StoreError::WrongPurpose { .. }), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[tokio::test]
    async fn a_stations_database_is_refused_to_a_simulation_and_left_unmarked() {
        let dir = scratch("station");
        let db = dir.join("station.sqlite");
        let lock = InstrumentLock::acquire(&db, Role::Observing).unwrap();
        let store = Store::open_holding(lock).await.unwrap();
        store.dedicate(Purpose::Station, now()).await.unwrap();
        // An empty database stays unmarked for the station: it holds nothing yet.
        assert_eq!(store.holdings().await.unwrap(), Holdings::Nothing);
        sqlx::query(
            "INSERT INTO attempts (at, outcome, stage, reason) \
             VALUES ('2026-12-12T01:00:00.000000Z', 'skipped', 'schedule', 'missed')",
        )
        .execute(&store.pool)
        .await
        .unwrap();
        let err = store
            .dedicate(Purpose::Simulation, now())
            .await
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("is a station's (it holds 0 observation(s), 1 attempt(s)"),
            "{err}"
        );
        store.dedicate(Purpose::Station, now()).await.unwrap();
        store.close().await;
        assert!(check_purpose(&db, Purpose::Simulation).await.is_err());
        check_purpose(&db, Purpose::Station).await.unwrap();
        assert!(matches!(
            holdings(&db).await.unwrap(),
            Holdings::Station { attempts: 1, .. }
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
