//! `difluxd plot`: the baseline series, the adopted baseline, manual checks and the
//! instrument's health as an SVG file.

use anyhow::{Result, bail};
use diflux_reports::data::utc_date;
use diflux_reports::{DateRange, adopt, plot};
use std::path::PathBuf;

use super::export::{adopt_file, load};
use super::network::SourceArgs;

/// Arguments of `difluxd plot`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The station database, or the central store and a station.
    #[command(flatten)]
    pub source: SourceArgs,
    /// The SVG file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// First day (YYYY-MM-DD, UTC); default the first stored set's day.
    #[arg(long)]
    pub from: Option<String>,
    /// Last day, included; default the last stored set's day.
    #[arg(long)]
    pub to: Option<String>,
    /// Adoption configuration (as for `export`).
    #[arg(long)]
    pub adopt_config: Option<PathBuf>,
}

/// Draws the plot.
pub fn run(args: &Args) -> Result<()> {
    if args.out.extension().is_none_or(|e| e != "svg") {
        bail!(
            "--out {}: the plot is written as SVG (FILE.svg)",
            args.out.display()
        );
    }
    let config = adopt_file(args.adopt_config.as_deref())?;
    // Validate what was given before touching the database.
    let given = DateRange::parse(
        args.from.as_deref().unwrap_or("1970-01-01"),
        args.to.as_deref().unwrap_or("2999-12-31"),
    )?;
    let (rt, source) = args.source.open()?;
    let mut rows = load(&rt, &source, &given)?;
    let range = DateRange {
        from: match &args.from {
            Some(_) => given.from,
            None => utc_date(rows[0].result.reference_time),
        },
        to: match &args.to {
            Some(_) => given.to,
            None => utc_date(rows[rows.len() - 1].result.reference_time),
        },
    };
    rows.retain(|r| {
        r.result.reference_time >= range.start() && r.result.reference_time < range.end()
    });
    let a = adopt(&rows, &config)?;
    crate::output::write_file(
        &args.out,
        &plot::svg(&rows, &a, &range)?,
        args.source.db.as_deref(),
    )
}
