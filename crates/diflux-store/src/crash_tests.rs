//! Interrupted writes: a cancelled task and a killed process leave either the whole
//! observation or nothing but its `running` row, which recovery turns into `aborted`.

#[path = "../tests/it/support.rs"]
mod support;

use std::process::Command;
use std::time::Duration;

use super::*;
use support::*;

const CHILD_ENV: &str = "DIFLUX_STORE_CRASH_DB";

/// The rows in plans, sets, readings and results, through the store's own pool.
async fn counts(store: &Store) -> (i64, i64, i64, i64) {
    let one = |sql: &'static str| async move {
        sqlx::query_scalar::<_, i64>(sql)
            .fetch_one(&store.pool)
            .await
            .unwrap()
    };
    (
        one("SELECT count(*) FROM plans").await,
        one("SELECT count(*) FROM sets").await,
        one("SELECT count(*) FROM readings").await,
        one("SELECT count(*) FROM results").await,
    )
}

/// After an interrupted write: nothing of the observation but its row, still `running`;
/// recovery marks it aborted and the next observation is stored normally.
async fn check_after_crash(path: &Path) {
    let store = open_holding(path).await;
    assert_eq!(counts(&store).await, (0, 0, 0, 0), "no half observation");
    let last = store.last_observation().await.unwrap().unwrap();
    assert_eq!(last.status, Status::Running);
    assert_eq!(
        store.recover(ts("2026-12-12T18:00Z")).await.unwrap(),
        vec![last.id]
    );
    let rec = store.observation(last.id).await.unwrap().unwrap();
    assert_eq!(rec.summary.status, Status::Aborted);
    assert_eq!(rec.summary.reason.as_deref(), Some(RECOVERED_REASON));
    store_complete(&store, "2026-12-12T19:00Z", 2).await;
    assert_eq!(counts(&store).await, (1, 2, 20, 4));
}

#[tokio::test]
async fn cancelled_write_stores_nothing() {
    let (_dir, path) = temp_db();
    let mut store = Store::open(&path).await.unwrap();
    let id = begin(&store, "2026-12-12T17:00Z").await;
    // Stop in the middle of the second set: plan, one set and 13 readings are written
    // inside the transaction when the future is dropped.
    store.fault = Some(Fault::HangAfterReadings(13));
    let obs = completed(2, ts("2026-12-12T17:00Z"), VarOrientation::Hez);
    let outcome = tokio::time::timeout(
        Duration::from_millis(300),
        store.finish_observation(id, &obs),
    )
    .await;
    assert!(outcome.is_err(), "the write was interrupted");
    store.close().await;
    check_after_crash(&path).await;
}

#[test]
fn killed_process_stores_nothing() {
    let (_dir, path) = temp_db();
    let status = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "crash_tests::crash_child",
            "--ignored",
            "--nocapture",
        ])
        .env(CHILD_ENV, &path)
        .status()
        .unwrap();
    assert!(!status.success(), "the child must die mid-write");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(6), "killed by SIGABRT: {status:?}");
    }
    block_on(check_after_crash(&path));
}

/// The child process of [`killed_process_stores_nothing`]: dies inside the transaction.
#[test]
#[ignore = "run as a child process by killed_process_stores_nothing"]
fn crash_child() {
    let Some(path) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    block_on(async {
        let mut store = Store::open(Path::new(&path)).await.unwrap();
        let id = begin(&store, "2026-12-12T17:00Z").await;
        store.fault = Some(Fault::AbortAfterReadings(15));
        let obs = completed(2, ts("2026-12-12T17:00Z"), VarOrientation::Hez);
        let _ = store.finish_observation(id, &obs).await;
    });
    unreachable!("the fault aborts the process inside the transaction");
}

const SAVE_CHILD_ENV: &str = "DIFLUX_STORE_SAVE_CRASH_DB";

#[test]
fn a_process_killed_while_saving_leaves_its_observation_to_the_next_start() {
    let (_dir, path) = temp_db();
    let status = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "crash_tests::save_crash_child",
            "--ignored",
            "--nocapture",
        ])
        .env(SAVE_CHILD_ENV, &path)
        .status()
        .unwrap();
    assert!(!status.success(), "the child must die mid-write");
    block_on(async {
        // What the daemon does at its next start: replay the journal, then recover.
        let store = open_holding(&path).await;
        let replayed = store.replay().await.unwrap();
        assert_eq!(replayed.stored.len(), 1, "{replayed:?}");
        assert!(
            store
                .recover(ts("2026-12-12T18:00Z"))
                .await
                .unwrap()
                .is_empty()
        );
        let last = store.last_observation().await.unwrap().unwrap();
        assert_eq!(last.status, Status::Complete);
        assert_eq!(counts(&store).await.2, 20, "every reading of both sets");
        assert!(store.journal().pending().unwrap().is_empty());
    });
}

/// The child process of the test above: dies inside the transaction of a saved observation.
#[test]
#[ignore = "run as a child process by a_process_killed_while_saving_leaves_its_observation_to_the_next_start"]
fn save_crash_child() {
    let Some(path) = std::env::var_os(SAVE_CHILD_ENV) else {
        return;
    };
    block_on(async {
        let mut store = Store::open(Path::new(&path)).await.unwrap();
        let at = "2026-12-12T17:00Z";
        let id = begin(&store, at).await;
        store.fault = Some(Fault::AbortAfterReadings(15));
        let entry = Entry::Finished {
            id,
            observation: new_observation(at, at),
            completed: completed(2, ts(at), VarOrientation::Hez),
        };
        let _ = store.save(entry).await;
    });
    unreachable!("the fault aborts the process inside the transaction");
}
