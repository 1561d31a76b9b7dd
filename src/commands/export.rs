//! `difluxd export`: the baselines of a date range as an IBFV2.00 file, CSV or JSON.

use anyhow::Result;
use diflux_reports::export::{BlvOptions, ObservedLines};
use diflux_reports::{
    AdoptFile, DateRange, ObservationSource, ReportError, adopt, export, load_sets,
};
use diflux_store::Store;
use std::path::{Path, PathBuf};

use super::network::SourceArgs;

/// Export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// INTERMAGNET baseline file IBFV2.00 (one year at most).
    Blv,
    /// Every per-set quantity, one line per set.
    Csv,
    /// Every per-set quantity and the quality flags, one object per set.
    Json,
}

/// Arguments of `difluxd export`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The station database, or the central store and a station.
    #[command(flatten)]
    pub source: SourceArgs,
    /// What to write.
    #[arg(long, value_enum)]
    pub format: Format,
    /// First day (YYYY-MM-DD, UTC).
    #[arg(long)]
    pub from: String,
    /// Last day, included (YYYY-MM-DD, UTC).
    #[arg(long)]
    pub to: String,
    /// Output file; default standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Adoption configuration (TOML: `[adopt]` and `[[discontinuity]]`); default a robust
    /// straight line fitted to the automatic instrument's sets.
    #[arg(long)]
    pub adopt_config: Option<PathBuf>,
    /// BLV observed baselines: `every-set` (one line per set), `daily-mean` (one line per
    /// day, the mean of its good sets) or `nearest=HH:MM` (one line per day, its good set
    /// nearest that UTC time). One line per day is what readers that key baselines by day
    /// (MagPy) keep whole.
    #[arg(long, default_value = "every-set", value_parser = ObservedLines::parse)]
    pub blv_observed: ObservedLines,
}

/// Opens an existing database read-only (the store says what is wrong with a file it cannot
/// read: missing, empty, not a database, of another schema).
pub fn open(db: &Path) -> Result<(tokio::runtime::Runtime, Store)> {
    let rt = crate::runtime()?;
    let store = rt.block_on(Store::open_read_only(db))?;
    Ok((rt, store))
}

/// Loads the range, refusing an empty one.
pub fn load(
    rt: &tokio::runtime::Runtime,
    source: &impl ObservationSource,
    range: &DateRange,
) -> Result<Vec<diflux_reports::SetRow>> {
    let (rows, observations) = rt.block_on(load_sets(source, range))?;
    if rows.is_empty() {
        return Err(ReportError::EmptyRange {
            from: range.from.to_string(),
            to: range.to.to_string(),
            db: source.describe(),
            observations,
        }
        .into());
    }
    Ok(rows)
}

/// The adoption configuration file, or the defaults.
pub fn adopt_file(path: Option<&Path>) -> Result<AdoptFile> {
    Ok(match path {
        Some(p) => AdoptFile::read(p)?,
        None => AdoptFile::default(),
    })
}

/// Runs the export.
pub fn run(args: &Args) -> Result<()> {
    let range = DateRange::parse(&args.from, &args.to)?;
    let config = adopt_file(args.adopt_config.as_deref())?;
    let (rt, source) = args.source.open()?;
    let rows = load(&rt, &source, &range)?;
    let text = match args.format {
        Format::Blv => export::blv(
            &rows,
            &adopt(&rows, &config)?,
            &range,
            &BlvOptions {
                observed: args.blv_observed,
            },
        )?,
        Format::Csv => export::csv(&rows),
        Format::Json => export::json(&rows, &range),
    };
    crate::output::write_product(args.out.as_deref(), &text, args.source.db.as_deref())
}
