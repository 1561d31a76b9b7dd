//! `difluxd run`: the station daemon. Under systemd it reports readiness and signs of life
//! (`Type=notify`, watchdog); SIGTERM ends the current observation safely before it exits.

use crate::settings::{self, Settings};
use anyhow::Result;
use diflux_devices::Devices;
use diflux_station::daemon::{self, Supervisor};
use diflux_station::observation::{Station, variometer_source};
use diflux_station::{Clock, FluxgateProfile, Progress, SystemClock};
use diflux_store::Store;
use diflux_web::{DeviceLink, Limits, Monitor, Server, StationInfo, SyncBacklog};
use sd_notify::NotifyState;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The supervisor that speaks to systemd's notification socket (a no-op without
/// `NOTIFY_SOCKET`).
struct Systemd;

impl Supervisor for Systemd {
    fn ready(&self) {
        let _ = sd_notify::notify(&[NotifyState::Ready, NotifyState::Status("running")]);
    }

    fn alive(&self, status: &str) {
        let _ = sd_notify::notify(&[NotifyState::Watchdog, NotifyState::Status(status)]);
    }

    fn stopping(&self) {
        let _ = sd_notify::notify(&[NotifyState::Stopping]);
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
    // The central store's sync, when there is one, reports its backlog through a clone.
    let sync_backlog = SyncBacklog::default();
    let web = start_web(settings, devices, &store, sync_backlog).await;
    let result = daemon::run(&station, &Systemd, stop, log_progress).await;
    if let Some(web) = web {
        web.abort();
    }
    result?;
    store.close().await;
    Ok(())
}

/// Starts serving the metrics and the status page when the configuration has `[http]`. A
/// server that cannot start (the port in use) is reported and left out: the observations
/// go on without it.
async fn start_web(
    settings: &Settings,
    devices: &Devices,
    store: &Store,
    sync_backlog: SyncBacklog,
) -> Option<tokio::task::JoinHandle<()>> {
    let http = settings.http.as_ref()?;
    let server = match Server::bind(http.listen, Limits::default()).await {
        Ok(server) => server,
        Err(e) => {
            tracing::error!(
                "http.listen = {}: cannot serve the metrics and status page ({e}); \
                 observing without them",
                http.listen
            );
            return None;
        }
    };
    let address = server.local_addr().unwrap_or(http.listen);
    if http.is_loopback() {
        tracing::info!("status page at http://{address}/, metrics at http://{address}/metrics");
    } else {
        tracing::warn!(
            "status page at http://{address}/, metrics at http://{address}/metrics: \
             readable by every machine that reaches this address"
        );
    }
    let station = &settings.config.station;
    let monitor = Monitor::new(
        store.clone(),
        StationInfo {
            code: station.iaga_code.clone(),
            name: station.name.clone(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        },
        devices
            .all()
            .iter()
            .map(|d| DeviceLink {
                name: d.name().to_string(),
                link: d.location().port,
            })
            .collect(),
        sync_backlog,
    );
    Some(server.spawn(Arc::new(monitor)))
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
