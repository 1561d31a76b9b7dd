//! `difluxd reprocess`: re-reduce stored observations from their raw readings with this
//! version's reduction; new results go beside the old ones.

use crate::output::outln;
use crate::settings;
use anyhow::Result;
use diflux_store::Store;
use std::path::{Path, PathBuf};

/// Re-reduces the observations that started between `from` and `to` (dates, UTC).
pub fn run(path: &Path, db: Option<PathBuf>, from: &str, to: &str) -> Result<()> {
    let settings = settings::load_or_fail(path)?;
    let db = db.unwrap_or_else(|| settings.config.database.path.clone());
    // The same days as `export`'s, refused alike when they are not dates or are reversed.
    let range = diflux_reports::DateRange::parse(from, to)?;
    let (from, to) = (range.start(), range.end());
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let store = Store::open(&db).await?;
        let s = diflux_pipeline::reprocess::reprocess(&store, from, to, &settings.config).await?;
        outln!(
            "{} set(s): {} new result(s) with {}, {} already current, {} refused",
            s.sets,
            s.added,
            diflux_pipeline::ALGORITHM_VERSION,
            s.current,
            s.refused.len()
        );
        for (id, why) in &s.refused {
            outln!("  {id}: {why}");
        }
        Ok(())
    })
}
