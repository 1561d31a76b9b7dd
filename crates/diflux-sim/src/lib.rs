//! The simulated automatic fluxgate theodolite and its station.
//!
//! `Simulator::start` serves every device over the protocols of `docs/devices.md`: the motor
//! controllers and encoders as Modbus RTU slaves on a pseudo-terminal (the RS-485 bus) and
//! over Modbus TCP on 127.0.0.1, the inclinometer, fluxgate electronics and mark detector as
//! ASCII devices on pseudo-terminals, and the scalar magnetometer streaming on its own. It
//! writes the station's variometer record as daily IAGA-2002 files and its truth to
//! `truth.json`. The physics is `diflux_model`'s forward model with every error term, plus
//! what a real night adds (stop scatter, settle time, quantisation, noise, drift,
//! saturation). The clock may run faster than real time; faults are injected through
//! `SimHandle::faults`.

#![warn(missing_docs)]

pub mod axis;
pub mod clock;
pub mod config;
pub mod dir;
pub mod drive;
pub mod faults;
pub mod line_device;
pub mod rng;
pub mod scpi;
pub mod station;
pub mod transport;
pub mod truth;
pub mod world;

use std::fmt;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::watch;
use tokio::task::JoinHandle;

pub use clock::SimClock;
pub use config::SimConfig;
pub use faults::{DeviceId, Faults, LinkFault, Port};
pub use truth::Truth;
pub use world::{AxisId, ReadingTruth};

use station::iaga_writer::IagaWriter;
use transport::pty::Pty;
use world::World;

/// The prefix of the private directory `run_standalone` creates under the system's temporary
/// directory when it is given none.
pub const PRIVATE_DIR_PREFIX: &str = "diflux-sim-";

/// Why the simulator could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The configuration has values the simulator cannot run with (each issue names its
    /// key).
    #[error("simulator configuration: {0}")]
    Config(#[from] diflux_toml::ConfigError),
    /// The directory given cannot be the simulator's (see [`dir::claim`]).
    #[error("simulator directory {}: {problem}", path.display())]
    Directory {
        /// The directory.
        path: PathBuf,
        /// Why it cannot be used.
        problem: String,
    },
    /// An I/O operation failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> SimError {
    let context = context.into();
    move |source| SimError::Io { context, source }
}

/// The state the serving tasks share.
#[derive(Clone)]
pub(crate) struct Ctx {
    pub world: Arc<Mutex<World>>,
    pub clock: SimClock,
    pub cfg: Arc<SimConfig>,
    /// Every device as the simulator presents it.
    pub desc: Arc<diflux_protocol::station::StationDescription>,
}

impl Ctx {
    pub fn world(&self) -> std::sync::MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Where each simulated device is.
#[derive(Debug, Clone)]
pub struct DeviceTable {
    /// The simulator's directory.
    pub dir: PathBuf,
    /// Symlink to the RS-485 bus pseudo-terminal.
    pub rs485: PathBuf,
    /// Modbus TCP address.
    pub tcp: SocketAddr,
    /// Symlink to the inclinometer.
    pub inclinometer: PathBuf,
    /// Symlink to the fluxgate electronics.
    pub fluxgate: PathBuf,
    /// Symlink to the mark detector.
    pub mark: PathBuf,
    /// Symlink to the scalar magnetometer.
    pub scalar: PathBuf,
    /// Directory of the IAGA-2002 variometer files.
    pub variometer_dir: PathBuf,
    /// The truth file.
    pub truth_file: PathBuf,
    /// Unit IDs: azimuth motor, elevation motor, azimuth encoder, elevation encoder.
    pub units: [u8; 4],
    /// Unit ID of the inclinometer, when the station's is a Modbus device.
    pub inclinometer_unit: Option<u8>,
    /// Raw TCP address of the SCPI voltmeter, when the station reads its fluxgate through
    /// one (it also answers SCPI on the fluxgate's pseudo-terminal then).
    pub scpi: Option<SocketAddr>,
}

impl DeviceTable {
    /// Returns where the devices are, as the drivers' configuration takes it.
    pub fn endpoints(&self) -> diflux_protocol::Endpoints {
        diflux_protocol::Endpoints {
            rs485: self.rs485.clone(),
            tcp: self.tcp,
            inclinometer: self.inclinometer.clone(),
            fluxgate: self.fluxgate.clone(),
            mark: self.mark.clone(),
            scalar: self.scalar.clone(),
            units: self.units,
        }
    }
}

impl fmt::Display for DeviceTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [ma, me, ea, ee] = self.units;
        let modbus = format!("{} / tcp {}", self.rs485.display(), self.tcp);
        let inclinometer = match self.inclinometer_unit {
            Some(u) => (modbus.clone(), format!("unit {u}")),
            None => (self.inclinometer.display().to_string(), "ascii".into()),
        };
        let fluxgate = match self.scpi {
            Some(a) => (
                format!("{} / tcp {a}", self.fluxgate.display()),
                "SCPI".to_string(),
            ),
            None => (self.fluxgate.display().to_string(), "ascii".into()),
        };
        let rows = [
            (
                "azimuth motor",
                format!("{} / tcp {}", self.rs485.display(), self.tcp),
                format!("unit {ma}"),
            ),
            (
                "elevation motor",
                format!("{} / tcp {}", self.rs485.display(), self.tcp),
                format!("unit {me}"),
            ),
            (
                "azimuth encoder",
                format!("{} / tcp {}", self.rs485.display(), self.tcp),
                format!("unit {ea}"),
            ),
            (
                "elevation encoder",
                format!("{} / tcp {}", self.rs485.display(), self.tcp),
                format!("unit {ee}"),
            ),
            ("inclinometer", inclinometer.0, inclinometer.1),
            ("fluxgate", fluxgate.0, fluxgate.1),
            (
                "mark detector",
                self.mark.display().to_string(),
                "ascii".into(),
            ),
            (
                "scalar magnetometer",
                self.scalar.display().to_string(),
                "stream".into(),
            ),
            (
                "variometer files",
                self.variometer_dir.display().to_string(),
                "IAGA-2002".into(),
            ),
            (
                "truth",
                self.truth_file.display().to_string(),
                "json".into(),
            ),
        ];
        writeln!(f, "{:<20} {:<56} address", "device", "port")?;
        for (d, p, a) in rows {
            writeln!(f, "{d:<20} {p:<56} {a}")?;
        }
        Ok(())
    }
}

/// The simulated instrument and station.
pub struct Simulator;

/// A running simulator; dropping it stops every task and removes the links.
pub struct SimHandle {
    devices: DeviceTable,
    faults: Faults,
    truth: Truth,
    clock: SimClock,
    tasks: Vec<JoinHandle<()>>,
}

impl Simulator {
    /// Starts serving every device in `dir` and returns where they are. `dir` must be the
    /// simulator's own: created here if missing, else checked ([`dir::claim`]); nothing outside
    /// it is written. Must be called within a tokio runtime.
    pub async fn start(config: SimConfig, dir: &Path) -> Result<SimHandle, SimError> {
        config.validate()?;
        dir::claim(dir)?;
        let variometer_dir = dir.join("variometer");
        dir::check_subdirectory(&variometer_dir)?;
        let wall = diflux_model::time::unix_seconds(jiff::Timestamp::now());
        let t_start = config.start_unix_s(wall)?;
        let clock = SimClock::new(t_start, config.clock.speed);
        let world = Arc::new(Mutex::new(World::new(config.clone(), t_start)));
        let desc = Arc::new(config.description());
        let cfg = Arc::new(config);
        let ctx = Ctx {
            world: world.clone(),
            clock: clock.clone(),
            cfg: cfg.clone(),
            desc: desc.clone(),
        };

        let mut senders = std::collections::HashMap::new();
        let mut receivers = std::collections::HashMap::new();
        for p in Port::ALL {
            let (tx, rx) = watch::channel(true);
            senders.insert(p, tx);
            receivers.insert(p, rx);
        }
        let faults = Faults {
            world: world.clone(),
            clock: clock.clone(),
            ports: Arc::new(senders),
        };
        let truth = Truth {
            world: world.clone(),
            path: dir.join("truth.json"),
        };
        let mut tasks = Vec::new();
        if cfg.faults.is_active() {
            tasks.push(tokio::spawn(
                faults
                    .clone()
                    .inject_at_random(cfg.faults.clone(), cfg.seed),
            ));
        }

        let link = |p: Port| dir.join(p.link_name().expect("serial port"));
        // Open every pseudo-terminal and the listener before returning, so the table is valid.
        let pty =
            |name: &str| Pty::open().map_err(io(format!("opening a pseudo-terminal for {name}")));
        let bus = pty("the RS-485 bus")?;
        transport::pty::relink(bus.path(), &link(Port::Rs485)).map_err(io("linking rs485"))?;
        tasks.push(tokio::spawn(transport::rtu::serve(
            ctx.clone(),
            link(Port::Rs485),
            receivers[&Port::Rs485].clone(),
            bus,
        )));
        for (port, dev) in [
            (Port::Inclinometer, DeviceId::Inclinometer),
            (Port::Fluxgate, DeviceId::Fluxgate),
            (Port::Mark, DeviceId::Mark),
        ] {
            let p = pty(port.link_name().unwrap_or_default())?;
            transport::pty::relink(p.path(), &link(port))
                .map_err(io(format!("linking {port:?}")))?;
            let (ctx, present) = (ctx.clone(), receivers[&port].clone());
            tasks.push(if port == Port::Fluxgate && desc.voltmeter.is_some() {
                tokio::spawn(transport::scpi::serve_pty(ctx, link(port), present, p))
            } else {
                tokio::spawn(transport::ascii_port::serve(
                    ctx,
                    dev,
                    link(port),
                    present,
                    p,
                ))
            });
        }
        let sp = pty("the scalar magnetometer")?;
        transport::pty::relink(sp.path(), &link(Port::Scalar)).map_err(io("linking scalar"))?;
        tasks.push(tokio::spawn(transport::scalar::serve(
            ctx.clone(),
            link(Port::Scalar),
            receivers[&Port::Scalar].clone(),
            sp,
        )));

        let addr = SocketAddr::from(([127, 0, 0, 1], cfg.endpoints.tcp_port));
        let listener =
            transport::tcp::bind(addr).map_err(io(format!("binding Modbus TCP on {addr}")))?;
        let tcp = listener.local_addr().map_err(io("Modbus TCP address"))?;
        tasks.push(tokio::spawn(transport::tcp::serve(
            ctx.clone(),
            listener,
            receivers[&Port::Tcp].clone(),
        )));
        let scpi = match desc.voltmeter {
            Some(_) => Some(serve_voltmeter(
                &ctx,
                receivers[&Port::Scpi].clone(),
                &mut tasks,
            )?),
            None => None,
        };

        let writer = IagaWriter::new(&variometer_dir, cfg.variometer.clone())
            .map_err(io(format!("creating {}", variometer_dir.display())))?;
        let first_second = if cfg.variometer.backfill {
            backfill(&ctx, &variometer_dir).await?
        } else {
            t_start.ceil()
        };
        truth
            .write(t_start)
            .map_err(io(format!("writing {}", truth.path().display())))?;
        tasks.push(tokio::spawn(station_task(
            ctx.clone(),
            writer,
            truth.clone(),
            first_second,
        )));

        let units = world.lock().unwrap_or_else(|p| p.into_inner()).units();
        let devices = DeviceTable {
            dir: dir.to_path_buf(),
            rs485: link(Port::Rs485),
            tcp,
            inclinometer: link(Port::Inclinometer),
            fluxgate: link(Port::Fluxgate),
            mark: link(Port::Mark),
            scalar: link(Port::Scalar),
            variometer_dir,
            truth_file: truth.path().to_path_buf(),
            units,
            inclinometer_unit: desc.units.inclinometer,
            scpi,
        };
        std::fs::write(dir.join("devices.txt"), devices.to_string())
            .map_err(io("writing devices.txt"))?;
        Ok(SimHandle {
            devices,
            faults,
            truth,
            clock,
            tasks,
        })
    }
}

/// Serves the SCPI voltmeter's raw socket on 127.0.0.1 (`endpoints.scpi_port`, or any free
/// port when it or `endpoints.tcp_port` is 0) and returns its address.
fn serve_voltmeter(
    ctx: &Ctx,
    present: watch::Receiver<bool>,
    tasks: &mut Vec<JoinHandle<()>>,
) -> Result<SocketAddr, SimError> {
    let e = &ctx.cfg.endpoints;
    let port = if e.tcp_port == 0 { 0 } else { e.scpi_port };
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    let listener =
        transport::tcp::bind(addr).map_err(io(format!("binding the SCPI voltmeter on {addr}")))?;
    let at = listener
        .local_addr()
        .map_err(io("SCPI voltmeter address"))?;
    tasks.push(tokio::spawn(transport::scpi::serve_tcp(
        ctx.clone(),
        listener,
        present,
    )));
    Ok(at)
}

/// Writes the day's variometer record from midnight up to the instrument's now before the
/// simulator serves anything, as a station's data logger that kept recording while difluxd
/// was down (stopped, killed, or the computer off) would have it: the first observation after
/// a start finds the record fresh. The day is regenerated with this run's truth: an older
/// file of the same day (another run, another seed) is replaced, not mixed into it. Returns
/// the first second (Unix s) the station task is to write.
///
/// A record that cannot be written (a full disk) is no reason not to start: the old file is
/// removed and the station task writes the day from midnight as it can, trying again.
async fn backfill(ctx: &Ctx, dir: &Path) -> Result<f64, SimError> {
    let midnight_s = (ctx.clock.start_s() / 86_400.0).floor() * 86_400.0;
    let (world, clock, cfg, dir) = (
        ctx.world.clone(),
        ctx.clock.clone(),
        ctx.cfg.variometer.clone(),
        dir.to_path_buf(),
    );
    let midnight_ms = (midnight_s * 1000.0) as i64;
    let written = tokio::task::spawn_blocking(move || {
        let until_ms = || clock.now_ms().div_euclid(1000) * 1000;
        let sample = |ms: i64| {
            world
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .variometer_sample(ms as f64 / 1000.0)
        };
        let written = station::iaga_writer::backfill_day(&dir, &cfg, midnight_ms, until_ms, sample);
        (
            written,
            dir.join(station::iaga_writer::file_name(&cfg.iaga_code, midnight_ms)),
        )
    })
    .await
    .map_err(|e| SimError::Io {
        context: "writing the day's variometer record".into(),
        source: std::io::Error::other(e),
    })?;
    match written {
        (Ok(next_ms), _) => Ok(next_ms as f64 / 1000.0),
        (Err(e), today) => {
            tracing::error!(
                "the simulated variometer cannot write the day's record into {} ({e}); \
                 it writes it from midnight as it can",
                today.display()
            );
            match std::fs::remove_file(&today) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io(format!("replacing {}", today.display()))(e)),
            }
            Ok(midnight_s)
        }
    }
}

/// Writes the variometer seconds from `first_second` (Unix s) up to the instrument's now,
/// and refreshes `truth.json`.
async fn station_task(ctx: Ctx, mut writer: IagaWriter, truth: Truth, first_second: f64) {
    let mut next = first_second;
    let mut readings_written = 0;
    let mut failing = false;
    loop {
        let now = ctx.clock.now_s();
        let mut written = Ok(());
        while next <= now {
            let values = ctx.world().variometer_sample(next);
            written = writer.write((next * 1000.0).round() as i64, values);
            // A full disk passes: the same second is tried again at the next tick.
            if written.is_err() {
                break;
            }
            next += 1.0;
        }
        // Lines are written once they are in the file, not when they are in the buffer.
        match written.and_then(|()| writer.flush()) {
            Ok(()) if failing => {
                tracing::info!("the simulated variometer writes its file again");
                failing = false;
            }
            Ok(()) => {}
            Err(e) => {
                if !failing {
                    tracing::error!(
                        "the simulated variometer cannot write its file ({e}); it tries again"
                    );
                }
                failing = true;
            }
        }
        let n = ctx.world().readings.len();
        if n != readings_written {
            readings_written = n;
            let _ = truth.write(now);
        }
        tokio::time::sleep(
            Duration::from_millis(50)
                .min(ctx.clock.real(1.0))
                .max(Duration::from_millis(5)),
        )
        .await;
    }
}

impl SimHandle {
    /// Returns where each device is.
    pub fn devices(&self) -> &DeviceTable {
        &self.devices
    }

    /// Returns the handle that injects faults.
    pub fn faults(&self) -> Faults {
        self.faults.clone()
    }

    /// Returns the handle to the simulator's truth.
    pub fn truth(&self) -> Truth {
        self.truth.clone()
    }

    /// Returns the instrument clock (the daemon's clock when it runs with the simulator
    /// in-process).
    pub fn clock(&self) -> SimClock {
        self.clock.clone()
    }

    /// Stops every task, writes the final truth and removes the device links.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        // Connection tasks are not in `tasks`: closing every port ends them too.
        for p in Port::ALL {
            self.faults.disappear(p);
        }
        for t in self.tasks.drain(..) {
            t.abort();
        }
        let _ = self.truth.write(self.clock.now_s());
        for p in [
            &self.devices.rs485,
            &self.devices.inclinometer,
            &self.devices.fluxgate,
            &self.devices.mark,
            &self.devices.scalar,
        ] {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl Drop for SimHandle {
    fn drop(&mut self) {
        if !self.tasks.is_empty() {
            self.stop();
        }
    }
}

/// Runs the simulator until Ctrl-C or SIGTERM, as `difluxd sim` does, in `dir` (see
/// [`dir::claim`]), or without one in a new private directory under the system's temporary
/// directory, removed when it stops. The table of where each device is and the clock speed
/// are printed on standard output for the user; a device that fails while serving is reported
/// through `tracing`, like every other log record.
pub async fn run_standalone(config: SimConfig, dir: Option<&Path>) -> Result<(), SimError> {
    match dir {
        Some(dir) => serve_until_stopped(config, dir).await,
        None => {
            let private = dir::create_private(&std::env::temp_dir(), PRIVATE_DIR_PREFIX)?;
            let served = serve_until_stopped(config, &private).await;
            // Nobody else could write into it: everything in it is the simulator's.
            if let Err(e) = std::fs::remove_dir_all(&private) {
                tracing::warn!(
                    "removing the simulator's directory {}: {e}",
                    private.display()
                );
            }
            served
        }
    }
}

/// Serves the simulator in `dir` until Ctrl-C or SIGTERM.
async fn serve_until_stopped(config: SimConfig, dir: &Path) -> Result<(), SimError> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).map_err(io("installing the SIGTERM handler"))?;
    let handle = Simulator::start(config, dir).await?;
    {
        use std::io::Write;
        // The table is for whoever started the simulator: one that has stopped reading (a
        // closed pipe) must not stop it.
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{}", handle.devices());
        let _ = writeln!(
            out,
            "instrument clock at {} x real time; Ctrl-C stops",
            handle.clock().speed()
        );
        let _ = out.flush();
    }
    let waited = tokio::select! {
        r = tokio::signal::ctrl_c() => r.map_err(io("waiting for Ctrl-C")),
        _ = term.recv() => Ok(()),
    };
    handle.shutdown();
    waited
}

/// Loads an optional TOML config (default station without one) and runs `run_standalone`
/// on a new multi-threaded runtime.
pub fn run_standalone_blocking(config: Option<&Path>, dir: Option<&Path>) -> Result<(), SimError> {
    let cfg = match config {
        Some(p) => SimConfig::load(p)?,
        None => SimConfig::default(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(io("starting the runtime"))?;
    rt.block_on(run_standalone(cfg, dir))
}
