//! `diflux-evaluate`: runs the benchmark nights on the simulated instrument and prints the
//! accuracy and observation-time tables (Markdown).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, ValueEnum};

use diflux_devices::config::ModbusVia;
use diflux_evaluate::stats::{Which, accuracy_table, mean_time, pointing_table, time_table};
use diflux_evaluate::{CONVENTIONAL, NightOutcome, RunOptions, Sources, nights, run_nights};
use diflux_sequencer::{Order, Strategy};

/// Runs the benchmark nights on the simulated instrument, with the near-zero and the
/// iterate-to-null strategy, and prints the accuracy and observation-time tables.
///
/// The tables are printed as Markdown on standard output; progress and failed nights go to
/// standard error. docs/benchmarks.md describes the method and the measured figures.
#[derive(Debug, Parser)]
#[command(name = "diflux-evaluate")]
struct Args {
    /// Nights observed with each strategy.
    #[arg(long, value_name = "N", default_value_t = 100, value_parser = at_least_one)]
    nights: usize,
    /// Also run the first N nights with each error source turned off.
    #[arg(long, value_name = "N", default_value_t = 0)]
    breakdown: usize,
    /// Instrument seconds per real second.
    #[arg(long, value_name = "S", default_value_t = 100.0, value_parser = positive, allow_negative_numbers = true)]
    speed: f64,
    /// Nights run at once, each on its own simulator.
    #[arg(long, value_name = "J", default_value_t = 2, value_parser = at_least_one)]
    jobs: usize,
    /// Modbus link of the motors and encoders.
    #[arg(long, value_enum, default_value_t = Via::Rtu)]
    via: Via,
    /// Slew speed of both axes (°/s, reached in 2 s; default the drivers' 10 °/s).
    #[arg(long, value_name = "DEG_S", value_parser = positive, allow_negative_numbers = true)]
    slew: Option<f64>,
    /// The near-zero strategy's order of the positions (plan.order).
    #[arg(long, value_enum, default_value_t = PositionOrder::Halves)]
    order: PositionOrder,
    /// The near-zero strategy takes no scale readings and reduces with the fluxgate scale
    /// value that an observation on an extra night measured first (plan.scale_interval_days).
    #[arg(long)]
    known_scale: bool,
    /// Instead of the comparison, the near-zero strategy alone on all the nights, once with
    /// each listed setting of the error sources (comma-separated).
    #[arg(long, value_name = "KEYS", value_delimiter = ',', value_parser = sources_key())]
    sources: Vec<Sources>,
    /// Where the simulators put their links and files (default a temporary directory).
    #[arg(long)]
    dir: Option<PathBuf>,
}

/// The Modbus link of the motors and encoders, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Via {
    /// Modbus RTU on the RS-485 pseudo-terminal.
    Rtu,
    /// Modbus TCP on the loopback interface.
    Tcp,
}

impl From<Via> for ModbusVia {
    fn from(via: Via) -> Self {
        match via {
            Via::Rtu => ModbusVia::Rtu,
            Via::Tcp => ModbusVia::Tcp,
        }
    }
}

/// The near-zero strategy's order of the positions, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PositionOrder {
    /// The D half, then the I half (each in the order that slews least).
    Halves,
    /// The eight positions and both faces of the mark in one tour from the park.
    OneTour,
}

impl From<PositionOrder> for Order {
    fn from(order: PositionOrder) -> Self {
        match order {
            PositionOrder::Halves => Order::Halves,
            PositionOrder::OneTour => Order::OneTour,
        }
    }
}

/// Parses a count of one or more.
fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("'{text}' is not a count of one or more")),
    }
}

/// Parses a positive, finite number.
fn positive(text: &str) -> Result<f64, String> {
    text.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| format!("'{text}' is not a positive number"))
}

/// Parses one key of `--sources` (the keys of [`Sources::ALL`]); help and errors list them.
fn sources_key() -> impl TypedValueParser<Value = Sources> {
    PossibleValuesParser::new(Sources::ALL.map(Sources::key)).map(|key| {
        Sources::from_key(&key).expect("the parser accepts only the keys of Sources::ALL")
    })
}

/// The conventional strategy's row label, from its parameters.
fn conventional_label() -> String {
    match CONVENTIONAL {
        Strategy::IterateToNull {
            tolerance,
            max_iterations,
        } => format!(
            "iterate-to-null (within {:.1}″ of the null, ≤ {max_iterations} corrections)",
            tolerance / diflux_model::angles::ARCSEC
        ),
        Strategy::NearZero => "near-zero".into(),
    }
}

fn failures(label: &str, outcomes: &[NightOutcome]) {
    for (k, o) in outcomes.iter().enumerate() {
        match o {
            Err(e) => eprintln!("{label}, night {k}: failed: {e}"),
            Ok(r) if r.attempts > 1 => eprintln!(
                "{label}, night {k}: completed at attempt {} after device timeouts",
                r.attempts
            ),
            Ok(_) => {}
        }
    }
}

fn main() {
    let args = Args::parse();
    let dir = args.dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("diflux-evaluate-{}", std::process::id()))
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("starting the tokio runtime");
    let result = rt.block_on(run(&args, &dir));
    // The simulators' links and files, also when a night could not be run.
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = result {
        eprintln!("diflux-evaluate: {e}");
        std::process::exit(1);
    }
}

async fn run(args: &Args, dir: &Path) -> Result<(), diflux_evaluate::EvalError> {
    let mut options = RunOptions::new(args.speed, dir);
    options.via = args.via.into();
    options.slew_deg_s = args.slew;
    options.near_zero_order = args.order.into();
    let all = nights(args.nights);
    let wall = Instant::now();
    if args.known_scale {
        options.known_scale = Some(calibrate_scale(args, &options).await?);
    }
    if !args.sources.is_empty() {
        return run_sources(args, &all, &options, wall).await;
    }
    eprintln!(
        "{} nights per strategy at {}× real time, {} at once",
        args.nights, args.speed, args.jobs
    );
    let nz = run_nights(&all, Strategy::NearZero, Sources::All, &options, args.jobs).await?;
    eprintln!("near-zero done after {:.0} s", wall.elapsed().as_secs_f64());
    let it = run_nights(&all, CONVENTIONAL, Sources::All, &options, args.jobs).await?;
    eprintln!(
        "iterate-to-null done after {:.0} s",
        wall.elapsed().as_secs_f64()
    );
    failures("near-zero", &nz);
    failures("iterate-to-null", &it);

    let breakdown = if args.breakdown > 0 {
        let few = &all[..args.breakdown.min(all.len())];
        near_zero_by_sources(few, &Sources::ALL[1..], &options, args.jobs, wall).await?
    } else {
        Vec::new()
    };
    let wall_s = wall.elapsed().as_secs_f64();

    println!("## Accuracy: near-zero, all error sources (observed − true)\n");
    println!("Cells: RMS / max |error| (mean).\n");
    println!(
        "{}",
        accuracy_table(&[
            ("near-zero, exact".into(), &nz, Which::Exact),
            ("near-zero, first-order".into(), &nz, Which::FirstOrder),
            ("iterate-to-null, exact".into(), &it, Which::Exact),
            (
                "iterate-to-null, first-order".into(),
                &it,
                Which::FirstOrder
            ),
        ])
    );
    println!("## Observation time per observation\n");
    println!("Cells: mean (min–max).\n");
    println!(
        "{}",
        time_table(&[("near-zero".into(), &nz), (conventional_label(), &it),])
    );
    let ((tn, pn), (ti, pi)) = (mean_time(&nz), mean_time(&it));
    println!(
        "Near-zero / iterate-to-null mean instrument time: whole observation {tn:.0} s / {ti:.0} s = {:.2}; D+I positions alone {pn:.0} s / {pi:.0} s = {:.2}\n",
        tn / ti,
        pn / pi
    );
    let mut pointing: Vec<(String, &[NightOutcome])> = vec![
        ("near-zero, all sources".into(), &nz),
        ("iterate-to-null, all sources".into(), &it),
    ];
    if !breakdown.is_empty() {
        let few = args.breakdown.min(nz.len());
        println!(
            "## Error sources: near-zero, exact reduction, first {few} nights, one source off at a time\n"
        );
        let mut rows: Vec<(String, &[NightOutcome], Which)> =
            vec![(Sources::All.label().into(), &nz[..few], Which::Exact)];
        for (s, o) in &breakdown {
            rows.push((s.label().into(), o, Which::Exact));
        }
        println!("{}", accuracy_table(&rows));
        for (s, o) in &breakdown {
            pointing.push((s.label().into(), o));
        }
    }
    println!("## Pointing: circle offset from the mark and fitted tilt (fitted − true)\n");
    println!("{}", pointing_table(&pointing));
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!(
        "Wall time {wall_s:.0} s at {}× real time, {} nights at once, {} cores, Modbus over {}, slews at {}, near-zero positions in {}, {}.",
        args.speed,
        args.jobs,
        cores,
        match args.via {
            Via::Rtu => "RTU",
            Via::Tcp => "TCP",
        },
        args.slew
            .map_or("the drivers' 10 °/s".to_string(), |v| format!("{v} °/s")),
        order_label(args.order.into()),
        scale_label(&options)
    );
    Ok(())
}

/// `--known-scale`: the fluxgate scale value one near-zero observation with scale readings
/// measures, on a night after the benchmark's (its own seed and noise).
async fn calibrate_scale(
    args: &Args,
    options: &RunOptions,
) -> Result<f64, diflux_evaluate::EvalError> {
    let night = nights(args.nights + 1).split_off(args.nights);
    let outcome = run_nights(&night, Strategy::NearZero, Sources::All, options, 1).await?;
    let measured = match &outcome[0] {
        Ok(r) => r.measured_scale,
        Err(e) => {
            eprintln!("scale calibration, night {}: failed: {e}", night[0].index);
            None
        }
    };
    let Some(k) = measured else {
        return Err(diflux_evaluate::EvalError::Calibration {
            night: night[0].index,
        });
    };
    eprintln!(
        "scale calibration, night {}: fluxgate scale value {k:.5}; the near-zero nights take no scale readings and reduce with it",
        night[0].index
    );
    Ok(k)
}

fn scale_label(options: &RunOptions) -> String {
    match options.known_scale {
        Some(k) => format!("no scale readings (known scale value {k:.5})"),
        None => "scale readings after D1 and I1".into(),
    }
}

fn order_label(order: Order) -> &'static str {
    match order {
        Order::Halves => "halves (D, then I)",
        Order::OneTour => "one tour",
    }
}

/// `--sources`: the near-zero strategy on every night once per listed setting of the error
/// sources, which measures a source's share of the error on as many nights as the
/// comparison (`--breakdown` turns each source off on the first few nights only).
async fn run_sources(
    args: &Args,
    all: &[diflux_evaluate::Night],
    options: &RunOptions,
    wall: Instant,
) -> Result<(), diflux_evaluate::EvalError> {
    eprintln!(
        "{} nights, near-zero only, {} settings of the error sources, at {}× real time, {} at once",
        all.len(),
        args.sources.len(),
        args.speed,
        args.jobs
    );
    let runs = near_zero_by_sources(all, &args.sources, options, args.jobs, wall).await?;
    println!("## Accuracy: near-zero, exact reduction, by setting of the error sources\n");
    println!("Cells: RMS / max |error| (mean).\n");
    let rows: Vec<(String, &[NightOutcome], Which)> = runs
        .iter()
        .map(|(s, o)| (s.label().to_string(), o.as_slice(), Which::Exact))
        .collect();
    println!("{}", accuracy_table(&rows));
    println!(
        "Wall time {:.0} s at {}× real time, {} nights at once, near-zero positions in {}, {}.",
        wall.elapsed().as_secs_f64(),
        args.speed,
        args.jobs,
        order_label(args.order.into()),
        scale_label(options)
    );
    Ok(())
}

/// The near-zero strategy on `nights` once with each of `settings` of the error sources.
async fn near_zero_by_sources(
    nights: &[diflux_evaluate::Night],
    settings: &[Sources],
    options: &RunOptions,
    jobs: usize,
    wall: Instant,
) -> Result<Vec<(Sources, Vec<NightOutcome>)>, diflux_evaluate::EvalError> {
    let mut runs = Vec::with_capacity(settings.len());
    for &s in settings {
        let o = run_nights(nights, Strategy::NearZero, s, options, jobs).await?;
        failures(s.label(), &o);
        eprintln!(
            "{} done after {:.0} s",
            s.label(),
            wall.elapsed().as_secs_f64()
        );
        runs.push((s, o));
    }
    Ok(runs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Args::command().debug_assert();
    }

    /// Every benchmark command that docs/benchmarks.md gives parses, so the documentation
    /// and the flags cannot drift apart.
    #[test]
    fn the_documented_commands_parse() {
        let doc = include_str!("../../../docs/benchmarks.md");
        let prefix = "cargo run --release -p diflux-evaluate -- ";
        let commands: Vec<&str> = doc
            .lines()
            .filter_map(|l| l.trim().strip_prefix(prefix))
            .collect();
        assert!(commands.len() >= 10, "{commands:?}");
        for flags in commands {
            let argv = std::iter::once("diflux-evaluate").chain(flags.split_whitespace());
            if let Err(e) = Args::try_parse_from(argv) {
                panic!("{flags}: {e}");
            }
        }
    }

    #[test]
    fn flags_reach_the_options() {
        let args = Args::try_parse_from([
            "diflux-evaluate",
            "--nights",
            "24",
            "--via",
            "tcp",
            "--order",
            "one-tour",
            "--known-scale",
            "--sources",
            "all,no-stop-scatter",
        ])
        .unwrap();
        assert_eq!(args.nights, 24);
        assert_eq!(args.jobs, 2);
        assert_eq!(args.speed, 100.0);
        assert_eq!(ModbusVia::from(args.via), ModbusVia::Tcp);
        assert_eq!(Order::from(args.order), Order::OneTour);
        assert!(args.known_scale);
        assert_eq!(args.sources, [Sources::All, Sources::NoStopScatter]);
        assert!(Args::try_parse_from(["diflux-evaluate", "--jobs", "0"]).is_err());
        assert!(Args::try_parse_from(["diflux-evaluate", "--sources", "all,none"]).is_err());
    }
}
