//! Which instrument made an observation: the automatic theodolite, or a manual DI
//! theodolite whose measurements were imported to be compared with it (schema version 2).

use jiff::Timestamp;

use crate::{Ctx, ObservationId, Result, Store, StoreError, format_ts};

/// The instrument name of every observation the daemon makes itself (the column's default).
pub const AUTOMATIC: &str = "automatic";

impl Store {
    /// Records that observation `id` was made by `instrument` (e.g. `manual`).
    pub async fn set_instrument(&self, id: ObservationId, instrument: &str) -> Result<()> {
        let name = instrument.trim();
        if name.is_empty() || name.len() > 64 {
            return Err(StoreError::Invalid(format!(
                "instrument name {instrument:?} (1 to 64 characters)"
            )));
        }
        let changed = sqlx::query("UPDATE observations SET instrument = ? WHERE id = ?")
            .bind(name)
            .bind(id)
            .execute(&self.pool)
            .await
            .ctx("recording an observation's instrument")?
            .rows_affected();
        if changed == 0 {
            return Err(StoreError::NoSuchObservation(id));
        }
        Ok(())
    }

    /// Returns the instrument of observation `id`.
    pub async fn instrument(&self, id: ObservationId) -> Result<String> {
        sqlx::query_scalar("SELECT instrument FROM observations WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .ctx("reading an observation's instrument")?
            .ok_or(StoreError::NoSuchObservation(id))
    }

    /// Returns (observation id, instrument) of each observation that started in `[from, to)`,
    /// oldest first, in the order of [`Store::observations_between`].
    pub async fn instruments_between(
        &self,
        from: Timestamp,
        to: Timestamp,
    ) -> Result<Vec<(ObservationId, String)>> {
        let rows: Vec<(i64, String)> = sqlx::query_as(
            "SELECT id, instrument FROM observations WHERE started_at >= ? AND started_at < ? \
             ORDER BY started_at, id",
        )
        .bind(format_ts(from))
        .bind(format_ts(to))
        .fetch_all(&self.pool)
        .await
        .ctx("listing observations' instruments")?;
        Ok(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{NewObservation, Trigger};

    fn obs(started: &str) -> NewObservation {
        NewObservation {
            scheduled_at: None,
            trigger: Trigger::Manual,
            attempt: 1,
            started_at: started.parse().unwrap(),
            station: "TST".into(),
            config_text: String::new(),
            software_version: "0".into(),
        }
    }

    #[tokio::test]
    async fn instruments_default_to_automatic_and_can_be_set() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("t.sqlite")).await.unwrap();
        let a = store
            .begin_observation(&obs("2026-01-01T01:00:00Z"))
            .await
            .unwrap();
        store
            .abort_observation(a, "2026-01-01T01:01:00Z".parse().unwrap(), "mark", "test")
            .await
            .unwrap();
        let b = store
            .begin_observation(&obs("2026-01-02T01:00:00Z"))
            .await
            .unwrap();
        store.set_instrument(b, "manual").await.unwrap();
        assert_eq!(store.instrument(a).await.unwrap(), AUTOMATIC);
        assert_eq!(store.instrument(b).await.unwrap(), "manual");
        let all = store
            .instruments_between(
                "2026-01-01T00:00:00Z".parse().unwrap(),
                "2026-01-03T00:00:00Z".parse().unwrap(),
            )
            .await
            .unwrap();
        assert_eq!(
            all,
            vec![(a, AUTOMATIC.to_string()), (b, "manual".to_string())]
        );
        assert!(matches!(
            store.set_instrument(99, "manual").await,
            Err(StoreError::NoSuchObservation(99))
        ));
        assert!(matches!(
            store.set_instrument(b, " ").await,
            Err(StoreError::Invalid(_))
        ));
        assert!(matches!(
            store.instrument(99).await,
            Err(StoreError::NoSuchObservation(99))
        ));
    }
}
