//! `difluxd run`: the station daemon. Under systemd it reports readiness and signs of life
//! (`Type=notify`, watchdog fed only while the daemon makes progress); SIGTERM and SIGINT end
//! the current observation safely before it exits, and SIGHUP has it re-read its
//! configuration between observations.

use crate::settings::{self, Settings};
use crate::signals::{self, Hangup};
use anyhow::Result;
use diflux_central::BackgroundSync;
use diflux_config::Config;
use diflux_devices::Devices;
use diflux_station::daemon::{self, Exit, Requests, Supervisor};
use diflux_station::observation::{Station, variometer_source};
use diflux_station::watchdog::{self, Liveness};
use diflux_station::{Clock, FluxgateProfile, Progress, SystemClock};
use diflux_store::{InstrumentLock, Purpose, Role, Store};
use diflux_web::{DeviceLink, Limits, Monitor, Server, StationInfo, SyncBacklog};
use sd_notify::NotifyState;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The supervisor that speaks to systemd's notification socket (a no-op without
/// `NOTIFY_SOCKET`): readiness and stopping at once, signs of life through the watchdog feed;
/// and it starts the sync into the network's central store after each observation when the
/// configuration has `[central]`.
#[derive(Default)]
struct Systemd {
    liveness: Liveness,
    /// Set once the database is open, when the configuration has `[central]`.
    central: std::sync::OnceLock<BackgroundSync>,
}

impl Supervisor for Systemd {
    fn ready(&self) {
        let _ = sd_notify::notify(&[NotifyState::Ready, NotifyState::Status("running")]);
        // Whatever was left from before the daemon started.
        self.stored();
    }

    fn alive(&self, status: &str, next_within: Duration) {
        self.liveness.beat(status, next_within);
    }

    fn stopping(&self) {
        let _ = sd_notify::notify(&[NotifyState::Stopping]);
    }

    fn stored(&self) {
        // In the background: the station's database is the record, the sync is behind it.
        if let Some(central) = self.central.get() {
            central.start();
        }
    }
}

impl Systemd {
    /// Tells systemd that the configuration is being read again; the daemon's next
    /// [`Supervisor::ready`] says it is done.
    fn reloading(&self) {
        let mut states = vec![NotifyState::Reloading];
        states.extend(NotifyState::monotonic_usec_now());
        let _ = sd_notify::notify(&states);
    }

    /// Feeds systemd's watchdog at half its interval (`WATCHDOG_USEC`), or shows the status
    /// every heartbeat without one, for as long as the daemon keeps making progress.
    fn spawn_feed(&self) -> tokio::task::JoinHandle<()> {
        let interval = sd_notify::watchdog_enabled().map_or(daemon::HEARTBEAT, |d| d / 2);
        tokio::spawn(watchdog::feed(self.liveness.clone(), interval, |status| {
            let mut states = vec![NotifyState::Watchdog];
            states.extend(status.map(NotifyState::Status));
            let _ = sd_notify::notify(&states);
        }))
    }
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

/// Where the configuration comes from, to read it again on SIGHUP.
struct Source {
    path: PathBuf,
    /// `--db`, which overrides the file's `database.path` at every reading.
    db: Option<PathBuf>,
}

impl Source {
    /// Reads the file again; every problem is returned.
    fn load(&self) -> Result<Settings, diflux_toml::ConfigError> {
        settings::load(&self.path).map(|s| self.with_db(s))
    }

    fn with_db(&self, mut settings: Settings) -> Settings {
        if let Some(db) = &self.db {
            settings.config.database.path = db.clone();
        }
        settings
    }
}

/// Runs the daemon with the configuration at `path`; with `simulate`, on a built-in simulator
/// started in the same process (its `[sim]` section, its clock speed `speed`).
pub fn run(path: &Path, db: Option<PathBuf>, simulate: bool, speed: Option<f64>) -> Result<()> {
    let source = Source {
        path: path.to_path_buf(),
        db,
    };
    let settings = source.with_db(settings::load_or_fail(path)?);
    crate::logging::init(&settings.config.logging);
    let rt = crate::runtime()?;
    // Before anything is written: a station's database is never a simulation's, nor the
    // other way round.
    let purpose = if simulate {
        Purpose::Simulation
    } else {
        Purpose::Station
    };
    rt.block_on(diflux_store::check_purpose(
        &settings.config.database.path,
        purpose,
    ))?;
    // Before anything touches the devices: a second daemon or `observe` on the same database
    // is refused, naming this one, instead of sharing the instrument.
    let lock = InstrumentLock::acquire(&settings.config.database.path, Role::Observing)?;
    rt.block_on(async move {
        let mut requests = signals::listen(Hangup::Reload)?;
        let supervisor = Systemd::default();
        let feed = supervisor.spawn_feed();
        let result = if simulate {
            run_simulated(settings, lock, &source, &supervisor, &mut requests, speed).await
        } else {
            run_real(settings, lock, &source, &supervisor, &mut requests).await
        };
        feed.abort();
        result
    })
}

/// The instrument the daemon observes, and how a configuration read again is fitted to it.
struct Instrument<'a, C: Clock> {
    devices: &'a Devices,
    fluxgate: &'a FluxgateProfile,
    clock: &'a C,
    /// Applies to a configuration what the instrument's start applied to the first one (a
    /// simulator's own variometer directory).
    adjust: &'a dyn Fn(&mut Config),
    /// What the database must be for: the station's, or the simulation's.
    purpose: Purpose,
}

/// Runs the daemon until it is stopped, reading the configuration again whenever SIGHUP asks.
async fn serve<C: Clock>(
    mut settings: Settings,
    lock: InstrumentLock,
    source: &Source,
    instrument: Instrument<'_, C>,
    supervisor: &Systemd,
    requests: &mut Requests,
) -> Result<()> {
    let path = settings.config.database.path.clone();
    let store = Store::open_holding(lock).await?;
    store
        .dedicate(instrument.purpose, jiff::Timestamp::now())
        .await?;
    tracing::info!(database = %path.display(), "difluxd running");
    // The central store's sync, when there is one, reports its backlog to the metrics.
    let sync_backlog = SyncBacklog::default();
    let mut backlog_feed = None;
    if let Some(central) = settings.central.clone() {
        let sync = BackgroundSync::new(central, store.clone(), &settings.config.station.iaga_code);
        backlog_feed = Some(feed_backlog(sync.clone(), sync_backlog.clone()));
        let _ = supervisor.central.set(sync);
    }
    let web = start_web(&settings, instrument.devices, &store, sync_backlog).await;
    let mut resume = None;
    loop {
        let variometer = Mutex::new(variometer_source(&settings.config)?);
        let station = Station {
            config: &settings.config,
            devices: instrument.devices,
            fluxgate: instrument.fluxgate,
            store: &store,
            variometer: &variometer,
            clock: instrument.clock,
            software_version: env!("CARGO_PKG_VERSION"),
        };
        match daemon::run(&station, supervisor, requests, resume.take(), log_progress).await? {
            Exit::Stopped => break,
            Exit::Reload(carried) => {
                supervisor.reloading();
                resume = Some(carried);
                if let Some(new) = reread(source, &settings, instrument.adjust) {
                    settings = new;
                }
            }
        }
    }
    for task in [web, backlog_feed].into_iter().flatten() {
        task.abort();
    }
    store.close().await;
    Ok(())
}

/// Copies the backlog of the central store's last sync to the metrics, every heartbeat.
fn feed_backlog(sync: BackgroundSync, backlog: SyncBacklog) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            if let Some(report) = sync.last_report() {
                backlog.set(report.backlog.observations as u64);
            }
            tokio::time::sleep(daemon::HEARTBEAT).await;
        }
    })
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

/// Reads the configuration file again and returns it when it can replace `current` while
/// the daemon runs. A file with problems, or one that changes what the daemon connected to
/// at start (`[devices]`, `[sim]`, `database.path`, `[logging]`, `[central]`), is refused, saying why,
/// and the daemon goes on with `current`.
fn reread(source: &Source, current: &Settings, adjust: &dyn Fn(&mut Config)) -> Option<Settings> {
    let file = source.path.display();
    let keep = "the daemon goes on with the configuration it has";
    let mut new = match source.load() {
        Ok(s) => s,
        Err(problems) => {
            for issue in problems.to_string().lines() {
                tracing::error!("{issue}");
            }
            tracing::error!("{} problem(s) in {file}: {keep}", problems.issues.len());
            return None;
        }
    };
    adjust(&mut new.config);
    let (old, now) = (&current.config, &new.config);
    let mut changes = vec![
        ("[devices]", current.devices != new.devices),
        ("database.path", old.database.path != now.database.path),
        ("[logging]", old.logging != now.logging),
        ("[central]", current.central != new.central),
    ];
    #[cfg(feature = "simulator")]
    changes.push(("[sim]", current.sim != new.sim));
    let needs_restart: Vec<&str> = changes
        .into_iter()
        .filter_map(|(name, changed)| changed.then_some(name))
        .collect();
    if !needs_restart.is_empty() {
        tracing::error!(
            "{file}: {} changed, which takes a restart (systemctl restart difluxd): {keep}",
            needs_restart.join(", ")
        );
        return None;
    }
    if let Err(e) = variometer_source(now) {
        tracing::error!("{file}: {}: {keep}", diflux_station::describe(&e));
        return None;
    }
    if old == now {
        tracing::info!("{file} read again: unchanged");
    } else {
        tracing::info!("{file} read again: in effect from the next observation");
    }
    Some(new)
}

async fn run_real(
    settings: Settings,
    lock: InstrumentLock,
    source: &Source,
    supervisor: &Systemd,
    requests: &mut Requests,
) -> Result<()> {
    let (devices, drivers) = super::connect_devices(&settings)?;
    let instrument = Instrument {
        devices: &devices,
        fluxgate: &drivers.fluxgate,
        clock: &SystemClock,
        adjust: &|_| {},
        purpose: Purpose::Station,
    };
    serve(settings, lock, source, instrument, supervisor, requests).await
}

#[cfg(feature = "simulator")]
async fn run_simulated(
    mut settings: Settings,
    lock: InstrumentLock,
    source: &Source,
    supervisor: &Systemd,
    requests: &mut Requests,
    speed: Option<f64>,
) -> Result<()> {
    use diflux_station::simulated::{SimulatedStation, simulation_dir};
    let dir = simulation_dir(&settings.config.database.path);
    tracing::info!(directory = %dir.display(), "simulated instrument");
    let sim =
        SimulatedStation::for_station(&mut settings.config, settings.sim.clone(), speed, &dir)
            .await?;
    let variometer_dir = sim.variometer_dir().to_path_buf();
    let scalar = settings.config.scalar.clone();
    let adjust = move |config: &mut Config| {
        config.variometer.directory = variometer_dir.clone();
        config.scalar = scalar.clone();
    };
    let instrument = Instrument {
        devices: &sim.devices,
        fluxgate: &sim.fluxgate,
        clock: &sim.clock,
        adjust: &adjust,
        purpose: Purpose::Simulation,
    };
    let result = serve(settings, lock, source, instrument, supervisor, requests).await;
    sim.shutdown();
    result
}

#[cfg(not(feature = "simulator"))]
async fn run_simulated(
    _settings: Settings,
    _lock: InstrumentLock,
    _source: &Source,
    _supervisor: &Systemd,
    _requests: &mut Requests,
    _speed: Option<f64>,
) -> Result<()> {
    anyhow::bail!(crate::NO_SIMULATOR)
}
