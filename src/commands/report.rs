//! `difluxd report`: one night's observations in full.

use anyhow::Result;
use diflux_reports::{data::parse_date, report};
use std::path::PathBuf;

use super::export::open;

/// Arguments of `difluxd report`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The station database.
    #[arg(long)]
    pub db: PathBuf,
    /// The night: observations started on this UTC date (YYYY-MM-DD).
    #[arg(long)]
    pub night: String,
}

/// Prints the report.
pub fn run(args: &Args) -> Result<()> {
    let night = parse_date(&args.night)?;
    let (rt, store) = open(&args.db)?;
    let text = rt.block_on(report::night(&store, night))?;
    crate::output::stdout_text(&text);
    Ok(())
}
