//! Stable ids (schema 5): every observation, result and attempt has a UUID, given to new rows
//! as they are stored and to older rows by the migration, and never changed.

use crate::support::*;
use diflux_store::*;
use sqlx::sqlite::SqlitePool;

/// Whether `s` is a lower-case version-4 UUID (8-4-4-4-12 hex digits, variant 10xx).
fn is_uuid_v4(s: &str) -> bool {
    let groups: Vec<&str> = s.split('-').collect();
    let lengths: Vec<usize> = groups.iter().map(|g| g.len()).collect();
    lengths == [8, 4, 4, 4, 12]
        && s.chars()
            .all(|c| c == '-' || c.is_ascii_digit() || ('a'..='f').contains(&c))
        && groups[2].starts_with('4')
        && groups[3].starts_with(['8', '9', 'a', 'b'])
}

fn distinct(uuids: &[&str]) -> bool {
    let mut v = uuids.to_vec();
    v.sort();
    v.dedup();
    v.len() == uuids.len()
}

#[tokio::test]
async fn new_rows_get_distinct_uuids_that_never_change() {
    let (_dir, path) = temp_db();
    let store = Store::open(&path).await.unwrap();
    let first = store_complete(&store, "2026-03-01T01:00:00Z", 2).await;
    let failed = begin(&store, "2026-03-02T01:00:00Z").await;
    store
        .fail_observation(failed, ts("2026-03-02T01:03:00Z"), "mark", "no mark")
        .await
        .unwrap();
    store
        .record_attempt(&Attempt {
            scheduled_at: Some(ts("2026-03-03T01:00:00Z")),
            at: ts("2026-03-03T01:00:00Z"),
            outcome: Outcome::Skipped,
            stage: "schedule".into(),
            reason: "field disturbed".into(),
            observation_id: None,
        })
        .await
        .unwrap();
    let set = store.sets(first).await.unwrap()[1].id;
    let later = ts("2026-04-01T00:00:00Z");
    let added = store
        .add_result(set, &result("exact", "2.0.0", later, VarOrientation::Hez))
        .await
        .unwrap();

    let observations = store.observation_keys().await.unwrap();
    assert_eq!(
        observations
            .iter()
            .map(|k| (k.id, k.status, k.instrument.as_str()))
            .collect::<Vec<_>>(),
        [
            (first, Status::Complete, AUTOMATIC),
            (failed, Status::Failed, AUTOMATIC)
        ]
    );
    let results = store.result_keys().await.unwrap();
    assert_eq!(results.len(), 5, "2 sets × 2 methods, and the added result");
    let last = results.last().unwrap();
    assert_eq!(
        (
            last.id,
            last.observation_id,
            last.set_index,
            last.computed_at
        ),
        (added, first, 1, later)
    );
    let attempts = store.attempt_keys().await.unwrap();
    assert_eq!(attempts.len(), 2);
    assert_eq!(
        attempts[0].observation_uuid.as_deref(),
        Some(observations[1].uuid.as_str()),
        "the failed attempt names its observation"
    );
    assert_eq!(attempts[0].attempt.outcome, Outcome::Failed);
    assert_eq!(attempts[1].observation_uuid, None);

    let all: Vec<&str> = observations
        .iter()
        .map(|k| k.uuid.as_str())
        .chain(results.iter().map(|k| k.uuid.as_str()))
        .chain(attempts.iter().map(|k| k.uuid.as_str()))
        .collect();
    assert!(all.iter().all(|u| is_uuid_v4(u)), "{all:?}");
    assert!(distinct(&all), "{all:?}");

    // Changing the other columns keeps the UUID; changing the UUID is refused.
    store.set_instrument(first, "manual").await.unwrap();
    assert_eq!(store.observation_keys().await.unwrap()[0].uuid, all[0]);
    let pool = raw_pool(&path).await;
    for table in ["observations", "results", "attempts"] {
        let sql = format!("UPDATE {table} SET uuid = 'x' WHERE id = 1");
        let err = sqlx::query(sqlx::AssertSqlSafe(sql))
            .execute(&pool)
            .await
            .unwrap_err();
        assert!(err.to_string().contains("uuid never changes"), "{err}");
    }
    pool.close().await;
}

#[tokio::test]
async fn the_migration_gives_older_rows_distinct_uuids() {
    let (_dir, path) = temp_db();
    // A database of schema 4, as the previous version left it, with rows of every kind.
    let schema_4 = migrator_of(&MIGRATIONS[..4]);
    let pool = SqlitePool::connect(&format!("sqlite://{}?mode=rwc", path.display()))
        .await
        .unwrap();
    schema_4.run(&pool).await.unwrap();
    pool.close().await;
    let old = Store::open_read_only(&path).await.unwrap_err();
    assert!(
        matches!(old, StoreError::OlderSchema { found: 4, .. }),
        "{old}"
    );
    {
        // Written through the current store's SQL would need schema 5, so by hand.
        let pool = raw_pool(&path).await;
        for day in 1..=3 {
            sqlx::query(
                "INSERT INTO observations (trigger, started_at, ended_at, status, reason, station, \
                 config_text, software_version) VALUES ('manual', ?, ?, 'aborted', 'test', 'SIM', \
                 '', '0')",
            )
            .bind(format!("2026-01-0{day}T01:00:00.000000Z"))
            .bind(format!("2026-01-0{day}T01:05:00.000000Z"))
            .execute(&pool)
            .await
            .unwrap();
            sqlx::query(
                "INSERT INTO attempts (at, outcome, stage, reason, observation_id) \
                 VALUES (?, 'aborted', 'mark', 'test', ?)",
            )
            .bind(format!("2026-01-0{day}T01:05:00.000000Z"))
            .bind(day)
            .execute(&pool)
            .await
            .unwrap();
        }
        pool.close().await;
    }

    let store = Store::open(&path).await.unwrap();
    let observations = store.observation_keys().await.unwrap();
    let attempts = store.attempt_keys().await.unwrap();
    assert_eq!((observations.len(), attempts.len()), (3, 3));
    let all: Vec<&str> = observations
        .iter()
        .map(|k| k.uuid.as_str())
        .chain(attempts.iter().map(|k| k.uuid.as_str()))
        .collect();
    assert!(all.iter().all(|u| is_uuid_v4(u)), "{all:?}");
    assert!(distinct(&all), "{all:?}");
    for (o, a) in observations.iter().zip(&attempts) {
        assert_eq!(a.observation_uuid.as_deref(), Some(o.uuid.as_str()));
    }
    // Rows stored after the migration get theirs from the store.
    store_complete(&store, "2026-01-04T01:00:00Z", 1).await;
    let keys = store.observation_keys().await.unwrap();
    assert!(is_uuid_v4(&keys[3].uuid));
    assert_eq!(keys[..3], observations[..]);
}
