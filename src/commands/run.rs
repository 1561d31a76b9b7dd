//! `difluxd run`: the station daemon. Under systemd it reports readiness and signs of life
//! (`Type=notify`, watchdog); SIGTERM ends the current observation safely before it exits.

use crate::settings::{self, Settings};
use anyhow::Result;
use diflux_central::BackgroundSync;
use diflux_devices::Devices;
use diflux_station::daemon::{self, Supervisor};
use diflux_station::observation::{Station, variometer_source};
use diflux_station::{Clock, FluxgateProfile, Progress, SystemClock};
use diflux_store::Store;
use sd_notify::NotifyState;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The supervisor that speaks to systemd's notification socket (a no-op without
/// `NOTIFY_SOCKET`), and starts the sync into the network's central store after each
/// observation when the configuration has `[central]`.
struct Systemd {
    central: Option<BackgroundSync>,
}

impl Supervisor for Systemd {
    fn ready(&self) {
        let _ = sd_notify::notify(&[NotifyState::Ready, NotifyState::Status("running")]);
        // Whatever was left from before the daemon started.
        self.stored();
    }

    fn alive(&self, status: &str) {
        let _ = sd_notify::notify(&[NotifyState::Watchdog, NotifyState::Status(status)]);
    }

    fn stopping(&self) {
        let _ = sd_notify::notify(&[NotifyState::Stopping]);
    }

    fn stored(&self) {
        // In the background: the station's database is the record, the sync is behind it.
        if let Some(central) = &self.central {
            central.start();
        }
    }
}

/// Sends a sign of life every [`daemon::HEARTBEAT`] while an observation runs (the daemon's
/// loop only pings between observations, and one can take longer than the watchdog).
fn spawn_watchdog() -> tokio::task::JoinHandle<()> {
    tokio::spawn(async {
        loop {
            tokio::time::sleep(daemon::HEARTBEAT).await;
            let _ = sd_notify::notify(&[NotifyState::Watchdog]);
        }
    })
}

fn log_progress(p: Progress) {
    if let Progress::Sequence(diflux_sequencer::Note::Reading { set, reading }) = p {
        tracing::info!(
            set = set + 1,
            position = %reading.position,
            s_nt = reading.measurement.s_nt,
            moves = reading.moves,
            "reading"
        );
    } else if let Progress::Sequence(diflux_sequencer::Note::MarkWideScan { face, reason }) = p {
        // Worth a look when it recurs: the mark reading moved since the last observation.
        tracing::warn!(face, %reason, "mark not in the fine scan: wide scan");
    }
}

/// Runs the daemon with the configuration at `path`; with `simulate`, on a built-in simulator
/// started in the same process (its `[sim]` section, its clock speed `speed`).
pub fn run(path: &Path, db: Option<PathBuf>, simulate: bool, speed: Option<f64>) -> Result<()> {
    let mut settings = settings::load_or_fail(path)?;
    crate::logging::init(&settings.config.logging);
    if let Some(db) = db {
        settings.config.database.path = db;
    }
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                    .expect("SIGTERM handler");
            tokio::select! {
                _ = term.recv() => {}
                _ = tokio::signal::ctrl_c() => {}
            }
            tracing::info!("stop requested: ending safely");
            let _ = stop_tx.send(true);
        });
        let watchdog = spawn_watchdog();
        let result = if simulate {
            run_simulated(settings, stop_rx, speed).await
        } else {
            run_real(settings, stop_rx).await
        };
        watchdog.abort();
        result
    })
}

async fn serve<C: Clock>(
    settings: &Settings,
    devices: &Devices,
    fluxgate: &FluxgateProfile,
    clock: &C,
    stop: tokio::sync::watch::Receiver<bool>,
) -> Result<()> {
    let path = &settings.config.database.path;
    let store = Store::open(path).await?;
    let variometer = Mutex::new(variometer_source(&settings.config)?);
    let station = Station {
        config: &settings.config,
        devices,
        fluxgate,
        store: &store,
        variometer: &variometer,
        clock,
        software_version: env!("CARGO_PKG_VERSION"),
    };
    tracing::info!(database = %path.display(), "difluxd running");
    let supervisor = Systemd {
        central: settings
            .central
            .clone()
            .map(|c| BackgroundSync::new(c, store.clone(), &settings.config.station.iaga_code)),
    };
    daemon::run(&station, &supervisor, stop, log_progress).await?;
    store.close().await;
    Ok(())
}

async fn run_real(settings: Settings, stop: tokio::sync::watch::Receiver<bool>) -> Result<()> {
    let (devices, drivers) = super::connect_devices(&settings)?;
    serve(&settings, &devices, &drivers.fluxgate, &SystemClock, stop).await
}

#[cfg(feature = "simulator")]
async fn run_simulated(
    mut settings: Settings,
    stop: tokio::sync::watch::Receiver<bool>,
    speed: Option<f64>,
) -> Result<()> {
    let sim = diflux_station::simulated::SimulatedStation::for_station(
        &mut settings.config,
        settings.sim.clone(),
        speed,
    )
    .await?;
    let result = serve(&settings, &sim.devices, &sim.fluxgate, &sim.clock, stop).await;
    sim.shutdown();
    result
}

#[cfg(not(feature = "simulator"))]
async fn run_simulated(
    _settings: Settings,
    _stop: tokio::sync::watch::Receiver<bool>,
    _speed: Option<f64>,
) -> Result<()> {
    anyhow::bail!(crate::NO_SIMULATOR)
}
