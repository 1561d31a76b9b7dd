//! `difluxd observe`: one observation now, on the configured instrument or on the built-in
//! simulated one, stored in the database, with progress and results printed.
//!
//! SIGTERM, SIGINT and SIGHUP end the observation safely (parked, recorded as aborted); the
//! command then fails saying so. Standard output closed early (`| head`) stops the printing,
//! never the observation: it goes on, parks and is stored, and the exit status is its own.

use crate::output::outln;
use crate::settings::{self, Settings};
use crate::signals::{self, Hangup};
use anyhow::{Context, Result, bail};
use diflux_devices::Devices;
use diflux_model::angles::{ARCSEC, DEG};
use diflux_model::{Baseline, Reduction};
use diflux_sequencer::Note;
use diflux_station::observation::{Outcome, Run, Station, variometer_source};
use diflux_station::{Clock, FluxgateProfile, Progress, SystemClock};
use diflux_store::{InstrumentLock, Purpose, Role, Store, Trigger};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The options `observe` was given.
#[derive(Debug, Clone)]
pub struct Options {
    /// Whether to use the built-in simulated station and instrument.
    pub simulate: bool,
    /// The configuration file (of the real instrument, or with `--simulate` of a station to
    /// simulate).
    pub config: Option<PathBuf>,
    /// The database file, overriding the configuration's.
    pub db: Option<PathBuf>,
    /// The simulator's clock speed (instrument seconds per real second).
    #[cfg_attr(not(feature = "simulator"), allow(dead_code))]
    pub speed: f64,
}

fn print_progress(p: Progress) {
    match p {
        Progress::Sequence(Note::MarkFound { face, circle }) => {
            outln!("  mark      {face:<9} circle {:>10.4}°", circle / DEG);
        }
        Progress::Sequence(Note::MarkWideScan { face, reason }) => {
            outln!("  mark      {face:<9} fine scan: {reason}; wide scan follows");
        }
        Progress::Sequence(Note::Reading { set, reading }) => {
            let m = reading.measurement;
            outln!(
                "  set {}  {}{} φ {:>9.4}°  β {:>9.4}°  S {:>8.2} nT  ({} move{})",
                set + 1,
                reading.position,
                if reading.scale { "s" } else { " " },
                m.phi / DEG,
                m.beta / DEG,
                m.s_nt,
                reading.moves,
                if reading.moves == 1 { "" } else { "s" }
            );
        }
        Progress::Sequence(Note::ScaleReadingSkipped { position, s_nt }) => {
            outln!(
                "  {position}s outside the linear range ({s_nt:.1} nT): no scale reading in this set"
            );
        }
        Progress::Sequence(Note::Repoint { position, s_nt }) => {
            outln!("  {position}  outside the linear range ({s_nt:.1} nT): re-pointing");
        }
        Progress::Parking => outln!("  parking"),
        Progress::Step => {}
    }
}

fn baseline_text(b: &Baseline) -> String {
    match *b {
        Baseline::Hez { n0, d0, z0 } => format!(
            "N0 {n0:.2} nT  D0 {:.4}° ({:.2}′)  Z0 {z0:.2} nT",
            d0 / DEG,
            d0 / DEG * 60.0
        ),
        Baseline::Xyz { x0, y0, z0 } => format!("X0 {x0:.2} nT  Y0 {y0:.2} nT  Z0 {z0:.2} nT"),
    }
}

fn print_result(label: &str, r: &Reduction) {
    outln!(
        "  {label:<11} D {:>10.5}°  I {:>9.5}°  F {:>9.2} nT  H {:>9.2} nT  Z {:>9.2} nT",
        r.field.declination / DEG,
        r.field.inclination / DEG,
        r.field.intensity,
        r.field.horizontal(),
        r.field.vertical()
    );
    if let Some(b) = &r.baseline {
        outln!("              {}", baseline_text(b));
    }
    outln!(
        "              S0 {:.2} nT (D half {:.2}, I half {:.2})  δ·H {:.2} nT  ε·Z {:.2} nT (D {:.2}, I {:.2}){}",
        r.sensor_offset_nt,
        r.d_half.sensor_offset_nt,
        r.i_half.sensor_offset_nt,
        r.delta_h_nt,
        r.epsilon_z_nt,
        r.d_half.epsilon_z_nt,
        r.i_half.epsilon_z_nt,
        r.residual_rms_nt
            .map(|x| format!("  residual RMS {x:.3} nT"))
            .unwrap_or_default()
    );
    let scale = r.fluxgate_scale;
    let sigma = match (&r.uncertainty, scale.readings) {
        (Some(u), n) if n > 0 => format!(" ± {:.5}", u.fluxgate_scale),
        _ => String::new(),
    };
    outln!(
        "              fluxgate scale {:.5}{sigma} ({}{})",
        scale.value,
        match scale.readings {
            0 => "assumed".to_string(),
            n => format!("from {n} scale reading{}", if n == 1 { "" } else { "s" }),
        },
        scale
            .spread
            .map(|d| format!(", which agree within {d:.5}"))
            .unwrap_or_default()
    );
    if let Some(u) = &r.uncertainty {
        outln!(
            "              σ(D) {:.2}″  σ(I) {:.2}″  σ(F) {:.2} nT",
            u.declination / ARCSEC,
            u.inclination / ARCSEC,
            u.intensity_nt
        );
    }
}

/// Runs one observation as `options` ask and prints it.
pub fn run(options: Options) -> Result<()> {
    let settings = match (&options.config, options.simulate) {
        (Some(path), _) => settings::load_or_fail(path)?,
        (None, true) => settings::simulated(),
        (None, false) => {
            bail!("give --config FILE, or --simulate for the built-in simulated station")
        }
    };
    crate::logging::init(&settings.config.logging);
    let rt = crate::runtime()?;
    rt.block_on(async move {
        // From here on a signal stops the observation safely instead of ending the process.
        let stop = signals::listen(Hangup::Stop)?.stop;
        if options.simulate {
            observe_simulated(settings, options, stop).await
        } else {
            observe_real(settings, options, stop).await
        }
    })
}

/// Returns the database `observe` stores in: `--db`, else the configuration's.
fn database_path(settings: &Settings, db: Option<&Path>) -> PathBuf {
    db.map(Path::to_path_buf)
        .unwrap_or_else(|| settings.config.database.path.clone())
}

/// Opens the database holding its instrument lock, taken before anything touches the
/// devices, and makes sure it serves `purpose` (a station's database or a simulation's,
/// never both); stores what waits in its journal, and records what a process that is gone
/// left running as aborted.
async fn open_store(lock: InstrumentLock, purpose: Purpose) -> Result<Store> {
    let store = Store::open_holding(lock).await?;
    store.dedicate(purpose, jiff::Timestamp::now()).await?;
    let replayed = store
        .replay()
        .await
        .with_context(|| format!("reading the journal {}", store.journal().dir().display()))?;
    for what in &replayed.stored {
        outln!("stored from the journal: {what}");
    }
    let recovered = store.recover(jiff::Timestamp::now()).await?;
    if !recovered.is_empty() {
        outln!(
            "recorded {} interrupted observation(s) as aborted",
            recovered.len()
        );
    }
    outln!("database  {}", store.path().display());
    Ok(store)
}

async fn observe_real(settings: Settings, options: Options, stop: Stop) -> Result<()> {
    let path = database_path(&settings, options.db.as_deref());
    diflux_store::check_purpose(&path, Purpose::Station).await?;
    let lock = InstrumentLock::acquire(&path, Role::Observing)?;
    let (devices, drivers) = super::connect_devices(&settings)?;
    let store = open_store(lock, Purpose::Station).await?;
    let variometer = Mutex::new(variometer_source(&settings.config)?);
    let instrument = Instrument {
        devices: &devices,
        fluxgate: &drivers.fluxgate,
        clock: &SystemClock,
    };
    let outcome = observe_once(&settings, instrument, &store, &variometer, stop).await?;
    report(outcome, &|_| None)
}

#[cfg(feature = "simulator")]
async fn observe_simulated(mut settings: Settings, options: Options, mut stop: Stop) -> Result<()> {
    use diflux_station::simulated::{SimulatedStation, simulation_dir};
    let path = database_path(&settings, options.db.as_deref());
    // Before anything is written: a station's database is never a simulation's.
    diflux_store::check_purpose(&path, Purpose::Simulation).await?;
    let lock = InstrumentLock::acquire(&path, Role::Observing)?;
    let store = open_store(lock, Purpose::Simulation).await?;
    let dir = simulation_dir(&path);
    outln!(
        "simulated instrument in {} (clock ×{})",
        dir.display(),
        options.speed
    );
    let sim = SimulatedStation::for_station(
        &mut settings.config,
        settings.sim.clone(),
        Some(options.speed),
        &dir,
    )
    .await?;
    let variometer = Mutex::new(variometer_source(&settings.config)?);
    tokio::select! {
        _ = sim.wait_for_variometer(&variometer, settings.config.variometer.max_staleness_s) => {}
        _ = stop.changed() => {}
    }
    let instrument = Instrument {
        devices: &sim.devices,
        fluxgate: &sim.fluxgate,
        clock: &sim.clock,
    };
    let outcome = observe_once(&settings, instrument, &store, &variometer, stop).await?;
    let truth = sim.truth();
    let result = report(outcome, &|r| against_truth(r, &truth));
    sim.shutdown();
    result
}

#[cfg(not(feature = "simulator"))]
async fn observe_simulated(_settings: Settings, _options: Options, _stop: Stop) -> Result<()> {
    bail!(crate::NO_SIMULATOR)
}

/// Turns true when a signal asks the observation to stop.
type Stop = tokio::sync::watch::Receiver<bool>;

/// The instrument an observation runs on: real or simulated.
struct Instrument<'a, C: Clock> {
    devices: &'a Devices,
    fluxgate: &'a FluxgateProfile,
    clock: &'a C,
}

async fn observe_once<C: Clock>(
    settings: &Settings,
    instrument: Instrument<'_, C>,
    store: &Store,
    variometer: &Mutex<diflux_formats::variometer::Variometer>,
    stop: Stop,
) -> Result<Outcome> {
    let station = Station {
        config: &settings.config,
        devices: instrument.devices,
        fluxgate: instrument.fluxgate,
        store,
        variometer,
        clock: instrument.clock,
        software_version: env!("CARGO_PKG_VERSION"),
    };
    if *stop.borrow() {
        bail!("stopped before the observation began: nothing was measured");
    }
    outln!("observing");
    let run = Run {
        trigger: Trigger::Manual,
        scheduled_at: None,
        attempt: 1,
    };
    let outcome = station.observe(run, stop, print_progress).await?;
    print_kept(store);
    Ok(outcome)
}

/// Says what of the observation waits in the journal because the database refused it.
fn print_kept(store: &Store) {
    let journal = store.journal();
    let Ok(waiting) = journal.pending() else {
        return;
    };
    if waiting.is_empty() {
        return;
    }
    eprintln!(
        "the database did not take {} write(s): they wait in the journal {} and are stored \
         when difluxd next opens the database",
        waiting.len(),
        journal.dir().display()
    );
    for kept in &waiting {
        eprintln!("  {}", kept.describe());
    }
}

/// Prints the outcome; `vs_truth` gives a line comparing an exact result with the truth, when
/// there is one (a simulation).
fn report(outcome: Outcome, vs_truth: &dyn Fn(&Reduction) -> Option<String>) -> Result<()> {
    match outcome {
        Outcome::Complete {
            id,
            sets,
            instrument_time_s,
            moves,
            ..
        } => {
            outln!(
                "observation {id} stored: {} set(s), {moves} moves, instrument time {:.1} min",
                sets.len(),
                instrument_time_s / 60.0
            );
            for (k, set) in sets.iter().enumerate() {
                outln!("set {}", k + 1);
                match &set.exact {
                    Ok(r) => print_result("exact", r),
                    Err(e) => outln!("  exact       not reduced: {e}"),
                }
                match &set.first_order {
                    Ok(r) => print_result("first-order", r),
                    Err(e) => outln!("  first-order not reduced: {e}"),
                }
                if set.flags.is_empty() {
                    outln!("  quality     ok");
                }
                for f in &set.flags {
                    outln!("  quality     FLAG {}: {}", f.code, f.message);
                }
                if let Some(line) = set.exact.as_ref().ok().and_then(vs_truth) {
                    outln!("  vs truth    {line}");
                }
            }
            Ok(())
        }
        Outcome::Failed { stage, error } => {
            Err(error).with_context(|| format!("observation failed at {stage}"))
        }
        Outcome::Aborted { reason, .. } => bail!("observation aborted: {reason}"),
    }
}

/// Compares the exact result `r` with the simulator's truth at its reference time: D, I, F and
/// the baselines, observed minus true.
#[cfg(feature = "simulator")]
fn against_truth(r: &Reduction, truth: &diflux_sim::Truth) -> Option<String> {
    use diflux_model::angles::wrap_pi;
    let f = truth.field_at(r.reference_time);
    let baseline = match (
        r.baseline,
        Baseline::from(truth.baseline_at(r.reference_time)),
    ) {
        (
            Some(Baseline::Hez { n0, d0, z0 }),
            Baseline::Hez {
                n0: tn,
                d0: td,
                z0: tz,
            },
        ) => {
            format!(
                "  N0 {:+.2} nT  D0 {:+.2}″  Z0 {:+.2} nT",
                n0 - tn,
                wrap_pi(d0 - td) / ARCSEC,
                z0 - tz
            )
        }
        (
            Some(Baseline::Xyz { x0, y0, z0 }),
            Baseline::Xyz {
                x0: tx,
                y0: ty,
                z0: tz,
            },
        ) => {
            format!(
                "  X0 {:+.2} nT  Y0 {:+.2} nT  Z0 {:+.2} nT",
                x0 - tx,
                y0 - ty,
                z0 - tz
            )
        }
        _ => String::new(),
    };
    Some(format!(
        "D {:+.2}″  I {:+.2}″  F {:+.2} nT{baseline}",
        wrap_pi(r.field.declination - f.declination) / ARCSEC,
        (r.field.inclination - f.inclination) / ARCSEC,
        r.field.intensity - f.intensity,
    ))
}
