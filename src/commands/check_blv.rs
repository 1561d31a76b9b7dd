//! `difluxd check-blv`: INTERMAGNET baseline files (IBFV2.00) checked against the format
//! description, every problem of every file at once.

use anyhow::{Result, bail};
use diflux_formats::blv::{self, CheckOptions, Severity};
use std::path::PathBuf;

/// Arguments of `difluxd check-blv`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The BLV files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Require an adopted baseline for every day of the year (otherwise a missing day is a
    /// warning).
    #[arg(long)]
    pub full_year: bool,
}

/// Prints `FILE:LINE:COLUMN: error|warning: …` for every problem and a summary per file;
/// fails when any file has an error.
pub fn run(args: &Args) -> Result<()> {
    let options = CheckOptions {
        full_year: args.full_year,
    };
    let mut failed = 0;
    for path in &args.files {
        let name = path.display();
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => {
                println!("{name}: error: cannot read: {e}");
                failed += 1;
                continue;
            }
        };
        // Non-ASCII bytes are reported by the checker where they are.
        let text = String::from_utf8_lossy(&bytes);
        let checked = blv::check_all(&text, options);
        for p in &checked.problems {
            println!("{name}:{p}");
        }
        let errors = checked.of(Severity::Error).count();
        let warnings = checked.of(Severity::Warning).count();
        match &checked.file {
            Some(f) => println!(
                "{name}: IBFV2.00 {} {} {}: {} observed, {} adopted days, {warnings} warnings",
                f.components.code(),
                f.iaga,
                f.year,
                f.observed.len(),
                f.adopted.len()
            ),
            None => {
                println!("{name}: {errors} errors, {warnings} warnings");
                failed += 1;
            }
        }
    }
    if failed > 0 {
        bail!(
            "{failed} of {} files do not follow IBFV2.00",
            args.files.len()
        );
    }
    Ok(())
}
