//! The soak run: a simulated year of nightly observations through `difluxd run --simulate`,
//! with faults injected at random, and a table of what became of every scheduled run.
//!
//! `cargo bench --bench soak -- --nights 365` (see `docs/benchmarks.md` for the options and
//! the published table). Each night is one slot of a dense schedule (every 15 instrument
//! minutes), so the year runs in about `nights × 900 / speed` seconds of real time. Faults:
//!
//! - in the instrument, by the simulator's `[sim.faults]`: link faults on a random device (no
//!   reply, a late reply, garbage, a bad checksum, a Modbus exception) and ports that vanish;
//! - in the process: SIGKILL (a power cut: the daemon comes back after a random time off),
//!   SIGTERM (a stop: it must park, record and exit 0), SIGHUP (a reload: it goes on);
//! - in the database: another program holding an exclusive lock for up to 20 s;
//! - in the disk (when run as root, so that a private tmpfs can be mounted): the station's
//!   file system filled for up to 20 s.
//!
//! An observation is lost when the daemon logged that it was measured and reduced and the
//! database does not hold it complete at the end. The target is none.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use diflux_model::random::SplitMix64;
use diflux_store::{Attempt, ObservationSummary, Status, Store};

#[path = "../tests/integration/dense_station.rs"]
mod dense_station;
use dense_station::{DenseSchedule, dense_station};
use jiff::{SignedDuration, Timestamp};

/// The soak run's options.
#[derive(Parser, Debug)]
struct Options {
    /// Scheduled observations (one slot of 15 instrument minutes each).
    #[arg(long, default_value_t = 365)]
    nights: u32,
    /// Instrument clock speed.
    #[arg(long, default_value_t = 100.0)]
    speed: f64,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mean real seconds between process faults (SIGKILL, SIGTERM, SIGHUP).
    #[arg(long, default_value_t = 60.0)]
    process_fault_s: f64,
    /// Mean real seconds between database locks by another program.
    #[arg(long, default_value_t = 90.0)]
    lock_s: f64,
    /// Mean real seconds between full disks (root only).
    #[arg(long, default_value_t = 120.0)]
    disk_full_s: f64,
    /// Mean link faults per instrument hour.
    #[arg(long, default_value_t = 6.0)]
    link_faults_per_hour: f64,
    /// Mean port losses per instrument hour.
    #[arg(long, default_value_t = 1.0)]
    port_losses_per_hour: f64,
    /// Where the station lives (default: a new directory under the build directory).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// The difluxd binary to run (default: the one built with this benchmark), so that a copy
    /// can be soaked while the tree is rebuilt.
    #[arg(long)]
    daemon: Option<PathBuf>,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

const SLOT_MIN: i64 = 15;
const FIRST_NIGHT: &str = "2026-01-01T00:05:00Z";

/// What the harness counted while the daemon ran.
#[derive(Default)]
struct Counts {
    kills: u32,
    terms: u32,
    clean_stops: u32,
    hups: u32,
    locks: u32,
    disk_fulls: u32,
    unexpected_exits: Vec<String>,
    max_rss_kb: u64,
    max_fds: usize,
    end_rss_kb: u64,
    end_fds: usize,
}

/// A fault the harness injects from outside the daemon.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Injection {
    Process,
    Lock,
    DiskFull,
}

fn main() {
    let options = Options::parse();
    let dir = options.dir.clone().unwrap_or_else(|| {
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("soak-{}", std::process::id()))
    });
    // The station's files (configuration, database, simulator) in a directory of their own,
    // which can be a private file system to fill; the logs and the table beside it.
    let station = dir.join("station");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&station).expect("creating the station directory");
    let tmpfs = mount_tmpfs(&station);
    let started = Instant::now();
    let first = FIRST_NIGHT.parse::<Timestamp>().unwrap();
    let end = first + SignedDuration::from_mins(SLOT_MIN * i64::from(options.nights));
    let counts = soak(&options, &dir, &station, first, end, tmpfs);
    let real = started.elapsed();
    let table = report(&options, &dir, &station, first, end, &counts, real, tmpfs);
    println!("{table}");
    let _ = std::fs::write(dir.join("table.md"), &table);
    if tmpfs {
        let _ = Command::new("umount").arg(&station).status();
    }
    println!("logs and table in {}", dir.display());
}

/// Mounts a private tmpfs on the station's directory so that a full disk can be made
/// without touching the machine's own; only root may.
fn mount_tmpfs(dir: &Path) -> bool {
    let is_root = std::fs::read_to_string("/proc/self/status")
        .map(|s| {
            s.lines()
                .any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0"))
        })
        .unwrap_or(false);
    is_root
        && Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=512m,mode=0700", "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
}

/// Runs the daemon from `first` to `end` in instrument time, injecting faults.
fn soak(
    options: &Options,
    dir: &Path,
    station: &Path,
    first: Timestamp,
    end: Timestamp,
    tmpfs: bool,
) -> Counts {
    let binary = options
        .daemon
        .clone()
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_difluxd")));
    let mut rng = SplitMix64::new(options.seed);
    let mut counts = Counts::default();
    let mut at = first - SignedDuration::from_mins(4);
    let mut segment = 0u32;
    let mut trace = MemoryTrace::create(&dir.join("rss.csv"), &station.join("difluxd-sim.sqlite"));
    while at < end {
        write_config(station, options, at);
        let log = dir.join(format!("daemon-{segment:04}.log"));
        let mut daemon = start_daemon(&binary, station, options.speed, &log);
        let t0 = Instant::now();
        let instrument_now = |t0: Instant| {
            at + SignedDuration::try_from(t0.elapsed().mul_f64(options.speed)).unwrap()
        };
        let mut next = next_injections(&mut rng, options, tmpfs);
        let ended = loop {
            std::thread::sleep(Duration::from_millis(250));
            if let Some(resources) = sample(&daemon, &mut counts) {
                trace.record(instrument_now(t0), segment, daemon.id(), resources);
            }
            if let Some(status) = daemon.try_wait().expect("waiting for the daemon") {
                counts
                    .unexpected_exits
                    .push(format!("segment {segment}: {status}"));
                break instrument_now(t0);
            }
            if instrument_now(t0) >= end {
                stop(&mut daemon, &mut counts);
                break instrument_now(t0);
            }
            let elapsed = t0.elapsed().as_secs_f64();
            let Some((due, injection)) = next
                .iter()
                .copied()
                .enumerate()
                .filter(|(_, (t, _))| *t <= elapsed)
                .map(|(k, (_, i))| (k, i))
                .next()
            else {
                continue;
            };
            next[due].0 = elapsed + exponential(&mut rng, mean_s(options, injection));
            match injection {
                Injection::Lock => {
                    counts.locks += 1;
                    lock_database(station, rng.range(2.0, 20.0));
                }
                Injection::DiskFull => {
                    counts.disk_fulls += 1;
                    fill_disk(station, rng.range(2.0, 20.0));
                }
                Injection::Process => match rng.next_u64() % 3 {
                    0 => {
                        counts.kills += 1;
                        let _ = daemon.kill();
                        let _ = daemon.wait();
                        // A power cut: the station is off for up to an hour of instrument
                        // time before it comes back.
                        break instrument_now(t0)
                            + SignedDuration::from_secs(rng.range(0.0, 3600.0) as i64);
                    }
                    1 => {
                        counts.terms += 1;
                        stop(&mut daemon, &mut counts);
                        break instrument_now(t0);
                    }
                    _ => {
                        counts.hups += 1;
                        signal(&daemon, "HUP");
                    }
                },
            }
        };
        // The next segment starts on the next whole minute of instrument time.
        at = ended
            .round(
                jiff::TimestampRound::new()
                    .smallest(jiff::Unit::Minute)
                    .mode(jiff::RoundMode::Ceil),
            )
            .unwrap();
        segment += 1;
        print!(".");
        let _ = std::io::stdout().flush();
    }
    println!();
    counts
}

/// The first due time (real seconds from the segment's start) of each kind of injection.
fn next_injections(rng: &mut SplitMix64, options: &Options, tmpfs: bool) -> Vec<(f64, Injection)> {
    let mut kinds = vec![Injection::Process, Injection::Lock];
    if tmpfs {
        kinds.push(Injection::DiskFull);
    }
    kinds
        .into_iter()
        .map(|i| (exponential(rng, mean_s(options, i)), i))
        .collect()
}

fn mean_s(options: &Options, injection: Injection) -> f64 {
    match injection {
        Injection::Process => options.process_fault_s,
        Injection::Lock => options.lock_s,
        Injection::DiskFull => options.disk_full_s,
    }
}

/// An exponential waiting time of mean `mean` (infinite for a mean of 0: never).
fn exponential(rng: &mut SplitMix64, mean: f64) -> f64 {
    if mean <= 0.0 {
        return f64::INFINITY;
    }
    rng.exponential(mean)
}

/// The simulated station's configuration with the soak's schedule, clock start and faults.
fn write_config(dir: &Path, options: &Options, start: Timestamp) {
    let schedule = DenseSchedule {
        every_min: SLOT_MIN as u32,
        retry_interval_min: 4,
        retry_window_min: 10,
    };
    let sim = format!(
        "seed = {seed}\n[sim.clock]\nstart = \"{start}\"\n[sim.faults]\n\
         link_faults_per_hour = {links}\nport_losses_per_hour = {ports}\n",
        seed = options.seed,
        start = start.strftime("%Y-%m-%dT%H:%M:%SZ"),
        links = options.link_faults_per_hour,
        ports = options.port_losses_per_hour,
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::write(
        dir.join("station.toml"),
        dense_station(root, &schedule, &sim),
    )
    .unwrap();
}

fn start_daemon(binary: &Path, dir: &Path, speed: f64, log: &Path) -> Child {
    Command::new(binary)
        .args(["run", "--config", "station.toml", "--simulate", "--speed"])
        .arg(speed.to_string())
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("creating the daemon's log"))
        .spawn()
        .expect("difluxd starts")
}

fn signal(daemon: &Child, name: &str) {
    let _ = Command::new("kill")
        .arg(format!("-{name}"))
        .arg(daemon.id().to_string())
        .status();
}

/// Stops the daemon with SIGTERM and counts whether it stopped cleanly within a minute.
fn stop(daemon: &mut Child, counts: &mut Counts) {
    signal(daemon, "TERM");
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        if let Some(status) = daemon.try_wait().expect("waiting for the daemon") {
            if status.success() {
                counts.clean_stops += 1;
            } else {
                counts
                    .unexpected_exits
                    .push(format!("on SIGTERM: {status}"));
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    counts
        .unexpected_exits
        .push("no exit within 60 s of SIGTERM".into());
    let _ = daemon.kill();
    let _ = daemon.wait();
}

/// The daemon's resident memory (kB) and open descriptors at one moment.
#[derive(Debug, Clone, Copy)]
struct Resources {
    rss_kb: u64,
    fds: usize,
}

/// Records the daemon's resident memory and open descriptors, and returns them while the
/// process is there to be read.
fn sample(daemon: &Child, counts: &mut Counts) -> Option<Resources> {
    let proc = PathBuf::from(format!("/proc/{}", daemon.id()));
    let rss_kb = std::fs::read_to_string(proc.join("status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0);
    let fds = std::fs::read_dir(proc.join("fd")).map_or(0, |d| d.count());
    if rss_kb == 0 {
        return None;
    }
    counts.max_rss_kb = counts.max_rss_kb.max(rss_kb);
    counts.max_fds = counts.max_fds.max(fds);
    counts.end_rss_kb = rss_kb;
    counts.end_fds = fds;
    Some(Resources { rss_kb, fds })
}

/// The daemon's resources over the run, one row every [`MemoryTrace::EVERY`] of real time
/// in `rss.csv` beside the table, with the database's size (file and write-ahead log), so
/// that growth can be told from the size a process reaches in its life.
struct MemoryTrace {
    out: Option<std::io::BufWriter<std::fs::File>>,
    database: PathBuf,
    started: Instant,
    last: Option<Instant>,
}

impl MemoryTrace {
    const EVERY: Duration = Duration::from_secs(2);

    /// Starts the trace in `path` (a trace that cannot be written is left out, with a
    /// warning: the run's table does not need it).
    fn create(path: &Path, database: &Path) -> Self {
        let out = match std::fs::File::create(path) {
            Ok(f) => {
                let mut w = std::io::BufWriter::new(f);
                let _ = writeln!(w, "real_s,instrument,segment,pid,rss_kb,fds,database_kb");
                Some(w)
            }
            Err(e) => {
                eprintln!("no memory trace: {}: {e}", path.display());
                None
            }
        };
        Self {
            out,
            database: database.to_path_buf(),
            started: Instant::now(),
            last: None,
        }
    }

    /// Adds a row for the daemon `pid` of `segment` at instrument time `at`, unless the last
    /// row is more recent than [`MemoryTrace::EVERY`].
    fn record(&mut self, at: Timestamp, segment: u32, pid: u32, resources: Resources) {
        let now = Instant::now();
        if self.last.is_some_and(|l| now - l < Self::EVERY) {
            return;
        }
        self.last = Some(now);
        let size = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len());
        let database_kb = (size(&self.database) + size(&wal_of(&self.database))) / 1024;
        if let Some(out) = self.out.as_mut() {
            let _ = writeln!(
                out,
                "{:.1},{at},{segment},{pid},{},{},{database_kb}",
                (now - self.started).as_secs_f64(),
                resources.rss_kb,
                resources.fds,
            );
            let _ = out.flush();
        }
    }
}

/// The write-ahead log beside a database.
fn wal_of(database: &Path) -> PathBuf {
    let mut name = database.as_os_str().to_os_string();
    name.push("-wal");
    PathBuf::from(name)
}

/// Holds an exclusive lock on the database from another program (Python's sqlite3) for
/// `seconds`, in the background.
fn lock_database(dir: &Path, seconds: f64) {
    let db = dir.join("difluxd-sim.sqlite");
    if !db.exists() {
        return;
    }
    let script = format!(
        "import sqlite3, time\n\
         c = sqlite3.connect({db:?}, isolation_level=None, timeout=30)\n\
         c.execute('BEGIN EXCLUSIVE')\n\
         time.sleep({seconds})\n\
         c.execute('ROLLBACK')\n",
        db = db.display().to_string(),
    );
    let _ = Command::new("python3")
        .arg("-c")
        .arg(script)
        .stderr(Stdio::null())
        .spawn();
}

/// Fills the station's file system for `seconds`, in the background, then frees it.
fn fill_disk(dir: &Path, seconds: f64) {
    let filler = dir.join("filler");
    std::thread::spawn(move || {
        if let Ok(mut f) = std::fs::File::create(&filler) {
            // Smaller and smaller blocks, so that not even a page is left.
            for size in [1 << 20, 1 << 12, 1] {
                let block = vec![0u8; size];
                while f.write_all(&block).is_ok() {}
            }
            let _ = f.sync_all();
        }
        std::thread::sleep(Duration::from_secs_f64(seconds));
        let _ = std::fs::remove_file(&filler);
    });
}

/// What the soak's database holds at the end.
struct Stored {
    observations: Vec<ObservationSummary>,
    attempts: Vec<Attempt>,
    integrity: String,
}

/// Reads the soak's observations and attempts between `first` and `end` (with a margin), and
/// SQLite's verdict on the file.
fn read_stored(db: &Path, first: Timestamp, end: Timestamp) -> Stored {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let store = Store::open_read_only(db)
            .await
            .expect("the soak's database opens");
        let from = first - SignedDuration::from_hours(1);
        let to = end + SignedDuration::from_hours(48);
        Stored {
            observations: store.observations_between(from, to).await.unwrap(),
            attempts: store.attempts_between(from, to).await.unwrap(),
            integrity: store
                .integrity_check()
                .await
                .unwrap_or_else(|e| e.to_string()),
        }
    })
}

/// The observations counted by status and by reason, and the attempts that began no
/// observation by outcome, stage and reason.
struct Tally {
    by_status: BTreeMap<String, usize>,
    reasons: BTreeMap<String, usize>,
    outcomes: BTreeMap<String, usize>,
}

fn tally(observations: &[ObservationSummary], attempts: &[Attempt]) -> Tally {
    let mut by_status: BTreeMap<String, usize> = BTreeMap::new();
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for o in observations {
        *by_status
            .entry(format!("{:?}", o.status).to_lowercase())
            .or_default() += 1;
        if let Some(reason) = &o.reason {
            *reasons.entry(short(reason)).or_default() += 1;
        }
    }
    let mut outcomes: BTreeMap<String, usize> = BTreeMap::new();
    for a in attempts.iter().filter(|a| a.observation_id.is_none()) {
        *outcomes
            .entry(format!(
                "{:?} at {}: {}",
                a.outcome,
                a.stage,
                short(&a.reason)
            ))
            .or_default() += 1;
    }
    Tally {
        by_status,
        reasons,
        outcomes,
    }
}

/// Reads the database and the logs and writes the table.
#[allow(clippy::too_many_arguments)]
fn report(
    options: &Options,
    dir: &Path,
    station: &Path,
    first: Timestamp,
    end: Timestamp,
    counts: &Counts,
    real: Duration,
    tmpfs: bool,
) -> String {
    let stored = read_stored(&station.join("difluxd-sim.sqlite"), first, end);
    let (observations, attempts, integrity) =
        (&stored.observations, &stored.attempts, &stored.integrity);
    let measured = measured_ids(dir);
    let complete: BTreeSet<i64> = observations
        .iter()
        .filter(|o| o.status == Status::Complete)
        .map(|o| o.id)
        .collect();
    let lost: Vec<i64> = measured.difference(&complete).copied().collect();
    let Tally {
        by_status,
        reasons,
        outcomes,
    } = tally(observations, attempts);
    let served: BTreeSet<Timestamp> = observations.iter().filter_map(|o| o.scheduled_at).collect();
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| soak (seed {}, speed {}×) | value |",
        options.seed, options.speed
    );
    let _ = writeln!(t, "|---|---|");
    let row = |t: &mut String, k: &str, v: String| {
        let _ = writeln!(t, "| {k} | {v} |");
    };
    row(&mut t, "instrument time", format!("{first} to {end}"));
    row(
        &mut t,
        "real time",
        format!("{:.1} min", real.as_secs_f64() / 60.0),
    );
    row(&mut t, "slots scheduled", options.nights.to_string());
    row(
        &mut t,
        "slots with an observation",
        served.len().to_string(),
    );
    for (status, n) in &by_status {
        row(&mut t, &format!("observations {status}"), n.to_string());
    }
    for (reason, n) in &reasons {
        row(&mut t, &format!("  reason: {reason}"), n.to_string());
    }
    for (outcome, n) in &outcomes {
        row(
            &mut t,
            &format!("attempt without observation: {outcome}"),
            n.to_string(),
        );
    }
    row(
        &mut t,
        "measured and reduced (logged)",
        measured.len().to_string(),
    );
    row(
        &mut t,
        "**lost** (measured, not stored complete)",
        format!("**{}** {lost:?}", lost.len()),
    );
    row(
        &mut t,
        "SIGKILL / SIGTERM (clean) / SIGHUP",
        format!(
            "{} / {} ({}) / {}",
            counts.kills, counts.terms, counts.clean_stops, counts.hups
        ),
    );
    row(
        &mut t,
        "database locked by another program",
        counts.locks.to_string(),
    );
    row(
        &mut t,
        "disk full",
        if tmpfs {
            counts.disk_fulls.to_string()
        } else {
            "not injected (needs root for a private tmpfs)".into()
        },
    );
    row(
        &mut t,
        "link faults / port losses per instrument hour",
        format!(
            "{} / {}",
            options.link_faults_per_hour, options.port_losses_per_hour
        ),
    );
    row(
        &mut t,
        "unexpected daemon exits",
        format!(
            "{} {:?}",
            counts.unexpected_exits.len(),
            counts.unexpected_exits
        ),
    );
    row(&mut t, "integrity_check", integrity.clone());
    row(
        &mut t,
        "RSS at the end / largest",
        format!(
            "{:.1} / {:.1} MB",
            counts.end_rss_kb as f64 / 1024.0,
            counts.max_rss_kb as f64 / 1024.0
        ),
    );
    row(
        &mut t,
        "descriptors at the end / most",
        format!("{} / {}", counts.end_fds, counts.max_fds),
    );
    t
}

/// The ids of the observations the daemons logged as measured and reduced.
fn measured_ids(dir: &Path) -> BTreeSet<i64> {
    let mut ids = BTreeSet::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !(name.starts_with("daemon-") && name.ends_with(".log")) {
            continue;
        }
        let text = std::fs::read_to_string(entry.path()).unwrap_or_default();
        for line in text.lines() {
            if let Some((_, rest)) = line.split_once("observation ")
                && let Some((id, _)) = rest.split_once(" measured and reduced")
                && let Ok(id) = id.trim().parse()
            {
                ids.insert(id);
            }
        }
    }
    ids
}

/// A reason without its numbers, so that alike reasons count together.
fn short(reason: &str) -> String {
    let text: String = reason
        .chars()
        .map(|c| if c.is_ascii_digit() { '#' } else { c })
        .collect();
    let text = text.split("\n").next().unwrap_or_default().to_string();
    if text.chars().count() > 90 {
        format!("{}…", text.chars().take(90).collect::<String>())
    } else {
        text
    }
}
