//! Why an operation on the central store failed.

use std::path::PathBuf;

/// Why an operation on the central store, or a sync into it, failed.
#[derive(Debug, thiserror::Error)]
pub enum CentralError {
    /// The password file could not be used.
    #[error("central.password_file {path}: {reason}")]
    PasswordFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The certificate authority file could not be used.
    #[error("central.ca_file {path}: {reason}")]
    CaFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The server could not be reached or refused the login.
    #[error("cannot connect to the central store {server}: {source}")]
    Connect {
        /// Where, as `role@host:port/dbname`.
        server: String,
        /// The cause.
        source: sqlx::Error,
    },
    /// The central store's schema could not be brought up to date.
    #[error("cannot bring the central store to the current schema: {0}")]
    Migrate(#[source] sqlx::migrate::MigrateError),
    /// The central store's schema is not the one this version writes.
    #[error(
        "the central store has schema version {found}, this difluxd expects {expected} \
         (the network centre applies the migrations: difluxd central --url URL migrate)"
    )]
    SchemaVersion {
        /// Its newest applied migration (0: none).
        found: i64,
        /// This version's newest migration.
        expected: i64,
    },
    /// The role the station logs in as is not registered for any station.
    #[error(
        "the role {role} is not registered for a station in the central store (the network \
         centre registers it)"
    )]
    NotRegistered {
        /// The role.
        role: String,
    },
    /// The role is registered for another station than the one configured.
    #[error(
        "the role {role} is registered for station {registered}, but this station is {configured}"
    )]
    WrongStation {
        /// The role.
        role: String,
        /// The station it is registered for.
        registered: String,
        /// The station of the configuration (`station.iaga_code`).
        configured: String,
    },
    /// The database's purpose is not the one its station is registered for: a simulation's
    /// observations would enter a real station's record, or the reverse.
    #[error(
        "{}",
        if *simulation {
            format!(
                "this database holds a simulation's observations, and station {station} of the \
                 central store {server} is a real station's record: a simulation is never synced \
                 into it (the network centre registers a station for simulations with \
                 `difluxd central add-station --simulated`)"
            )
        } else {
            format!(
                "station {station} of the central store {server} is registered for \
                 simulations, and this database is the station's own record: its observations \
                 are not sent there (the network centre registers the real station)"
            )
        }
    )]
    WrongPurpose {
        /// The store, as `role@host:port/dbname`.
        server: String,
        /// The station synced.
        station: String,
        /// Whether the database is a simulation's.
        simulation: bool,
    },
    /// The central store has no station of that code.
    #[error("the central store {server} has no station {station}")]
    UnknownStation {
        /// The store, as `role@host:port/dbname`.
        server: String,
        /// The code asked for.
        station: String,
    },
    /// A stored observation names another station than the one being synced.
    #[error("observation {uuid} of the station database is of station {found}, not {expected}")]
    ForeignObservation {
        /// The observation.
        uuid: String,
        /// The station it names.
        found: String,
        /// The station being synced.
        expected: String,
    },
    /// A query on the central store failed.
    #[error("central store error while {context}: {source}")]
    Sql {
        /// What was being done.
        context: &'static str,
        /// The cause.
        source: sqlx::Error,
    },
    /// The station's database failed.
    #[error(transparent)]
    Store(#[from] diflux_store::StoreError),
    /// A value in the central store, or in the station's database, could not be understood.
    #[error("unexpected value: {0}")]
    Corrupt(String),
}

pub(crate) type Result<T> = std::result::Result<T, CentralError>;

/// Names what was being done when a query failed.
pub(crate) trait Ctx<T> {
    fn ctx(self, context: &'static str) -> Result<T>;
}

impl<T> Ctx<T> for std::result::Result<T, sqlx::Error> {
    fn ctx(self, context: &'static str) -> Result<T> {
        self.map_err(|source| CentralError::Sql { context, source })
    }
}
