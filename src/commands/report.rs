//! `difluxd report`: one night's observations in full.

use anyhow::Result;
use diflux_reports::{data::parse_date, report};

use super::network::SourceArgs;

/// Arguments of `difluxd report`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The station database, or the central store and a station.
    #[command(flatten)]
    pub source: SourceArgs,
    /// The night: observations started on this UTC date (YYYY-MM-DD).
    #[arg(long)]
    pub night: String,
}

/// Prints the report.
pub fn run(args: &Args) -> Result<()> {
    let night = parse_date(&args.night)?;
    let (rt, source) = args.source.open()?;
    let text = rt.block_on(report::night(&source, night))?;
    crate::output::stdout_text(&text);
    Ok(())
}
