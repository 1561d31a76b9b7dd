//! Imported files, by content (schema version 6): a manual DI file is stored once, whatever
//! its name, and a second import of it finds the first.

use jiff::Timestamp;
use sha2::{Digest, Sha256};

use crate::error::{Ctx, Result};
use crate::rows::{col, format_ts, parse_ts};
use crate::{CompletedObservation, NewObservation, ObservationId, Store, StoreError};

/// Returns the key an imported file is known by: the SHA-256 of its bytes, in hex.
pub fn content_key(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// What [`Store::import_observation`] did with a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Imported {
    /// It was stored as this observation.
    Stored(ObservationId),
    /// Its content was imported before.
    Already {
        /// The observation the first import stored.
        observation_id: ObservationId,
        /// The file it was first imported from.
        file: String,
        /// When.
        imported_at: Timestamp,
    },
}

impl Store {
    /// Stores an imported measurement as a complete observation of `instrument`, in one
    /// transaction with the record of its file, unless a file of the same content (`key`,
    /// from [`content_key`]) was imported before. The observation is never `running`, so an
    /// import neither waits for nor disturbs the daemon's observation.
    pub async fn import_observation(
        &self,
        began: &NewObservation,
        completed: &CompletedObservation,
        instrument: &str,
        key: &str,
        file: &str,
    ) -> Result<Imported> {
        let name = instrument.trim();
        if name.is_empty() || name.len() > 64 {
            return Err(StoreError::Invalid(format!(
                "instrument name {instrument:?} (1 to 64 characters)"
            )));
        }
        let mut tx = self.write_tx("starting an import").await?;
        let before = sqlx::query(
            "SELECT observation_id, file, imported_at FROM imports WHERE content_sha256 = ?",
        )
        .bind(key)
        .fetch_optional(&mut *tx)
        .await
        .ctx("looking for an earlier import of the file")?;
        if let Some(r) = before {
            return Ok(Imported::Already {
                observation_id: col(&r, "observation_id")?,
                file: col(&r, "file")?,
                imported_at: parse_ts(col(&r, "imported_at")?)?,
            });
        }
        let id = self.insert_finished(&mut tx, began, completed).await?;
        sqlx::query("UPDATE observations SET instrument = ? WHERE id = ?")
            .bind(name)
            .bind(id)
            .execute(&mut *tx)
            .await
            .ctx("recording an observation's instrument")?;
        sqlx::query(
            "INSERT INTO imports (content_sha256, observation_id, file, imported_at) \
             VALUES (?, ?, ?, ?)",
        )
        .bind(key)
        .bind(id)
        .bind(file)
        .bind(format_ts(Timestamp::now()))
        .execute(&mut *tx)
        .await
        .ctx("recording the imported file")?;
        tx.commit().await.ctx("committing an import")?;
        Ok(Imported::Stored(id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_is_the_sha256_of_the_content() {
        assert_eq!(
            content_key(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
