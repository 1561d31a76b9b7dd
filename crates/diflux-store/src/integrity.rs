//! SQLite's own check of the database file, for the soak run and the operator's checks after a
//! fault.

use crate::{Ctx, Result, Store};

impl Store {
    /// Runs SQLite's `integrity_check` and returns its verdict: `ok`, or the problems it
    /// found, one per line.
    pub async fn integrity_check(&self) -> Result<String> {
        let rows: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
            .fetch_all(&self.pool)
            .await
            .ctx("checking the database's integrity")?;
        Ok(rows.join("\n"))
    }
}
