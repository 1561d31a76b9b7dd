//! difluxd: station daemon for the automatic fluxgate theodolite (DI-flux).

mod commands;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Station daemon for the automatic fluxgate theodolite.
#[derive(Debug, Parser)]
#[command(name = "difluxd", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Reduce one set of readings (reduce format v1, JSON) and print the result as JSON.
    Reduce {
        /// The set file, or `-` for standard input.
        file: PathBuf,
        /// Reduction method; default: the file's `method`, else exact.
        #[arg(long, value_enum)]
        method: Option<commands::reduce::MethodArg>,
    },
    /// Reproduce the seed paper's simulation experiments (Table 5, Figs. 4 and 5).
    Paper {
        /// Grid points per axis of the two-stop sweeps.
        #[arg(long, default_value_t = 61)]
        grid: usize,
        /// Random sets per error bound.
        #[arg(long, default_value_t = 1000)]
        sets: usize,
        /// Seed of the random sweep.
        #[arg(long, default_value_t = 2020)]
        seed: u64,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Reduce { file, method } => commands::reduce::run(&file, method),
        Command::Paper { grid, sets, seed } => commands::paper::run(grid, sets, seed),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("difluxd: {e:#}");
            ExitCode::FAILURE
        }
    }
}
