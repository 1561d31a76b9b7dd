//! Opening a database: the read-only open works where the reader may not create files beside
//! the database (the operator set-up, a read-only copy), and every refusal says what is wrong
//! with which file, once.

use std::path::Path;
use std::process::Command;

use crate::support::*;
use diflux_store::*;

const CHILD_DB: &str = "DIFLUX_STORE_OPERATOR_DB";

/// The error `open_read_only` gives for `path`, as text.
fn read_only_error(path: &Path) -> String {
    block_on(Store::open_read_only(path))
        .unwrap_err()
        .to_string()
}

/// A database with one complete observation, closed as the daemon leaves it when it stops:
/// no `-wal`, no `-shm`.
fn stopped_daemon_database(path: &Path) {
    block_on(async {
        let store = Store::open(path).await.unwrap();
        store_complete(&store, "2026-12-12T17:00Z", 1).await;
        store.close().await;
    });
    for suffix in ["-wal", "-shm"] {
        let mut side = path.as_os_str().to_os_string();
        side.push(suffix);
        assert!(!Path::new(&side).exists(), "{suffix} is gone after close");
    }
}

/// Gives `dir` and the database in it the documented operator set-up for a user who is not
/// the daemon: the directory readable but not writable by them (0750, their group), the
/// database readable (0640). As root the reader is `nobody` in the files' group; otherwise it
/// is this user, and the write bits are taken from the owner too.
fn operator_setup(dir: &Path, db: &Path) {
    use std::os::unix::fs::{PermissionsExt, chown};
    let root = rustix::process::geteuid().is_root();
    if root {
        chown(dir, Some(0), Some(NOBODY)).unwrap();
        chown(db, Some(0), Some(NOBODY)).unwrap();
    }
    let (dir_mode, db_mode) = if root { (0o750, 0o640) } else { (0o550, 0o440) };
    std::fs::set_permissions(db, std::fs::Permissions::from_mode(db_mode)).unwrap();
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(dir_mode)).unwrap();
}

const NOBODY: u32 = 65534;

/// Runs the ignored test `name` of this binary as the operator of [`operator_setup`], with
/// the database path in its environment; returns whether it passed, and its output.
fn run_as_operator(name: &str, db: &Path) -> (bool, String) {
    let exe = std::env::current_exe().unwrap();
    let mut cmd = if rustix::process::geteuid().is_root() {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
            .arg(&exe);
        c
    } else {
        Command::new(&exe)
    };
    let out = cmd
        .args(["--exact", name, "--ignored", "--nocapture"])
        .env(CHILD_DB, db)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // A misspelt name runs nothing and passes.
    assert!(text.contains("running 1 test"), "{name} ran: {text}");
    (out.status.success(), text)
}

/// A temporary directory that others may enter (tempdir makes it 0700), for the operator.
fn shared_tempdir() -> tempfile::TempDir {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    dir
}

#[test]
fn an_operator_reads_a_stopped_daemons_database() {
    let top = shared_tempdir();
    let dir = top.path().join("difluxd");
    std::fs::create_dir(&dir).unwrap();
    let db = dir.join("difluxd.sqlite");
    stopped_daemon_database(&db);
    operator_setup(&dir, &db);
    let (passed, output) = run_as_operator("opening::operator_child", &db);
    assert!(passed, "the operator's read failed:\n{output}");
    assert!(
        !dir.join("difluxd.sqlite-shm").exists(),
        "a read leaves no file"
    );
}

/// The reader's side of [`an_operator_reads_a_stopped_daemons_database`] and of the
/// read-only copy: opens read-only, reads, and finds it cannot write.
#[test]
#[ignore = "run as the operator by the tests above"]
fn operator_child() {
    let Some(db) = std::env::var_os(CHILD_DB) else {
        return;
    };
    block_on(async {
        let store = Store::open_read_only(Path::new(&db)).await.unwrap();
        let last = store.last_observation().await.unwrap().unwrap();
        assert_eq!(last.status, Status::Complete);
        assert_eq!(store.sets(last.id).await.unwrap()[0].readings.len(), 10);
        store.close().await;
        // Opening it for writing says why it cannot.
        let err = Store::open(Path::new(&db)).await.unwrap_err().to_string();
        assert!(
            err.contains("this user may not read and write it")
                || err.contains("is not writable by this user"),
            "{err}"
        );
    });
}

#[test]
fn a_read_only_copy_is_read() {
    let top = shared_tempdir();
    let dir = top.path().join("backup");
    std::fs::create_dir(&dir).unwrap();
    let original = top.path().join("live.sqlite");
    stopped_daemon_database(&original);
    let copy = dir.join("copy.sqlite");
    std::fs::copy(&original, &copy).unwrap();
    operator_setup(&dir, &copy);
    let (passed, output) = run_as_operator("opening::operator_child", &copy);
    assert!(passed, "the read of the copy failed:\n{output}");
}

#[test]
fn unmerged_changes_that_cannot_be_read_are_named() {
    let top = shared_tempdir();
    let dir = top.path().join("difluxd");
    std::fs::create_dir(&dir).unwrap();
    let db = dir.join("difluxd.sqlite");
    stopped_daemon_database(&db);
    // A daemon killed mid-write leaves its -wal; without the -shm it cannot be read.
    std::fs::write(dir.join("difluxd.sqlite-wal"), b"changes").unwrap();
    operator_setup(&dir, &db);
    let (passed, output) = run_as_operator("opening::unmerged_child", &db);
    assert!(passed, "{output}");
}

/// The reader's side of [`unmerged_changes_that_cannot_be_read_are_named`].
#[test]
#[ignore = "run as the operator by unmerged_changes_that_cannot_be_read_are_named"]
fn unmerged_child() {
    let Some(db) = std::env::var_os(CHILD_DB) else {
        return;
    };
    let err = read_only_error(Path::new(&db));
    assert!(
        err.contains("difluxd.sqlite-wal holds changes not yet in the database")
            && err.contains("cannot create")
            && err.contains("difluxd.sqlite-shm"),
        "{err}"
    );
}

#[test]
fn a_directory_the_user_may_not_write_is_named() {
    let top = shared_tempdir();
    let dir = top.path().join("locked");
    std::fs::create_dir(&dir).unwrap();
    let db = dir.join("new.sqlite");
    std::fs::write(&db, b"").unwrap();
    operator_setup(&dir, &db);
    std::fs::remove_file(&db).unwrap();
    let (passed, output) = run_as_operator("opening::create_child", &db);
    assert!(passed, "{output}");
}

/// The writer's side of [`a_directory_the_user_may_not_write_is_named`].
#[test]
#[ignore = "run as the operator by a_directory_the_user_may_not_write_is_named"]
fn create_child() {
    let Some(db) = std::env::var_os(CHILD_DB) else {
        return;
    };
    let db = Path::new(&db);
    let err = block_on(Store::open(db)).unwrap_err().to_string();
    assert_eq!(
        err,
        format!(
            "cannot open the database {}: its directory {} is not writable by this user, and \
             SQLite must create {} in it",
            db.display(),
            db.parent().unwrap().display(),
            db.display()
        )
    );
}

#[test]
fn a_missing_directory_or_file_is_named() {
    let (dir, _) = temp_db();
    let db = dir.path().join("no/such/dir/x.sqlite");
    let err = block_on(Store::open(&db)).unwrap_err().to_string();
    assert_eq!(
        err,
        format!(
            "cannot open the database {}: its directory {} does not exist",
            db.display(),
            dir.path().join("no/such/dir").display()
        )
    );
    let db = dir.path().join("x.sqlite");
    assert_eq!(
        read_only_error(&db),
        format!(
            "cannot open the database {}: it does not exist",
            db.display()
        )
    );
    assert_eq!(
        read_only_error(dir.path()),
        format!(
            "cannot open the database {}: it is not a regular file",
            dir.path().display()
        )
    );
}

#[test]
fn an_empty_or_foreign_file_is_named() {
    let (_dir, path) = temp_db();
    std::fs::write(&path, b"").unwrap();
    assert_eq!(
        read_only_error(&path),
        format!(
            "cannot open the database {}: the file is empty (a database the daemon never \
             opened)",
            path.display()
        )
    );
    std::fs::write(
        &path,
        b"difluxd export output, not a database\n".repeat(200),
    )
    .unwrap();
    let err = read_only_error(&path);
    assert_eq!(
        err,
        format!(
            "cannot open the database {}: the file is not an SQLite database",
            path.display()
        )
    );
    let err = block_on(Store::open(&path)).unwrap_err().to_string();
    assert!(err.ends_with("the file is not an SQLite database"), "{err}");

    // Another program's SQLite database is neither read nor given difluxd's tables.
    std::fs::remove_file(&path).unwrap();
    block_on(async {
        let pool = raw_pool_creating(&path).await;
        sqlx::query("CREATE TABLE notes (t TEXT)")
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
    });
    let expected = format!(
        "cannot open the database {}: it is an SQLite database, but not a difluxd one (no \
         _sqlx_migrations table)",
        path.display()
    );
    assert_eq!(read_only_error(&path), expected);
    assert_eq!(
        block_on(Store::open(&path)).unwrap_err().to_string(),
        expected
    );
}

#[test]
fn a_newer_schema_is_not_offered_a_migration() {
    let (_dir, path) = temp_db();
    block_on(create_with_future_migration(&path));
    let known = MIGRATIONS.last().unwrap().0;
    let expected = format!(
        "the database {} has schema version 99, newer than this difluxd knows ({known}): use \
         the difluxd version that wrote it, or a newer one",
        path.display()
    );
    assert_eq!(read_only_error(&path), expected);
    assert_eq!(
        block_on(Store::open(&path)).unwrap_err().to_string(),
        expected
    );
}

#[test]
fn an_older_schema_read_only_says_how_to_migrate() {
    let (_dir, path) = temp_db();
    block_on(async {
        Store::open(&path).await.unwrap().close().await;
        let pool = raw_pool(&path).await;
        let newest = MIGRATIONS.last().unwrap().0;
        sqlx::query("DELETE FROM _sqlx_migrations WHERE version = ?")
            .bind(newest)
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
    });
    let known = MIGRATIONS.last().unwrap().0;
    assert_eq!(
        read_only_error(&path),
        format!(
            "the database {} has schema version {}, older than this difluxd's ({known}): \
             start the daemon (or `difluxd observe`) once to migrate it",
            path.display(),
            MIGRATIONS[MIGRATIONS.len() - 2].0
        )
    );
}

#[test]
fn a_database_error_is_said_once() {
    let (_dir, path) = temp_db();
    block_on(async {
        let store = Store::open(&path).await.unwrap();
        store.close().await;
        let ro = Store::open_read_only(&path).await.unwrap();
        let err = ro
            .record_attempt(&Attempt {
                scheduled_at: None,
                at: ts("2026-12-12T17:02Z"),
                outcome: Outcome::Skipped,
                stage: "schedule".into(),
                reason: "test".into(),
                observation_id: None,
            })
            .await
            .unwrap_err();
        assert!(
            std::error::Error::source(&err).is_none(),
            "no cause to repeat"
        );
        let text = err.to_string();
        assert_eq!(text.matches("readonly").count(), 1, "{text}");
        assert!(text.starts_with("database error while "), "{text}");
        assert!(!text.contains("error returned from database"), "{text}");
    });
}
