//! Why a database operation failed.

use std::path::PathBuf;

use crate::{ObservationId, Status};

/// Why a database operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database file could not be opened or created.
    #[error("cannot open the database {path}: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: sqlx::Error,
    },
    /// The schema could not be brought up to date (or the file is from a newer version).
    #[error("cannot bring the database {path} to the current schema: {source}")]
    Migrate {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: sqlx::migrate::MigrateError,
    },
    /// A read-only open found a schema version other than this version's.
    #[error(
        "the database {path} has schema version {found}, this difluxd expects {expected} \
         (start the daemon once to migrate it, or use the matching difluxd version)"
    )]
    SchemaVersion {
        /// The file.
        path: PathBuf,
        /// Its newest applied migration (0: none).
        found: i64,
        /// This version's newest migration.
        expected: i64,
    },
    /// A query failed.
    #[error("database error while {context}: {source}")]
    Sql {
        /// What was being done.
        context: &'static str,
        /// The cause.
        source: sqlx::Error,
    },
    /// The observation is not in the `running` state (finished, or already recovered).
    #[error("observation {id} is {status}, not running")]
    NotRunning {
        /// The observation.
        id: ObservationId,
        /// The state it is in.
        status: Status,
    },
    /// Another observation is still running; there is one instrument (see
    /// [`crate::Store::recover`]).
    #[error("observation {0} is still running")]
    AlreadyRunning(ObservationId),
    /// No observation has this id.
    #[error("observation {0} does not exist")]
    NoSuchObservation(ObservationId),
    /// No set has this id.
    #[error("set {0} does not exist")]
    NoSuchSet(i64),
    /// A result with this method and version already exists for the set.
    #[error("set {set_id} already has a {method} result of algorithm version {version}")]
    DuplicateResult {
        /// The set.
        set_id: i64,
        /// The method.
        method: String,
        /// The version.
        version: String,
    },
    /// A value in the database could not be understood.
    #[error("unexpected value in the database: {0}")]
    Corrupt(String),
    /// A value to be written cannot be stored (e.g. a non-finite number).
    #[error("cannot store {0}")]
    Invalid(String),
}

pub(crate) type Result<T> = std::result::Result<T, StoreError>;

pub(crate) trait Ctx<T> {
    fn ctx(self, context: &'static str) -> Result<T>;
}

impl<T> Ctx<T> for std::result::Result<T, sqlx::Error> {
    fn ctx(self, context: &'static str) -> Result<T> {
        self.map_err(|source| StoreError::Sql { context, source })
    }
}
