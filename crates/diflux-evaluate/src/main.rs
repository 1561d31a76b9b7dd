//! `diflux-evaluate`: runs the benchmark nights on the simulated instrument and prints the
//! accuracy and observation-time tables (Markdown).

use std::path::PathBuf;
use std::time::Instant;

use diflux_devices::config::ModbusVia;
use diflux_evaluate::stats::{Which, accuracy_table, mean_time, pointing_table, time_table};
use diflux_evaluate::{CONVENTIONAL, NightOutcome, RunOptions, Sources, nights, run_nights};
use diflux_sequencer::{Order, Strategy};

const USAGE: &str = "usage: diflux-evaluate [--nights N] [--breakdown N] [--speed S] [--jobs J] [--via rtu|tcp] [--slew DEG_S] [--order halves|one-tour] [--known-scale] [--sources KEYS] [--dir DIR]
  --nights N     nights observed with each strategy (default 100)
  --breakdown N  also run the first N nights with each error source turned off (default 0)
  --speed S      instrument seconds per real second (default 100)
  --jobs J       nights run at once, each on its own simulator (default 2)
  --via          Modbus link of motors and encoders (default rtu)
  --slew DEG_S   slew speed of both axes (°/s, reached in 2 s; default the drivers' 10 °/s)
  --order O      near-zero's order of the positions: halves (D, then I; default) or one-tour
  --known-scale  near-zero takes no scale readings and reduces with the fluxgate scale value
                 an observation on an extra night measured first (plan.scale_interval_days)
  --sources KEYS instead of the comparison, the near-zero strategy alone on all the nights once
                 with each listed setting of the error sources (comma-separated keys below)
  --dir DIR      where the simulators put their links and files (default a temporary dir)";

/// [`USAGE`] with the keys of `--sources`, from [`Sources::ALL`].
fn usage() -> String {
    let keys: Vec<&str> = Sources::ALL.iter().map(|s| s.key()).collect();
    format!("{USAGE}\n  keys of --sources: {}", keys.join(", "))
}

struct Args {
    nights: usize,
    breakdown: usize,
    speed: f64,
    jobs: usize,
    via: ModbusVia,
    slew: Option<f64>,
    order: Order,
    known_scale: bool,
    sources: Vec<Sources>,
    dir: PathBuf,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        nights: 100,
        breakdown: 0,
        speed: 100.0,
        jobs: 2,
        via: ModbusVia::Rtu,
        slew: None,
        order: Order::Halves,
        known_scale: false,
        sources: Vec::new(),
        dir: std::env::temp_dir().join(format!("diflux-evaluate-{}", std::process::id())),
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        if k == "-h" || k == "--help" {
            println!("{}", usage());
            std::process::exit(0);
        }
        if k == "--known-scale" {
            a.known_scale = true;
            continue;
        }
        let v = it
            .next()
            .ok_or_else(|| format!("{k} needs a value\n{}", usage()))?;
        let num = |what: &str| -> Result<f64, String> {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{what}: '{v}' is not a positive number"))
        };
        match k.as_str() {
            "--nights" => a.nights = num("--nights")? as usize,
            "--breakdown" => {
                a.breakdown = v
                    .parse()
                    .map_err(|_| format!("--breakdown: '{v}' is not a count"))?
            }
            "--speed" => a.speed = num("--speed")?,
            "--jobs" => a.jobs = num("--jobs")? as usize,
            "--via" => {
                a.via = match v.as_str() {
                    "rtu" => ModbusVia::Rtu,
                    "tcp" => ModbusVia::Tcp,
                    _ => return Err(format!("--via: '{v}' is neither rtu nor tcp")),
                }
            }
            "--dir" => a.dir = PathBuf::from(v),
            "--sources" => {
                a.sources = v
                    .split(',')
                    .map(|key| {
                        Sources::from_key(key.trim()).ok_or_else(|| {
                            format!("--sources: '{key}' is not a setting\n{}", usage())
                        })
                    })
                    .collect::<Result<_, _>>()?
            }
            "--slew" => a.slew = Some(num("--slew")?),
            "--order" => {
                a.order = match v.as_str() {
                    "halves" => Order::Halves,
                    "one-tour" => Order::OneTour,
                    _ => return Err(format!("--order: '{v}' is neither halves nor one-tour")),
                }
            }
            _ => return Err(format!("unknown option {k}\n{}", usage())),
        }
    }
    Ok(a)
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
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("diflux-evaluate: {e}");
            std::process::exit(2);
        }
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("starting the tokio runtime");
    let result = rt.block_on(run(&args));
    // The simulators' links and files, also when a night could not be run.
    let _ = std::fs::remove_dir_all(&args.dir);
    if let Err(e) = result {
        eprintln!("diflux-evaluate: {e}");
        std::process::exit(1);
    }
}

async fn run(args: &Args) -> Result<(), diflux_evaluate::EvalError> {
    let mut options = RunOptions::new(args.speed, &args.dir);
    options.via = args.via;
    options.slew_deg_s = args.slew;
    options.near_zero_order = args.order;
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
            ModbusVia::Rtu => "RTU",
            ModbusVia::Tcp => "TCP",
        },
        args.slew
            .map_or("the drivers' 10 °/s".to_string(), |v| format!("{v} °/s")),
        order_label(args.order),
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
        order_label(args.order),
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
