//! Why a database operation failed, said in the operator's terms: each message names the file
//! and what is wrong with it, once (the SQLite error it came from is kept for its code, not
//! repeated as a cause).

use std::path::{Path, PathBuf};

use crate::{ObservationId, Status};

/// Why a database operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database file could not be opened or created.
    #[error("cannot open the database {}: {problem}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: OpenProblem,
    },
    /// The schema could not be brought up to date.
    #[error("cannot bring the database {} to the current schema: {}", path.display(), sqlite_text_of_migration(cause))]
    Migrate {
        /// The file.
        path: PathBuf,
        /// The migration's error.
        cause: sqlx::migrate::MigrateError,
    },
    /// The database was written by a newer difluxd, whose schema this one does not know.
    #[error(
        "the database {} has schema version {found}, newer than this difluxd knows ({known}): \
         use the difluxd version that wrote it, or a newer one",
        path.display()
    )]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// Its newest applied migration.
        found: i64,
        /// This version's newest migration.
        known: i64,
    },
    /// A read-only open found a schema older than this version's, which only a writing open
    /// migrates.
    #[error(
        "the database {} has schema version {found}, older than this difluxd's ({expected}): \
         start the daemon (or `difluxd observe`) once to migrate it",
        path.display()
    )]
    OlderSchema {
        /// The file.
        path: PathBuf,
        /// Its newest applied migration.
        found: i64,
        /// This version's newest migration.
        expected: i64,
    },
    /// A query failed.
    #[error("database error while {context}: {}", sqlite_text(cause))]
    Sql {
        /// What was being done.
        context: &'static str,
        /// The SQLite error.
        cause: sqlx::Error,
    },
    /// Recovery was asked of a store that does not hold the database's instrument lock.
    #[error(
        "only the holder of the instrument lock of {} may recover its interrupted \
         observations",
        path.display()
    )]
    NotHolder {
        /// The database.
        path: PathBuf,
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
    /// A simulated run was given a database that is not a simulation's, or a run on the real
    /// instrument a simulation's (see [`crate::Purpose`]).
    #[error("{}", wrong_purpose_text(path, *wanted, found))]
    WrongPurpose {
        /// The database.
        path: PathBuf,
        /// What the run needs it for.
        wanted: crate::Purpose,
        /// What it holds.
        found: crate::Holdings,
    },
    /// A value in the database could not be understood.
    #[error("unexpected value in the database: {0}")]
    Corrupt(String),
    /// A value to be written cannot be stored (e.g. a non-finite number).
    #[error("cannot store {0}")]
    Invalid(String),
}

/// What stood in the way of opening a database file.
#[derive(Debug, thiserror::Error)]
pub enum OpenProblem {
    /// The file does not exist (a read-only open never creates one).
    #[error("it does not exist")]
    Missing,
    /// The directory that should hold it does not exist.
    #[error("its directory {} does not exist", .0.display())]
    NoDirectory(PathBuf),
    /// The path is a directory, or another thing than a regular file.
    #[error("it is not a regular file")]
    NotAFile,
    /// The directory is not writable, and SQLite must create a file in it.
    #[error(
        "its directory {} is not writable by this user, and SQLite must create {} in it",
        dir.display(),
        file.display()
    )]
    DirectoryNotWritable {
        /// The directory.
        dir: PathBuf,
        /// The file SQLite needs beside the database (the database itself, or its `-wal`
        /// or `-shm` file).
        file: PathBuf,
    },
    /// The file exists but this user may not read (or, for a writing open, write) it.
    #[error("this user may not {access} it")]
    NotPermitted {
        /// `read` or `read and write`.
        access: &'static str,
    },
    /// The file is empty: no difluxd ever wrote it.
    #[error("the file is empty (a database the daemon never opened)")]
    Empty,
    /// The file is not an SQLite database.
    #[error("the file is not an SQLite database")]
    NotSqlite,
    /// The file is an SQLite database without difluxd's schema table.
    #[error("it is an SQLite database, but not a difluxd one (no _sqlx_migrations table)")]
    NotDifluxd,
    /// The database's write-ahead log holds changes, and this user cannot create the shared
    /// memory file needed to read them.
    #[error(
        "its write-ahead log {} holds changes not yet in the database, and this user cannot \
         create {} to read them: run as the daemon's user, or start and stop the daemon once",
        wal.display(),
        shm.display()
    )]
    UnmergedLog {
        /// The `-wal` file.
        wal: PathBuf,
        /// The `-shm` file.
        shm: PathBuf,
    },
    /// Another SQLite error.
    #[error("{}", sqlite_text(.0))]
    Sqlite(sqlx::Error),
}

impl StoreError {
    /// Returns whether the failure may pass if the same write is tried again later: the
    /// database locked by another program, a full disk, an I/O error. A refused value or a
    /// state conflict never passes.
    pub fn is_transient(&self) -> bool {
        match self {
            StoreError::Sql { cause, .. } => is_transient(cause),
            StoreError::Open {
                problem: OpenProblem::Sqlite(cause),
                ..
            } => is_transient(cause),
            _ => false,
        }
    }
}

/// SQLite's primary result codes that a later attempt may not meet again.
const SQLITE_BUSY: i64 = 5;
const SQLITE_LOCKED: i64 = 6;
const SQLITE_NOMEM: i64 = 7;
const SQLITE_IOERR: i64 = 10;
const SQLITE_FULL: i64 = 13;
const SQLITE_CANTOPEN: i64 = 14;
const SQLITE_PROTOCOL: i64 = 15;
/// SQLite's primary result codes that the messages explain.
const SQLITE_READONLY: i64 = 8;
const SQLITE_CORRUPT: i64 = 11;
const SQLITE_NOTADB: i64 = 26;

/// Returns SQLite's extended result code of an error, if it came from SQLite.
pub(crate) fn sqlite_code(e: &sqlx::Error) -> Option<i64> {
    match e {
        sqlx::Error::Database(d) => d.code().and_then(|c| c.parse().ok()),
        _ => None,
    }
}

fn is_transient(e: &sqlx::Error) -> bool {
    match sqlite_code(e).map(|c| c & 0xff) {
        Some(
            SQLITE_BUSY | SQLITE_LOCKED | SQLITE_NOMEM | SQLITE_IOERR | SQLITE_FULL
            | SQLITE_CANTOPEN | SQLITE_PROTOCOL,
        ) => true,
        Some(_) => false,
        None => matches!(e, sqlx::Error::Io(_) | sqlx::Error::PoolTimedOut),
    }
}

/// Says what an SQLite error means, once: SQLite's own message, with an explanation for the
/// codes an operator meets (a locked database, a full disk, a read-only file), and the code.
pub(crate) fn sqlite_text(e: &sqlx::Error) -> String {
    let sqlx::Error::Database(d) = e else {
        return e.to_string();
    };
    let code = sqlite_code(e).unwrap_or(0);
    let message = d.message();
    let meaning = match code & 0xff {
        SQLITE_BUSY | SQLITE_LOCKED => {
            Some("another program holds the database's write lock longer than difluxd waits")
        }
        SQLITE_FULL => Some("the disk (or the database's size limit) is full"),
        SQLITE_READONLY => Some("this user or file system may not write the database"),
        SQLITE_IOERR => Some("the operating system refused a read or write of the file"),
        SQLITE_CORRUPT => Some("the file is damaged"),
        SQLITE_NOTADB => Some("the file is not an SQLite database"),
        _ => None,
    };
    match meaning {
        Some(m) => format!("{message}: {m} (SQLite code {code})"),
        None => format!("{message} (SQLite code {code})"),
    }
}

fn sqlite_text_of_migration(e: &sqlx::migrate::MigrateError) -> String {
    match e {
        sqlx::migrate::MigrateError::Execute(cause) => sqlite_text(cause),
        sqlx::migrate::MigrateError::ExecuteMigration(cause, version) => {
            format!("migration {version}: {}", sqlite_text(cause))
        }
        other => other.to_string(),
    }
}

/// Works out, from the file system, why SQLite could not open `path`: a missing file or
/// directory, a directory in its place, a directory it may not create files in, a file it may
/// not read. Falls back to SQLite's own words.
pub(crate) fn open_problem(path: &Path, writing: bool, cause: sqlx::Error) -> OpenProblem {
    let code = sqlite_code(&cause).unwrap_or(0);
    if code & 0xff == SQLITE_NOTADB {
        return OpenProblem::NotSqlite;
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::metadata(path) {
        Err(_) if !dir.is_dir() => return OpenProblem::NoDirectory(dir),
        Err(_) if !writing => return OpenProblem::Missing,
        Err(_) if !may_access(&dir, Access::Write) => {
            return OpenProblem::DirectoryNotWritable {
                dir,
                file: path.to_path_buf(),
            };
        }
        Ok(m) if !m.is_file() => return OpenProblem::NotAFile,
        Ok(_) if !may_access(path, Access::Read) => {
            return OpenProblem::NotPermitted { access: "read" };
        }
        Ok(_) if writing && !may_access(path, Access::Write) => {
            return OpenProblem::NotPermitted {
                access: "read and write",
            };
        }
        _ => {}
    }
    let wal = sidecar(path, "-wal");
    let shm = sidecar(path, "-shm");
    // WAL mode needs the -shm file beside the database (and a writer the -wal file too).
    if code & 0xff == SQLITE_READONLY || code & 0xff == SQLITE_CANTOPEN {
        let needed = if writing && !wal.exists() {
            Some(wal)
        } else if !shm.exists() {
            Some(shm)
        } else {
            None
        };
        if let Some(file) = needed
            && !may_access(&dir, Access::Write)
        {
            return OpenProblem::DirectoryNotWritable { dir, file };
        }
    }
    OpenProblem::Sqlite(cause)
}

/// Returns the path of one of SQLite's files beside the database (`-wal`, `-shm`).
pub(crate) fn sidecar(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(suffix);
    PathBuf::from(name)
}

/// The access a check asks about.
#[derive(Clone, Copy)]
pub(crate) enum Access {
    Read,
    Write,
}

/// Returns whether this process may read or write `path`, as the kernel decides it (owner,
/// groups, ACLs, a read-only mount), without touching the file.
pub(crate) fn may_access(path: &Path, access: Access) -> bool {
    let mode = match access {
        Access::Read => rustix::fs::Access::READ_OK,
        Access::Write => rustix::fs::Access::WRITE_OK,
    };
    rustix::fs::access(path, mode).is_ok()
}

pub(crate) type Result<T> = std::result::Result<T, StoreError>;

pub(crate) trait Ctx<T> {
    fn ctx(self, context: &'static str) -> Result<T>;
}

impl<T> Ctx<T> for std::result::Result<T, sqlx::Error> {
    fn ctx(self, context: &'static str) -> Result<T> {
        self.map_err(|cause| StoreError::Sql { context, cause })
    }
}

/// The message of [`StoreError::WrongPurpose`]: what the database holds, and what to do.
fn wrong_purpose_text(path: &Path, wanted: crate::Purpose, found: &crate::Holdings) -> String {
    use crate::{Holdings, Purpose};
    let path = path.display();
    match (wanted, found) {
        (
            Purpose::Simulation,
            Holdings::Station {
                observations,
                attempts,
                daemon_state,
            },
        ) => {
            let mut held = vec![
                format!("{observations} observation(s)"),
                format!("{attempts} attempt(s)"),
            ];
            if *daemon_state {
                held.push("a daemon's state".to_string());
            }
            format!(
                "the database {path} is a station's (it holds {}, none of a simulation): a \
                 simulated run never stores into it; give the simulation a database of its own \
                 with --db FILE (a new file)",
                held.join(", ")
            )
        }
        (Purpose::Station, Holdings::Simulation { since }) => format!(
            "the database {path} is a simulation's (since {since}): observations of the \
             instrument are never stored with simulated ones; point database.path (or --db) at \
             the station's database"
        ),
        _ => format!("the database {path} cannot be used for this run"),
    }
}
