//! `difluxd sync`: sends the network's central store what this station's database holds and
//! the store does not, and says what it sent, what was there already and what is left.

use crate::settings;
use anyhow::{Context, Result, anyhow};
use diflux_central::{Central, SyncReport, sync};
use diflux_store::Store;
use std::path::{Path, PathBuf};

/// The report's lines: the counts per kind sent, already there, and left to send.
fn report_lines(report: &SyncReport) -> String {
    let batches = match report.batches {
        1 => "1 batch".to_string(),
        n => format!("{n} batches"),
    };
    let running = match report.running {
        0 => String::new(),
        1 => " (1 observation still running)".to_string(),
        n => format!(" ({n} observations still running)"),
    };
    format!(
        "sent           {} in {batches}\nalready there  {}\nbacklog        {}{running}",
        report.sent, report.already_there, report.backlog
    )
}

/// Syncs the database of the configuration at `path` (or `db`) into its `[central]` store.
pub fn run(path: &Path, db: Option<PathBuf>) -> Result<()> {
    let settings = settings::load_or_fail(path)?;
    let central_config = settings.central.clone().with_context(|| {
        format!(
            "{}: no [central] section: the central store is not configured",
            path.display()
        )
    })?;
    let db = db.unwrap_or_else(|| settings.config.database.path.clone());
    let station = settings.config.station.iaga_code.clone();
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let store = Store::open(&db)
            .await
            .with_context(|| format!("cannot open the database {}", db.display()))?;
        let central = Central::connect_station(&central_config).await?;
        println!(
            "central store  {} (station {station})",
            central_config.server()
        );
        let result = sync(&store, &central, &station, central_config.batch_size).await;
        central.close().await;
        store.close().await;
        match result {
            Ok(report) => {
                println!("{}", report_lines(&report));
                Ok(())
            }
            Err(e) => Err(anyhow!(
                "the sync stopped: {}\n{}\n(the next sync sends the rest)",
                e.error,
                report_lines(&e.report)
            )),
        }
    })
}
