//! Two simulated stations observe under the daemon and sync into one central PostgreSQL
//! store: the server is stopped while they observe and restarted, a `difluxd sync` is killed
//! part-way, and in the end the store holds every observation of each station exactly once
//! with the same values as the station's SQLite database.
//!
//! The observations are full simulated ones (`difluxd run --simulate` at 100×, one set each).
//! The test runs a PostgreSQL server of its own (`scripts/postgres.sh`), since it stops and
//! restarts it; like every test of the central store it needs `scripts/test.sh`'s
//! environment (`DIFLUX_POSTGRES_URL`), and `DIFLUX_SKIP_POSTGRES=1` skips it.
//!
//! A simulated year synced into a fresh database of that environment's server draws the same
//! `plot` from the central store as from the station's database.

use crate::daemon::{start_daemon, station, statuses, terminate, wait_for};
use crate::helpers::{difluxd, root, s, scratch, success};
use diflux_central::testing::{Relay, assert_same, fresh_database, server_url};
use diflux_central::{Central, sync};
use diflux_store::{Status, Store};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A PostgreSQL server of this test's own, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    port: u16,
    ca: PathBuf,
}

impl Cluster {
    fn start() -> Cluster {
        let dir = std::env::temp_dir().join(format!("difluxd-network-pg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = postgres(&["start", &dir.display().to_string()]);
        let url = out
            .lines()
            .find_map(|l| l.strip_prefix("DIFLUX_POSTGRES_URL="))
            .expect("the server's URL")
            .to_string();
        let port = url
            .rsplit_once(':')
            .and_then(|(_, rest)| rest.split('/').next())
            .and_then(|p| p.parse().ok())
            .expect("a port in the URL");
        Cluster {
            ca: dir.join("ca.pem"),
            dir,
            port,
        }
    }

    fn stop(&self) {
        postgres(&["stop", &self.dir.display().to_string()]);
    }

    fn restart(&self) {
        postgres(&[
            "start",
            &self.dir.display().to_string(),
            &self.port.to_string(),
        ]);
    }

    /// The superuser's URL of the database the test uses as the central store.
    fn admin_url(&self) -> String {
        format!("postgres://postgres@127.0.0.1:{}/postgres", self.port)
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(root().join("scripts/postgres.sh"))
            .args(["stop", &self.dir.display().to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn postgres(args: &[&str]) -> String {
    let out = Command::new("bash")
        .arg(root().join("scripts/postgres.sh"))
        .args(args)
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "scripts/postgres.sh {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// The station configuration `station.toml` of `dir` made station `code`, syncing into the
/// central store at `port` over TLS checked with `ca`, one item per batch.
fn join_network(dir: &Path, code: &str, port: u16, ca: &Path, file: &str) {
    // The simulated station's configuration as written for the daemon tests, kept aside.
    let base = dir.join("simulated-station.toml");
    if !base.exists() {
        std::fs::copy(dir.join("station.toml"), &base).unwrap();
    }
    let text = std::fs::read_to_string(&base).unwrap();
    let text = text.replace("iaga_code = \"SIM\"", &format!("iaga_code = \"{code}\""));
    // The simulator names its variometer files after the station too.
    let text = format!(
        "{text}\n[sim.variometer]\niaga_code = \"{code}\"\n\n[central]\nhost = \"127.0.0.1\"\nport = {port}\ndbname = \"postgres\"\n\
         role = \"station_{}\"\npassword_file = \"central.password\"\ntls = \"verify-full\"\n\
         ca_file = \"{}\"\nbatch_size = 1\ntimeout_s = 20\n",
        code.to_lowercase(),
        ca.display()
    );
    std::fs::write(dir.join(file), text).unwrap();
    let password = dir.join("central.password");
    std::fs::write(&password, format!("secret-{code}\n")).unwrap();
    std::fs::set_permissions(&password, std::fs::Permissions::from_mode(0o600)).unwrap();
}

fn complete(s: &[Status]) -> usize {
    s.iter().filter(|x| **x == Status::Complete).count()
}

/// Observations the central store holds of `code` (through `central`, made on `rt`).
fn held(rt: &tokio::runtime::Runtime, central: &Central, code: &str) -> usize {
    rt.block_on(central.observation_uuids(code))
        .map_or(0, |u| u.len())
}

/// A relay to `port` slowed down by `delay` per chunk, on a thread of its own until the
/// returned sender is dropped; returns its port.
fn slow_relay(port: u16, delay: Duration) -> (u16, std::sync::mpsc::Sender<()>) {
    let (port_tx, port_rx) = std::sync::mpsc::channel();
    let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
    std::thread::spawn(move || {
        runtime().block_on(async move {
            let relay = Relay::start(port).await;
            relay.slow_down(delay);
            port_tx.send(relay.port).unwrap();
            let _ = tokio::task::spawn_blocking(move || stop_rx.recv()).await;
        })
    });
    (port_rx.recv().unwrap(), stop_tx)
}

fn sync_command(dir: &Path, config: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_difluxd"));
    c.args(["sync", "--config", config])
        .current_dir(dir)
        .stdin(Stdio::null());
    c
}

#[test]
fn two_stations_sync_through_a_server_restart_and_a_killed_sync() {
    if server_url().is_none() {
        return;
    }
    let cluster = Cluster::start();
    let rt = runtime();
    let admin_url = cluster.admin_url();
    success(&difluxd(&["central", "--url", &admin_url, "migrate"], None));
    let stations: Vec<(&str, PathBuf)> = ["AAA", "BBB"]
        .into_iter()
        .map(|code| {
            let dir = station(&format!("network-{code}"), "2026-12-12T00:55:00Z");
            join_network(&dir, code, cluster.port, &cluster.ca, "station.toml");
            // Simulated stations sync only into stations registered for simulations.
            let role = format!("station_{}", code.to_lowercase());
            let password = dir.join("central.password");
            let added = difluxd(
                &[
                    "central",
                    "--url",
                    &admin_url,
                    "add-station",
                    "--code",
                    code,
                    "--role",
                    &role,
                    "--password-file",
                    s(&password),
                    "--simulated",
                ],
                None,
            );
            assert!(
                success(&added).contains(&format!("simulations' station {code} registered")),
                "{added:?}"
            );
            (code, dir)
        })
        .collect();
    let admin = rt.block_on(Central::connect_url(&admin_url)).unwrap();

    // Both observe; the daemon sends each observation after it.
    let mut daemons: Vec<_> = stations.iter().map(|(_, d)| start_daemon(d)).collect();
    let limit = Duration::from_secs(240);
    for (code, dir) in &stations {
        wait_for(dir, "a complete observation", limit, |s| complete(s) >= 1);
        let t0 = Instant::now();
        while held(&rt, &admin, code) < 1 {
            assert!(
                t0.elapsed() < limit,
                "station {code}'s observation never arrived"
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    // The server goes down: the stations go on observing, their syncs fail and are logged.
    cluster.stop();
    let before: Vec<usize> = stations
        .iter()
        .map(|(_, d)| complete(&statuses(&d.join("difluxd-sim.sqlite"))))
        .collect();
    for ((_, dir), n) in stations.iter().zip(&before) {
        let s = wait_for(dir, "two more observations", limit, |s| {
            complete(s) >= n + 2
        });
        assert!(!s.contains(&Status::Failed), "{s:?}");
    }
    for d in &mut daemons {
        assert!(terminate(d).success());
    }
    for (_, dir) in &stations {
        let log = std::fs::read_to_string(dir.join("daemon.log")).unwrap();
        assert!(log.contains("central store: sync failed"), "{log}");
    }
    cluster.restart();

    // Station AAA's sync over a slow link, killed as soon as its first batch has arrived.
    let (code, dir) = &stations[0];
    let had = held(&rt, &admin, code);
    let (relay_port, relay) = slow_relay(cluster.port, Duration::from_millis(30));
    join_network(dir, code, relay_port, &cluster.ca, "relayed.toml");
    let mut child = sync_command(dir, "relayed.toml")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while held(&rt, &admin, code) == had {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sync ended before its first batch arrived"
        );
        assert!(t0.elapsed() < limit, "the sync's first batch never arrived");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    drop(relay);
    let store_a = rt.block_on(Store::open_read_only(&dir.join("difluxd-sim.sqlite")));
    let ended = rt.block_on(store_a.unwrap().observation_keys()).unwrap();
    let ended = ended.iter().filter(|k| k.status != Status::Running).count();
    let part = held(&rt, &admin, code);
    eprintln!("{code}: sync killed with {part} of {ended} observations held ({had} before it)");
    assert!(
        had < part && part < ended,
        "killed part-way: {had} held before, {part} after, {ended} to hold"
    );

    // Run again, each station: everything arrives once.
    for (code, dir) in &stations {
        let out = sync_command(dir, "station.toml").output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{code}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            text.contains(&format!("(station {code})"))
                && text.contains("backlog        0 observations, 0 attempts, 0 results"),
            "{text}"
        );
        let again = sync_command(dir, "station.toml").output().unwrap();
        let again = String::from_utf8_lossy(&again.stdout);
        assert!(
            again.contains("sent           0 observations, 0 attempts, 0 results"),
            "{again}"
        );
        rt.block_on(async {
            let store = Store::open_read_only(&dir.join("difluxd-sim.sqlite"))
                .await
                .unwrap();
            assert_same(&store, &admin, code).await;
            store.close().await;
        });
    }

    // The network's view: both stations heard from; each one's export from the central
    // store is its own database's.
    let difluxd = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_difluxd"))
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "{args:?}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        text
    };
    let url = cluster.admin_url();
    // The stations' clocks started on 12 December.
    let at = ["--at", "2026-12-13T00:00:00Z"];
    let status = difluxd(&[&["network", "status", "--central", &url], &at[..]].concat());
    assert!(
        status.contains("(2 stations;")
            && status.contains("AAA (simulations): ok")
            && status.contains("BBB (simulations): ok")
            && status.contains("silent: none"),
        "{status}"
    );
    for (code, dir) in &stations {
        let db = dir.join("difluxd-sim.sqlite");
        let range = [
            "--format",
            "csv",
            "--from",
            "2000-01-01",
            "--to",
            "2099-12-31",
        ];
        let mine = difluxd(&[&["export", "--db", db.to_str().unwrap()], &range[..]].concat());
        let central = difluxd(
            &[
                &["export", "--central", &url, "--station", code],
                &range[..],
            ]
            .concat(),
        );
        assert!(mine.lines().count() > 1, "{mine}");
        assert_eq!(central, mine, "{code}");
    }
    rt.block_on(admin.close());
    for (_, dir) in &stations {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// The superuser's URL of database `name` on the server of `url`.
fn database_url(url: &str, name: &str) -> String {
    let (server, _) = url
        .rsplit_once('/')
        .expect("a database in DIFLUX_POSTGRES_URL");
    format!("{server}/{name}")
}

#[test]
fn a_plot_from_the_central_store_is_the_one_from_the_stations_database() {
    let Some(url) = server_url() else { return };
    let year = crate::exports::year_db();
    let dir = scratch("network", "plot");
    let rt = runtime();
    let central_url = rt.block_on(async {
        let db = fresh_database(&url, "plot_central").await;
        let config = db.station("TST", &dir).await;
        let store = Store::open_read_only(year).await.unwrap();
        let central = Central::connect_station(&config).await.unwrap();
        let report = sync(&store, &central, "TST", 100).await.unwrap();
        assert!(report.sent.observations >= 365, "{report:?}");
        assert!(report.backlog.is_empty(), "{report:?}");
        central.close().await;
        store.close().await;
        database_url(&url, &db.name)
    });
    let plot = |source: &[&str], range: &[&str], name: &str| {
        let out = dir.join(name);
        let args = [&["plot"], source, range, &["--out", s(&out)]].concat();
        success(&difluxd(&args, None));
        std::fs::read_to_string(&out).unwrap()
    };
    let station = ["--db", s(year)];
    let central = ["--central", central_url.as_str(), "--station", "TST"];
    // The whole year (its range from the stored sets), and one season.
    for (range, title) in [
        (&[][..], "TST baselines, 2026-01-01 to 2026-12-31"),
        (
            &["--from", "2026-04-01", "--to", "2026-06-30"][..],
            "TST baselines, 2026-04-01 to 2026-06-30",
        ),
    ] {
        let mine = plot(&station, range, "station.svg");
        let theirs = plot(&central, range, "central.svg");
        assert!(
            mine.contains(title) && mine.contains("id=\"N0-observed\""),
            "{title}"
        );
        assert_eq!(theirs, mine, "{title}");
    }
}
