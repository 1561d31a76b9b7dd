//! difluxd: station daemon for the automatic fluxgate theodolite (DI-flux).

mod commands;
mod logging;
mod output;
mod settings;
mod signals;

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
    /// Check a configuration file: every problem, naming the key, or a summary.
    CheckConfig {
        /// The configuration file.
        file: PathBuf,
    },
    /// Connect to every configured device, read identity and status, print a table.
    Probe {
        /// The configuration file (its `[devices]` section).
        #[arg(long)]
        config: PathBuf,
    },
    /// Commissioning: read, move, stop or talk raw to one device by hand.
    Device(commands::device::Args),
    /// Run the simulated instrument standalone and print where each device is.
    #[cfg(feature = "simulator")]
    Sim {
        /// A configuration file whose `[sim]` section configures the simulator.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Directory of the device links, variometer files and truth: the simulator's own
        /// (created private if missing; an existing one must be empty or the simulator's,
        /// owned by this user and writable by no other). Default: a new private directory
        /// under the system's temporary directory, removed when the simulator stops.
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// Run one observation now and store it: on the instrument of `--config`, or with
    /// `--simulate` on the built-in simulated station (no file needed).
    Observe {
        /// Use the built-in simulated station and instrument.
        #[arg(long)]
        simulate: bool,
        /// Configuration file.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Database file (default: the configuration's `database.path`).
        #[arg(long)]
        db: Option<PathBuf>,
        /// Simulator clock speed: instrument seconds per real second.
        #[arg(long, default_value_t = 20.0)]
        speed: f64,
    },
    /// Run the station daemon: scheduled observations until SIGTERM or SIGINT; SIGHUP has it
    /// read its configuration again between observations.
    Run {
        /// Configuration file.
        #[arg(long)]
        config: PathBuf,
        /// Database file (default: the configuration's `database.path`).
        #[arg(long)]
        db: Option<PathBuf>,
        /// Observe the built-in simulator (its `[sim]` section) instead of `[devices]`.
        #[arg(long)]
        simulate: bool,
        /// Simulator clock speed: instrument seconds per real second.
        #[arg(long)]
        speed: Option<f64>,
    },
    /// Show the daemon's state, the last observation and the next scheduled one.
    Status {
        /// Configuration file.
        #[arg(long)]
        config: PathBuf,
        /// Database file (default: the configuration's `database.path`).
        #[arg(long)]
        db: Option<PathBuf>,
    },
    /// Re-reduce stored observations from their raw readings with this version's reduction.
    Reprocess {
        /// Configuration file.
        #[arg(long)]
        config: PathBuf,
        /// Database file (default: the configuration's `database.path`).
        #[arg(long)]
        db: Option<PathBuf>,
        /// First day (YYYY-MM-DD, UTC).
        #[arg(long)]
        from: String,
        /// Last day (YYYY-MM-DD, UTC), included.
        #[arg(long)]
        to: String,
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
    /// Check INTERMAGNET baseline files (IBFV2.00): every problem with its line and column.
    CheckBlv(commands::check_blv::Args),
    /// Export the baselines of a date range: IBFV2.00 (BLV), CSV or JSON.
    Export(commands::export::Args),
    /// Plot the baseline series, adopted baseline, manual checks and health as SVG.
    Plot(commands::plot::Args),
    /// Print one night's observations in full: readings, reductions, quality checks.
    Report(commands::report::Args),
    /// Import manual DI measurements (MagPy DI text) as the `manual` instrument.
    ImportMagpy(commands::import_magpy::Args),
    /// Send the network's central store what it does not hold yet of this station.
    Sync {
        /// Configuration file (its `[central]` section).
        #[arg(long)]
        config: PathBuf,
        /// Database file (default: the configuration's `database.path`).
        #[arg(long)]
        db: Option<PathBuf>,
    },
    /// Set up the network's central store: its schema, a station's role.
    Central(commands::central::Args),
    /// The network's view from the central store: every station's state.
    Network(commands::network::Args),
}

/// The message `--simulate` gives in a build without the simulated instrument.
#[cfg(not(feature = "simulator"))]
pub const NO_SIMULATOR: &str =
    "this difluxd was built without the simulated instrument (cargo feature `simulator`)";

/// Builds the tokio runtime of the commands that talk to devices (two workers: the machines
/// are small).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // `run` and `observe` log as their configuration's [logging] says, once it is read.
    if !matches!(cli.command, Command::Run { .. } | Command::Observe { .. }) {
        logging::init_default();
    }
    let result = match cli.command {
        Command::Reduce { file, method } => commands::reduce::run(&file, method),
        Command::CheckConfig { file } => commands::check_config::run(&file),
        Command::Run {
            config,
            db,
            simulate,
            speed,
        } => commands::run::run(&config, db, simulate, speed),
        Command::Status { config, db } => commands::status::run(&config, db),
        Command::Reprocess {
            config,
            db,
            from,
            to,
        } => commands::reprocess::run(&config, db, &from, &to),
        Command::Observe {
            simulate,
            config,
            db,
            speed,
        } => commands::observe::run(commands::observe::Options {
            simulate,
            config,
            db,
            speed,
        }),
        Command::Probe { config } => commands::probe::run(&config),
        Command::Device(args) => commands::device::run(&args),
        #[cfg(feature = "simulator")]
        Command::Sim { config, dir } => commands::sim::run(config.as_deref(), dir.as_deref()),
        Command::Paper { grid, sets, seed } => commands::paper::run(grid, sets, seed),
        Command::CheckBlv(args) => commands::check_blv::run(&args),
        Command::Export(args) => commands::export::run(&args),
        Command::Plot(args) => commands::plot::run(&args),
        Command::Report(args) => commands::report::run(&args),
        Command::ImportMagpy(args) => commands::import_magpy::run(&args),
        Command::Sync { config, db } => commands::sync::run(&config, db),
        Command::Central(args) => commands::central::run(&args),
        Command::Network(args) => commands::network::run(&args),
    };
    match result.and_then(|()| output::finished()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            output::errln!("difluxd: {}", diflux_station::describe(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
