//! `difluxd reprocess`: re-reduce stored observations from their raw readings with this
//! version's reduction; new results go beside the old ones.

use crate::settings;
use anyhow::{Context, Result};
use diflux_store::Store;
use std::path::{Path, PathBuf};

/// Re-reduces the observations that started between `from` and `to` (dates, UTC).
pub fn run(path: &Path, db: Option<PathBuf>, from: &str, to: &str) -> Result<()> {
    let settings = settings::load_or_fail(path)?;
    let db = db.unwrap_or_else(|| settings.config.database.path.clone());
    let day = |s: &str| -> Result<jiff::Timestamp> {
        let d: jiff::civil::Date = s
            .parse()
            .with_context(|| format!("{s:?} is not a date (YYYY-MM-DD)"))?;
        Ok(jiff::tz::TimeZone::UTC.to_timestamp(d.at(0, 0, 0, 0))?)
    };
    let (from, to) = (day(from)?, day(to)? + jiff::SignedDuration::from_hours(24));
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let store = Store::open(&db).await?;
        let s = diflux_pipeline::reprocess::reprocess(&store, from, to, &settings.config).await?;
        println!(
            "{} set(s): {} new result(s) with {}, {} already current, {} refused",
            s.sets,
            s.added,
            diflux_pipeline::ALGORITHM_VERSION,
            s.current,
            s.refused.len()
        );
        for (id, why) in &s.refused {
            println!("  {id}: {why}");
        }
        Ok(())
    })
}
