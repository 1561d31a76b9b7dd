//! An observation whose record the database refuses (another program holds its write lock
//! past every retry) is kept in the journal, its outcome stands, and it is stored once the
//! database takes writes again.

use crate::support::{attempt_in, config_for, start};
use diflux_station::observation::Outcome;
use diflux_store::{Backoff, Entry, Status, Store, StoreOptions};
use sqlx::Connection;
use std::time::Duration;

/// Options that give up within a fraction of a second, so that the refusal is met at once.
fn impatient() -> StoreOptions {
    StoreOptions {
        busy_timeout: Duration::from_millis(50),
        retry: Backoff {
            attempts: 2,
            first_delay: Duration::from_millis(10),
            max_delay: Duration::from_millis(10),
        },
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_finished_observation_the_database_refuses_waits_in_the_journal() {
    let bench = start("refused", 20.0).await;
    let config = config_for(&bench);
    let path = bench.dir.path().join("refused.sqlite");
    let store = Store::open_with(&path, impatient()).await.unwrap();
    // Another program takes the write lock once the observation has begun, and holds it
    // until the observation has ended.
    let (release, released) = tokio::sync::oneshot::channel::<()>();
    let locker = tokio::spawn({
        let url = format!("sqlite://{}", path.display());
        async move {
            let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
            loop {
                let running: i64 = sqlx::query_scalar(
                    "SELECT count(*) FROM observations WHERE status = 'running'",
                )
                .fetch_one(&mut conn)
                .await
                .unwrap();
                if running > 0 {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            sqlx::query("BEGIN IMMEDIATE")
                .execute(&mut conn)
                .await
                .unwrap();
            let _ = released.await;
            sqlx::query("COMMIT").execute(&mut conn).await.unwrap();
        }
    });

    let outcome = attempt_in(&bench, &config, &store).await;
    let Outcome::Complete { id, sets, .. } = outcome else {
        panic!("the outcome stands: {outcome:?}")
    };
    let pending = store.journal().pending().unwrap();
    assert!(
        matches!(&pending[0].entry, Ok(Entry::Finished { id: kept, .. }) if *kept == id),
        "{:?}",
        pending.iter().map(|k| k.describe()).collect::<Vec<_>>()
    );
    assert_eq!(
        store.observation(id).await.unwrap().unwrap().summary.status,
        Status::Running,
        "not in the database yet"
    );

    release.send(()).unwrap();
    locker.await.unwrap();
    let replayed = store.replay().await.unwrap();
    assert!(replayed.waiting.is_empty(), "{replayed:?}");
    let stored = store.observation(id).await.unwrap().unwrap();
    assert_eq!(stored.summary.status, Status::Complete);
    assert_eq!(stored.sets.len(), sets.len());
    assert!(store.journal().pending().unwrap().is_empty());
}
