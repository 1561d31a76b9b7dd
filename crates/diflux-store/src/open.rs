//! Opening the database: for writing (creating and migrating it), or read-only for the
//! commands that only look (status, exports, plots, reports), including where this user may
//! not create SQLite's `-shm` file beside it, as in the documented operator set-up and on a
//! read-only copy.

use std::path::Path;
use std::time::Duration;

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};

use crate::Store;
use crate::error::{
    Access, OpenProblem, Result, StoreError, may_access, open_problem, sidecar, sqlite_code,
};
use crate::journal::Backoff;
use crate::migrations::{MIGRATIONS, migrator};

/// How a store waits for and retries writes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoreOptions {
    /// How long one statement waits for another program's write lock before it fails.
    pub busy_timeout: Duration,
    /// How a finished observation's write is retried before it is kept in the journal (see
    /// [`Store::save`]).
    pub retry: Backoff,
}

impl Default for StoreOptions {
    fn default() -> Self {
        Self {
            busy_timeout: Duration::from_secs(10),
            retry: Backoff::default(),
        }
    }
}

/// The most connections a store opened for writing holds: the daemon's loop, its status
/// page and metrics, and the sync into the central store each use one at times.
pub const MAX_CONNECTIONS: u32 = 4;

/// SQLite's page cache of each connection, in KiB. It is SQLite's own default, written out so
/// that the memory a store may keep is a bound stated here: at most [`MAX_CONNECTIONS`] times
/// this, reached once the database is larger than it and the connections have read that much.
pub const PAGE_CACHE_KIB: u32 = 2000;

/// SQLite's extended codes for a read-only connection that cannot set up the WAL index,
/// because the `-shm` file is missing and cannot be created.
const SQLITE_READONLY_CANTINIT: i64 = 1288;
const SQLITE_READONLY_DIRECTORY: i64 = 1544;
const SQLITE_CANTOPEN: i64 = 14;

/// Returns this version's newest schema version.
pub(crate) fn known_version() -> i64 {
    MIGRATIONS.last().map_or(0, |m| m.0)
}

impl Store {
    /// Opens (creating if needed) the database at `path` and applies pending migrations,
    /// with the default [`StoreOptions`].
    pub async fn open(path: &Path) -> Result<Store> {
        Self::open_with(path, StoreOptions::default()).await
    }

    /// Opens (creating if needed) the database at `path` and applies pending migrations.
    /// Refuses a database of a newer difluxd, and an SQLite file of another program.
    pub async fn open_with(path: &Path, options: StoreOptions) -> Result<Store> {
        let open_err = |problem| StoreError::Open {
            path: path.to_path_buf(),
            problem,
        };
        if path.is_dir() {
            return Err(open_err(OpenProblem::NotAFile));
        }
        let connect = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            // FULL: a committed observation survives a power cut, not just a process crash.
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(options.busy_timeout)
            // A negative size is in KiB, whatever the page size.
            .pragma("cache_size", format!("-{PAGE_CACHE_KIB}"));
        let pool = SqlitePoolOptions::new()
            .max_connections(MAX_CONNECTIONS)
            .connect_with(connect)
            .await
            .map_err(|e| open_err(open_problem(path, true, e)))?;
        let checked = check_schema(&pool, path, true).await;
        if let Err(e) = checked {
            pool.close().await;
            return Err(e);
        }
        if let Err(cause) = migrator().run(&pool).await {
            pool.close().await;
            return Err(StoreError::Migrate {
                path: path.to_path_buf(),
                cause,
            });
        }
        Ok(Store::from_pool(pool, path, options))
    }

    /// Opens an existing database for reading only (for `difluxd status`, exports, plots and
    /// reports, while the daemon runs or not): creates nothing and migrates nothing, and
    /// refuses a database whose schema is older or newer than this version's.
    ///
    /// A database in WAL mode needs its `-shm` file to be read. While the daemon runs it
    /// exists; once the daemon stopped it is gone, and a user who may read the database but
    /// not create files beside it (the operator's group, a read-only copy) could not read it.
    /// With no `-shm` and no unmerged `-wal` the file is the whole database, and it is then
    /// read as immutable.
    pub async fn open_read_only(path: &Path) -> Result<Store> {
        let open_err = |problem| StoreError::Open {
            path: path.to_path_buf(),
            problem,
        };
        match std::fs::metadata(path) {
            Err(_) => {
                let cause = sqlx::Error::Io(std::io::ErrorKind::NotFound.into());
                return Err(open_err(open_problem(path, false, cause)));
            }
            Ok(m) if !m.is_file() => return Err(open_err(OpenProblem::NotAFile)),
            Ok(m) if m.len() == 0 => return Err(open_err(OpenProblem::Empty)),
            Ok(_) => {}
        }
        let pool = read_only_unchecked(path).await?;
        if let Err(e) = check_schema(&pool, path, false).await {
            pool.close().await;
            return Err(e);
        }
        Ok(Store::from_pool(pool, path, StoreOptions::default()))
    }
}

/// Opens an existing regular file for reading only, whatever its schema (or none), as
/// [`Store::open_read_only`] does: read as immutable when its `-shm` file is missing and
/// cannot be made, and no unmerged `-wal` is beside it.
pub(crate) async fn read_only_unchecked(path: &Path) -> Result<SqlitePool> {
    let open_err = |problem| StoreError::Open {
        path: path.to_path_buf(),
        problem,
    };
    match read_only_pool(path, false).await {
        Ok(pool) => Ok(pool),
        Err(e) if needs_shm(&e) => {
            let wal = sidecar(path, "-wal");
            if std::fs::metadata(&wal).is_ok_and(|m| m.len() > 0) {
                return Err(open_err(OpenProblem::UnmergedLog {
                    wal,
                    shm: sidecar(path, "-shm"),
                }));
            }
            read_only_pool(path, true)
                .await
                .map_err(|e| open_err(open_problem(path, false, e)))
        }
        Err(e) => Err(open_err(open_problem(path, false, e))),
    }
}

/// Opens a read-only pool and reads from it once, so that a file SQLite cannot read fails
/// here.
async fn read_only_pool(
    path: &Path,
    immutable: bool,
) -> std::result::Result<SqlitePool, sqlx::Error> {
    let options = SqliteConnectOptions::new()
        .filename(path)
        .read_only(true)
        .immutable(immutable)
        .busy_timeout(Duration::from_secs(10));
    let pool = SqlitePoolOptions::new()
        .max_connections(2)
        .connect_with(options)
        .await?;
    match sqlx::query_scalar::<_, i64>("SELECT count(*) FROM sqlite_master")
        .fetch_one(&pool)
        .await
    {
        Ok(_) => Ok(pool),
        Err(e) => {
            pool.close().await;
            Err(e)
        }
    }
}

/// Returns whether a read-only open failed only because the `-shm` file is missing and this
/// user cannot create it.
fn needs_shm(e: &sqlx::Error) -> bool {
    matches!(
        sqlite_code(e),
        Some(SQLITE_READONLY_CANTINIT | SQLITE_READONLY_DIRECTORY | SQLITE_CANTOPEN)
    )
}

/// Checks that the database is difluxd's and its schema one this version can use: not newer
/// (either way), and for a read-only open not older either (`writing` opens migrate it).
async fn check_schema(pool: &SqlitePool, path: &Path, writing: bool) -> Result<()> {
    let open_err = |problem| StoreError::Open {
        path: path.to_path_buf(),
        problem,
    };
    let tables: Vec<String> = sqlx::query_scalar(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'",
    )
    .fetch_all(pool)
    .await
    .map_err(|e| open_err(open_problem(path, writing, e)))?;
    if !tables.iter().any(|t| t == "_sqlx_migrations") {
        return match (tables.is_empty(), writing) {
            // A new (or empty) file: the migrations create the schema.
            (true, true) => Ok(()),
            (true, false) => Err(open_err(OpenProblem::Empty)),
            (false, _) => Err(open_err(OpenProblem::NotDifluxd)),
        };
    }
    let found: i64 =
        sqlx::query_scalar("SELECT coalesce(max(version), 0) FROM _sqlx_migrations WHERE success")
            .fetch_one(pool)
            .await
            .map_err(|e| open_err(open_problem(path, writing, e)))?;
    let known = known_version();
    if found > known {
        return Err(StoreError::NewerSchema {
            path: path.to_path_buf(),
            found,
            known,
        });
    }
    if found < known && !writing {
        return Err(StoreError::OlderSchema {
            path: path.to_path_buf(),
            found,
            expected: known,
        });
    }
    if writing && !may_access(path, Access::Write) {
        return Err(open_err(OpenProblem::NotPermitted {
            access: "read and write",
        }));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn every_connection_of_a_writing_store_has_the_stated_page_cache() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("cache.sqlite")).await.unwrap();
        let pool = &store.pool;
        assert_eq!(pool.options().get_max_connections(), MAX_CONNECTIONS);
        // Every connection at once, so that each is asked, not the same one again.
        let mut held = Vec::new();
        for _ in 0..MAX_CONNECTIONS {
            held.push(pool.acquire().await.unwrap());
        }
        for conn in &mut held {
            let size: i64 = sqlx::query_scalar("PRAGMA cache_size")
                .fetch_one(&mut **conn)
                .await
                .unwrap();
            assert_eq!(size, -i64::from(PAGE_CACHE_KIB));
            let mmap: i64 = sqlx::query_scalar("PRAGMA mmap_size")
                .fetch_one(&mut **conn)
                .await
                .unwrap();
            assert_eq!(mmap, 0, "the database is read, not mapped");
        }
        drop(held);
        store.close().await;
    }
}
