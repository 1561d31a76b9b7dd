//! Writes that wait for a busy database, and the journal that keeps what the database cannot
//! take (locked past every retry, a full disk) until it can.

use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

use crate::support::*;
use diflux_store::*;
use sqlx::pool::PoolConnection;

/// Options that give up quickly, so that a locked database is met within the test.
fn impatient() -> StoreOptions {
    StoreOptions {
        busy_timeout: Duration::from_millis(50),
        retry: Backoff {
            attempts: 3,
            first_delay: Duration::from_millis(10),
            max_delay: Duration::from_millis(20),
        },
    }
}

/// Takes the database's write lock on a connection of another pool, as another program
/// (a backup, an operator's `sqlite3`) would, and keeps it until the connection commits.
async fn hold_write_lock(path: &Path) -> PoolConnection<sqlx::Sqlite> {
    let pool = raw_pool(path).await;
    let mut conn = pool.acquire().await.unwrap();
    sqlx::query("BEGIN IMMEDIATE")
        .execute(&mut *conn)
        .await
        .unwrap();
    conn
}

async fn release(mut conn: PoolConnection<sqlx::Sqlite>) {
    sqlx::query("COMMIT").execute(&mut *conn).await.unwrap();
}

fn finished(id: ObservationId, at: &str, sets: u32) -> Entry {
    Entry::Finished {
        id,
        observation: new_observation(at, at),
        completed: completed(sets, ts(at), VarOrientation::Hez),
    }
}

async fn status_of(store: &Store, id: ObservationId) -> Status {
    store.observation(id).await.unwrap().unwrap().summary.status
}

#[tokio::test]
async fn a_write_waits_for_another_writer_instead_of_failing() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    let held = hold_write_lock(&path).await;
    let releaser = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(1500)).await;
        release(held).await;
    });
    // Reads, then writes: begun deferred, SQLite refused the upgrade at once.
    let id = store
        .begin_observation(&new_observation("2026-12-12T17:00Z", "2026-12-12T17:00Z"))
        .await
        .expect("waits for the other writer, within the busy timeout");
    releaser.await.unwrap();
    let obs = completed(1, ts("2026-12-12T17:00Z"), VarOrientation::Hez);
    let held = hold_write_lock(&path).await;
    let releaser = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(1500)).await;
        release(held).await;
    });
    store.finish_observation(id, &obs).await.unwrap();
    releaser.await.unwrap();
    assert_eq!(status_of(&store, id).await, Status::Complete);
}

#[tokio::test]
async fn a_locked_database_keeps_the_observation_until_it_can_be_stored() {
    let (_dir, path) = temp_db();
    let store = Store::open_with(&path, impatient()).await.unwrap();
    let journal = Journal::beside(&path);
    let id = begin(&store, "2026-12-12T17:00Z").await;
    let held = hold_write_lock(&path).await;

    let saved = store.save(finished(id, "2026-12-12T17:00Z", 2)).await;
    let Saved::Kept { file, error } = saved else {
        panic!("kept in the journal: {saved:?}")
    };
    assert!(error.is_transient(), "{error}");
    assert!(error.to_string().contains("database is locked"), "{error}");
    assert!(file.starts_with(journal.dir()) && file.exists());
    let pending = journal.pending().unwrap();
    assert_eq!(pending.len(), 1);
    assert!(
        pending[0].describe().starts_with(&format!(
            "observation {id} of SIM started 2026-12-12T17:00:00Z"
        )),
        "{}",
        pending[0].describe()
    );

    // Still locked: nothing stored, nothing lost.
    let replayed = store.replay().await.unwrap();
    assert!(replayed.stored.is_empty());
    assert_eq!(replayed.waiting.len(), 1);
    assert_eq!(status_of(&store, id).await, Status::Running);

    release(held).await;
    let replayed = store.replay().await.unwrap();
    assert_eq!(replayed.stored.len(), 1, "{replayed:?}");
    assert!(replayed.waiting.is_empty());
    assert!(journal.pending().unwrap().is_empty());
    assert!(!file.exists());
    let rec = store.observation(id).await.unwrap().unwrap();
    assert_eq!(rec.summary.status, Status::Complete);
    assert_eq!(rec.sets.len(), 2);
    assert_eq!(rec.sets[1].readings.len(), 10);
}

#[tokio::test]
async fn a_kept_observation_outlives_its_process_and_recovery() {
    let (_dir, path) = temp_db();
    let store = Store::open_with(&path, impatient()).await.unwrap();
    let id = begin(&store, "2026-12-12T17:00Z").await;
    let failed = {
        let held = hold_write_lock(&path).await;
        assert!(matches!(
            store.save(finished(id, "2026-12-12T17:00Z", 1)).await,
            Saved::Kept { .. }
        ));
        let attempt = Attempt {
            scheduled_at: Some(ts("2026-12-12T17:00Z")),
            at: ts("2026-12-12T17:10Z"),
            outcome: Outcome::Failed,
            stage: "reduction".into(),
            reason: "a set could not be reduced".into(),
            observation_id: Some(id),
        };
        assert!(matches!(
            store.save(Entry::Attempt { attempt }).await,
            Saved::Kept { .. }
        ));
        release(held).await;
        // The daemon dies here; its journal stays on disk.
        drop(store);
        id
    };

    // The next start: recovery finds the row running and marks it aborted; the journal
    // then completes it after all.
    let store = open_holding(&path).await;
    assert_eq!(
        store.recover(ts("2026-12-12T18:00Z")).await.unwrap(),
        vec![failed]
    );
    let replayed = store.replay().await.unwrap();
    assert_eq!(replayed.stored.len(), 2, "{replayed:?}");
    assert_eq!(status_of(&store, failed).await, Status::Complete);
    let attempts = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(
        attempts
            .iter()
            .map(|a| (a.outcome, a.stage.as_str()))
            .collect::<Vec<_>>(),
        [(Outcome::Failed, "reduction")],
        "recovery's aborted attempt is gone, the kept one stored"
    );
}

#[tokio::test]
async fn a_write_that_reached_the_database_is_not_stored_twice() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    let id = begin(&store, "2026-12-12T17:00Z").await;
    let none = HashMap::new();
    let entry = finished(id, "2026-12-12T17:00Z", 1);
    assert_eq!(
        store.apply(&entry, &none).await.unwrap(),
        Applied::Stored(Some(id))
    );
    assert_eq!(
        store.apply(&entry, &none).await.unwrap(),
        Applied::AlreadyStored
    );
    let attempt = Entry::Attempt {
        attempt: Attempt {
            scheduled_at: None,
            at: ts("2026-12-12T17:30Z"),
            outcome: Outcome::Skipped,
            stage: "schedule".into(),
            reason: "field disturbed".into(),
            observation_id: None,
        },
    };
    assert_eq!(
        store.apply(&attempt, &none).await.unwrap(),
        Applied::Stored(None)
    );
    assert_eq!(
        store.apply(&attempt, &none).await.unwrap(),
        Applied::AlreadyStored
    );
    let b = begin(&store, "2026-12-12T19:00Z").await;
    let ended = Entry::Ended {
        id: b,
        observation: new_observation("2026-12-12T19:00Z", "2026-12-12T19:00Z"),
        at: ts("2026-12-12T19:05Z"),
        outcome: Outcome::Failed,
        stage: "mark".into(),
        reason: "no mark".into(),
    };
    assert_eq!(
        store.apply(&ended, &none).await.unwrap(),
        Applied::Stored(Some(b))
    );
    assert_eq!(
        store.apply(&ended, &none).await.unwrap(),
        Applied::AlreadyStored
    );
    assert_eq!(status_of(&store, b).await, Status::Failed);
    let attempts = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(attempts.len(), 2, "one skipped, one failed");
}

#[tokio::test]
async fn a_database_that_lost_the_row_records_the_observation_anew() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    let journal = Journal::beside(&path);
    // Kept by a process whose database was since replaced by an older copy.
    journal
        .keep(&finished(41, "2026-12-12T17:00Z", 1), "disk full")
        .unwrap();
    let attempt = Attempt {
        scheduled_at: Some(ts("2026-12-12T17:00Z")),
        at: ts("2026-12-12T17:10Z"),
        outcome: Outcome::Failed,
        stage: "reduction".into(),
        reason: "a set could not be reduced".into(),
        observation_id: Some(41),
    };
    journal
        .keep(&Entry::Attempt { attempt }, "disk full")
        .unwrap();
    let replayed = store.replay().await.unwrap();
    assert_eq!(replayed.stored.len(), 2, "{replayed:?}");
    let last = store.last_observation().await.unwrap().unwrap();
    assert_eq!(
        (last.status, last.started_at),
        (Status::Complete, ts("2026-12-12T17:00Z"))
    );
    let attempts = store
        .attempts_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T00:00Z"))
        .await
        .unwrap();
    assert_eq!(
        attempts[0].observation_id,
        Some(last.id),
        "the attempt follows"
    );
}

#[tokio::test]
async fn an_unreadable_journal_file_stays_and_is_reported() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    let journal = Journal::beside(&path);
    journal
        .keep(&finished(1, "2026-12-12T17:00Z", 1), "disk full")
        .unwrap();
    let bad = journal
        .dir()
        .join("20261212T000000.000000Z-1-0-finished-9.json");
    std::fs::write(&bad, b"{ not json").unwrap();
    let replayed = store.replay().await.unwrap();
    assert_eq!(replayed.stored.len(), 1);
    assert_eq!(replayed.waiting.len(), 1);
    assert!(
        replayed.waiting[0].contains("an unreadable journal entry"),
        "{:?}",
        replayed.waiting
    );
    assert!(bad.exists(), "never removed unread");
}

const FULL_DISK_DB: &str = "DIFLUX_STORE_FULL_DISK_DB";

#[test]
fn a_full_disk_keeps_the_observation_in_the_journal() {
    let (_dir, path) = temp_db();
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "journal::full_disk_child",
            "--ignored",
            "--nocapture",
        ])
        .env(FULL_DISK_DB, &path)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(text.contains("kept:"), "{text}");
    // And the database holds the observation once the space is back.
    block_on(async {
        let store = Store::open_read_only(&path).await.unwrap();
        let last = store.last_observation().await.unwrap().unwrap();
        assert_eq!(last.status, Status::Complete);
        assert_eq!(store.sets(last.id).await.unwrap().len(), 2);
    });
}

/// The process of [`a_full_disk_keeps_the_observation_in_the_journal`]. A file size limit
/// (RLIMIT_FSIZE) stands in for a full disk: SQLite's write of the observation fails as it
/// would with no space left, while the journal's smaller file still fits.
#[test]
#[ignore = "run as a child process by a_full_disk_keeps_the_observation_in_the_journal"]
fn full_disk_child() {
    use rustix::process::{Resource, Rlimit, getrlimit, setrlimit};
    let Some(path) = std::env::var_os(FULL_DISK_DB) else {
        return;
    };
    let path = Path::new(&path).to_path_buf();
    block_on(async {
        // Past the limit a write fails with EFBIG instead of killing the process.
        let _ignored = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::from_raw(
            25, // SIGXFSZ
        ))
        .unwrap();
        let store = Store::open_with(&path, impatient()).await.unwrap();
        let id = begin(&store, "2026-12-12T17:00Z").await;
        // Start the write-ahead log afresh, so that the observation must grow it.
        let pool = raw_pool(&path).await;
        sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
        let unlimited = getrlimit(Resource::Fsize);
        setrlimit(
            Resource::Fsize,
            Rlimit {
                current: Some(48 * 1024),
                maximum: unlimited.maximum,
            },
        )
        .unwrap();
        let saved = store.save(finished(id, "2026-12-12T17:00Z", 2)).await;
        let Saved::Kept { file, error } = &saved else {
            panic!("kept in the journal: {saved:?}")
        };
        println!("kept: {} ({error})", file.display());
        assert!(error.is_transient(), "{error}");
        assert_eq!(status_of(&store, id).await, Status::Running);
        // Space again.
        setrlimit(Resource::Fsize, unlimited).unwrap();
        let replayed = store.replay().await.unwrap();
        assert_eq!(replayed.stored.len(), 1, "{replayed:?}");
        assert_eq!(status_of(&store, id).await, Status::Complete);
        store.close().await;
    });
}
