//! The network's central store: one PostgreSQL database holding every station's
//! observations with their plans, raw readings, results of every method and algorithm
//! version, quality flags and attempts, fed by each station's store-and-forward sync.
//!
//! The station's SQLite database stays the record; the central store is a copy behind it.
//! The schema (`migrations/postgres/` at the repository root, compiled in) mirrors the
//! station's, with the station's IAGA code on every row and the stable ids of station schema
//! 5 in place of row numbers. Each station logs in as its own role; row-level security lets it
//! read and insert its own rows only ([`Central::create_station`]).
//!
//! [`sync()`] sends what a station's database holds and the central store does not, in time
//! order and bounded batches, one transaction each, and can be cut off anywhere and run again.
//! [`BackgroundSync`] runs it after each observation without ever holding the observation up.
//! [`CentralConfig`] is the station configuration's `[central]` section. Queries are plain
//! runtime SQL; building needs no database.

mod background;
mod config;
mod error;
mod instant;
mod model;
mod read;
mod source;
mod status;
mod sync;
#[cfg(feature = "testing")]
pub mod testing;
mod write;

use std::str::FromStr;
use std::time::Duration;

use diflux_store::{Purpose, migrator_of};
use sqlx::AssertSqlSafe;
use sqlx::postgres::{PgConnectOptions, PgPool, PgPoolOptions};

pub use background::BackgroundSync;
pub use config::{
    CentralConfig, DEFAULT_BATCH_SIZE, DEFAULT_TIMEOUT_S, MAX_BATCH_SIZE, SECTION, TlsMode,
    read_password,
};
pub use error::CentralError;
use error::{Ctx, Result};
pub use instant::Instant;
pub use model::{CentralAttempt, CentralObservation, CentralResult, CentralSet, LateResult};
pub use read::RowCounts;
pub use source::CentralStation;
pub use status::{
    DEFAULT_FLAG_WINDOW, DEFAULT_SILENT_AFTER, FlagCount, LastBaselines, LastObservation,
    StationStatus, StatusOptions,
};
pub use sync::{Counts, SyncError, SyncReport, sync};

/// The central store's migrations compiled into the binary, in order (files of
/// `migrations/postgres/`).
pub const MIGRATIONS: &[(i64, &str, &str)] = &[
    (
        1,
        "central",
        include_str!("../../../migrations/postgres/0001_central.sql"),
    ),
    (
        2,
        "station_once",
        include_str!("../../../migrations/postgres/0002_station_once.sql"),
    ),
    (
        3,
        "simulated_stations",
        include_str!("../../../migrations/postgres/0003_simulated_stations.sql"),
    ),
];

/// How long connecting may take before the server counts as unreachable.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// A connection pool on the central store, as one role: a station's (to sync), the network
/// centre's administrator (to migrate and register stations), or a reader.
#[derive(Debug, Clone)]
pub struct Central {
    pool: PgPool,
    server: String,
}

impl Central {
    /// Connects with `options`; `server` names the store in messages.
    pub async fn connect(options: PgConnectOptions, server: &str) -> Result<Central> {
        let pool = PgPoolOptions::new()
            .max_connections(2)
            .acquire_timeout(CONNECT_TIMEOUT)
            .connect_with(options)
            .await
            .map_err(|source| CentralError::Connect {
                server: server.to_string(),
                source,
            })?;
        Ok(Central {
            pool,
            server: server.to_string(),
        })
    }

    /// Connects with a PostgreSQL URL (`postgres://admin@host/diflux`), its password from
    /// the URL, `PGPASSWORD` or `~/.pgpass`: the network centre's administrator.
    pub async fn connect_url(url: &str) -> Result<Central> {
        let options = PgConnectOptions::from_str(url).map_err(|source| CentralError::Connect {
            server: url.to_string(),
            source,
        })?;
        let server = format!(
            "{}@{}:{}/{}",
            options.get_username(),
            options.get_host(),
            options.get_port(),
            options.get_database().unwrap_or("")
        );
        Central::connect(options, &server).await
    }

    /// Connects as the station's role of the `[central]` section, with the password of its
    /// file.
    pub async fn connect_station(config: &CentralConfig) -> Result<Central> {
        Central::connect(config.connect_options()?, &config.server()).await
    }

    /// Where the store is, as given to [`Central::connect`].
    pub fn server(&self) -> &str {
        &self.server
    }

    /// The connection pool, for queries of the network's views.
    pub fn pool(&self) -> &PgPool {
        &self.pool
    }

    /// Closes every connection.
    pub async fn close(self) {
        self.pool.close().await;
    }

    /// Applies the migrations the store lacks (the network centre's administrator, with the
    /// right to create tables and roles).
    pub async fn migrate(&self) -> Result<()> {
        migrator_of(MIGRATIONS)
            .run(&self.pool)
            .await
            .map_err(CentralError::Migrate)
    }

    /// The newest migration applied to the store (0 when none).
    pub async fn schema_version(&self) -> Result<i64> {
        let exists: bool = sqlx::query_scalar("SELECT to_regclass('_sqlx_migrations') IS NOT NULL")
            .fetch_one(&self.pool)
            .await
            .ctx("looking for the schema version")?;
        if !exists {
            return Ok(0);
        }
        let version: Option<i64> =
            sqlx::query_scalar("SELECT max(version) FROM _sqlx_migrations WHERE success")
                .fetch_one(&self.pool)
                .await
                .ctx("reading the schema version")?;
        Ok(version.unwrap_or(0))
    }

    /// Registers station `code` with a new login role `role` (a member of `diflux_station`)
    /// whose password is `password`, in one transaction: the administrator's set-up of a new
    /// station. A `simulated` station takes the observations of simulations only, a real one
    /// those of its instrument only.
    pub async fn create_station(
        &self,
        code: &str,
        name: Option<&str>,
        role: &str,
        password: &str,
        simulated: bool,
    ) -> Result<()> {
        let mut tx = self.pool.begin().await.ctx("starting to add a station")?;
        let create: String =
            sqlx::query_scalar("SELECT format('CREATE ROLE %I LOGIN PASSWORD %L IN ROLE diflux_station', $1::text, $2::text)")
                .bind(role)
                .bind(password)
                .fetch_one(&mut *tx)
                .await
                .ctx("quoting the role's name")?;
        sqlx::query(AssertSqlSafe(create))
            .execute(&mut *tx)
            .await
            .ctx("creating the station's role")?;
        sqlx::query("INSERT INTO stations (code, role, name, simulated) VALUES ($1, $2, $3, $4)")
            .bind(code)
            .bind(role)
            .bind(name)
            .bind(simulated)
            .execute(&mut *tx)
            .await
            .ctx("registering the station")?;
        tx.commit().await.ctx("committing the new station")?;
        Ok(())
    }

    /// Checks that the schema is the one this version reads and writes.
    pub async fn check_schema(&self) -> Result<()> {
        let expected = MIGRATIONS.last().map_or(0, |m| m.0);
        let found = self.schema_version().await?;
        if found != expected {
            return Err(CentralError::SchemaVersion { found, expected });
        }
        Ok(())
    }

    /// Checks the schema and that `station` is registered, before its rows are read.
    pub async fn check_readable(&self, station: &str) -> Result<()> {
        self.check_schema().await?;
        let known: bool =
            sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM stations WHERE code = $1)")
                .bind(station)
                .fetch_one(&self.pool)
                .await
                .ctx("looking the station up")?;
        if known {
            Ok(())
        } else {
            Err(CentralError::UnknownStation {
                server: self.server.clone(),
                station: station.to_string(),
            })
        }
    }

    /// Checks that the schema is this version's, that the logged-in role is registered for
    /// `station`, and that the station is registered for the database's `purpose`: a
    /// simulation's observations or its instrument's (a database of no purpose yet holds
    /// nothing to send, and is admitted by either).
    pub async fn check_station(&self, station: &str, purpose: Option<Purpose>) -> Result<()> {
        self.check_schema().await?;
        let (role, registered, simulated): (String, Option<String>, Option<bool>) = sqlx::query_as(
            "SELECT current_user::text, diflux_station_code(), \
                 (SELECT simulated FROM stations WHERE role = current_user)",
        )
        .fetch_one(&self.pool)
        .await
        .ctx("finding the role's station")?;
        match registered {
            None => Err(CentralError::NotRegistered { role }),
            Some(r) if r != station => Err(CentralError::WrongStation {
                role,
                registered: r,
                configured: station.to_string(),
            }),
            Some(_)
                if purpose
                    .is_some_and(|p| simulated.unwrap_or(false) != (p == Purpose::Simulation)) =>
            {
                Err(CentralError::WrongPurpose {
                    server: self.server.clone(),
                    station: station.to_string(),
                    simulation: purpose == Some(Purpose::Simulation),
                })
            }
            Some(_) => Ok(()),
        }
    }
}
