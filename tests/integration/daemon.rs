//! The daemon against the built-in simulator: several scheduled runs stored, SIGTERM ends it
//! cleanly, SIGKILL mid-observation leaves an aborted record and the next run goes normally,
//! a second observer is refused the instrument, and a database locked by another program
//! does not stop the daemon.

use crate::dense_station::{DenseSchedule, dense_station};
use crate::helpers::{
    SIGHUP, SIGINT, SIGTERM, exit_within, observations, root, runtime, send_signal,
    wait_for_observations,
};
use diflux_store::{Status, Store};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// A station directory with the simulated configuration, a dense schedule (every 20 min)
/// and the simulator's clock starting at `start`.
pub(crate) fn station(name: &str, start: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("difluxd-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    write_config(&dir, start);
    dir
}

pub(crate) fn write_config(dir: &Path, start: &str) {
    let schedule = DenseSchedule {
        every_min: 20,
        retry_interval_min: 5,
        retry_window_min: 15,
    };
    let sim = format!("seed = 7\n[sim.clock]\nstart = \"{start}\"\n");
    std::fs::write(
        dir.join("station.toml"),
        dense_station(&root(), &schedule, &sim),
    )
    .unwrap();
}

pub(crate) fn start_daemon(dir: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args([
            "run",
            "--config",
            "station.toml",
            "--simulate",
            "--speed",
            "100",
        ])
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("daemon.log")).unwrap())
        .spawn()
        .expect("difluxd starts")
}

/// Statuses of all observations, oldest first.
pub(crate) fn statuses(db: &Path) -> Vec<Status> {
    observations(db).iter().map(|o| o.status).collect()
}

pub(crate) fn wait_for(
    dir: &Path,
    what: &str,
    limit: Duration,
    done: impl Fn(&[Status]) -> bool,
) -> Vec<Status> {
    let db = dir.join("difluxd-sim.sqlite");
    let found = wait_for_observations(&db, what, limit, &dir.join("daemon.log"), |o| {
        done(&o.iter().map(|x| x.status).collect::<Vec<_>>())
    });
    found.iter().map(|o| o.status).collect()
}

pub(crate) fn terminate(child: &mut Child) -> std::process::ExitStatus {
    send_signal(child, SIGTERM);
    exit_within(child, Duration::from_secs(60), "daemon after SIGTERM")
}

fn baselines(dir: &Path) -> Vec<(f64, f64, f64)> {
    runtime().block_on(async {
        let store = Store::open_read_only(&dir.join("difluxd-sim.sqlite"))
            .await
            .unwrap();
        let from = jiff::Timestamp::from_second(0).unwrap();
        let to = jiff::Timestamp::from_second(4_000_000_000).unwrap();
        let mut out = Vec::new();
        for o in store.observations_between(from, to).await.unwrap() {
            for set in store.sets(o.id).await.unwrap() {
                if let Some(r) = set.results.iter().find(|r| r.result.method == "exact")
                    && let diflux_store::Baselines::Hez { h_nt, d_rad, z_nt } = r.result.baselines
                {
                    out.push((h_nt, d_rad.to_degrees(), z_nt));
                }
            }
        }
        out
    })
}

/// The simulator's default HEZ baselines (its `[sim]` defaults), from its truth file.
fn true_baseline(dir: &Path) -> (f64, f64, f64) {
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("difluxd-sim.sqlite.sim/truth.json")).unwrap(),
    )
    .unwrap();
    let b = &truth["baseline_now"]["Hez"];
    (
        b["n0_nt"].as_f64().expect("HEZ baseline in truth.json"),
        b["d0_rad"]
            .as_f64()
            .expect("HEZ baseline in truth.json")
            .to_degrees(),
        b["z0_nt"].as_f64().expect("HEZ baseline in truth.json"),
    )
}

#[test]
fn scheduled_runs_each_store_one_observation_within_tolerance_of_the_truth() {
    let dir = station("schedule", "2026-12-12T00:55:00Z");
    let mut daemon = start_daemon(&dir);
    let s = wait_for(
        &dir,
        "three complete observations",
        Duration::from_secs(240),
        |s| s.iter().filter(|x| **x == Status::Complete).count() >= 3,
    );
    assert!(
        s.iter()
            .all(|x| *x == Status::Complete || *x == Status::Running),
        "{s:?}"
    );
    let status = terminate(&mut daemon);
    assert!(status.success(), "exit {status:?}");
    let b = baselines(&dir);
    assert!(b.len() >= 3, "{b:?}");
    let t = true_baseline(&dir);
    for (n0, d0, z0) in &b {
        assert!(
            (n0 - t.0).abs() < 1.0 && (z0 - t.2).abs() < 1.0,
            "{b:?} vs {t:?}"
        );
        assert!((d0 - t.1).abs() * 3600.0 < 10.0, "{b:?} vs {t:?}");
    }
    // The baselines of consecutive nights agree (the simulator's drift is slow).
    let spread = b.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max)
        - b.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
    assert!(spread < 1.0, "{b:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn killed_mid_observation_leaves_an_aborted_record_and_the_next_run_completes() {
    let dir = station("kill", "2026-12-12T00:59:00Z");
    let mut daemon = start_daemon(&dir);
    wait_for(
        &dir,
        "an observation to start",
        Duration::from_secs(120),
        |s| s.contains(&Status::Running),
    );
    std::thread::sleep(Duration::from_millis(1500));
    daemon.kill().unwrap();
    daemon.wait().unwrap();
    assert_eq!(statuses(&dir.join("difluxd-sim.sqlite")), [Status::Running]);
    // Restart later in the night: the interrupted run is recorded as aborted, the next runs.
    write_config(&dir, "2026-12-12T01:15:00Z");
    let mut daemon = start_daemon(&dir);
    let s = wait_for(
        &dir,
        "the next observation",
        Duration::from_secs(180),
        |s| s.contains(&Status::Complete),
    );
    assert_eq!(s[0], Status::Aborted, "{s:?}");
    assert!(terminate(&mut daemon).success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_second_observer_is_refused_and_the_first_ones_observation_completes() {
    let dir = station("second", "2026-12-12T00:59:00Z");
    let mut daemon = start_daemon(&dir);
    wait_for(
        &dir,
        "an observation to start",
        Duration::from_secs(120),
        |s| s.contains(&Status::Running),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(["observe", "--simulate", "--db", "difluxd-sim.sqlite"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("is in use by process {} (`", daemon.id()))
            && stderr.contains("observing since"),
        "the refusal names the holder: {stderr}"
    );
    // The daemon's observation was left alone: it completes.
    let s = wait_for(
        &dir,
        "the observation to complete",
        Duration::from_secs(120),
        |s| !s.contains(&Status::Running),
    );
    assert_eq!(s[0], Status::Complete, "{s:?}");
    assert!(terminate(&mut daemon).success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Takes the write lock of the database at `db` as another program would, and holds it until
/// `release` turns true.
fn hold_write_lock(db: &Path, release: std::sync::mpsc::Receiver<()>) {
    use sqlx::Connection;
    runtime().block_on(async {
        let mut conn = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display()))
            .await
            .unwrap();
        sqlx::query("BEGIN IMMEDIATE")
            .execute(&mut conn)
            .await
            .unwrap();
        let _ = release.recv();
        sqlx::query("COMMIT").execute(&mut conn).await.unwrap();
        conn.close().await.unwrap();
    });
}

#[test]
fn a_database_locked_by_another_program_does_not_stop_the_daemon() {
    let dir = station("locked", "2026-12-12T00:55:00Z");
    let db = dir.join("difluxd-sim.sqlite");
    let mut daemon = start_daemon(&dir);
    let complete = |s: &[Status]| s.iter().filter(|x| **x == Status::Complete).count();
    let before = complete(&wait_for(
        &dir,
        "a complete observation",
        Duration::from_secs(240),
        |s| complete(s) >= 1,
    ));
    // Longer than the busy timeout (10 s) and a heartbeat (15 s): the daemon's state, an
    // observation's start or its end is refused meanwhile.
    let (release, released) = std::sync::mpsc::channel();
    let holder = std::thread::spawn({
        let db = db.clone();
        move || hold_write_lock(&db, released)
    });
    std::thread::sleep(Duration::from_secs(35));
    let log = || std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();
    assert!(
        daemon.try_wait().unwrap().is_none(),
        "the daemon stopped: {}",
        log()
    );
    release.send(()).unwrap();
    holder.join().unwrap();
    // Nothing lost: it goes on observing, and what waited is stored.
    wait_for(
        &dir,
        "the next complete observation",
        Duration::from_secs(240),
        |s| complete(s) > before && !s.contains(&Status::Running),
    );
    let status = terminate(&mut daemon);
    assert!(status.success(), "exit {status:?}: {}", log());
    assert!(log().contains("the database refused"), "{}", log());
    assert!(
        std::fs::read_dir(dir.join("difluxd-sim.sqlite.journal"))
            .map(|d| d.count() == 0)
            .unwrap_or(true),
        "the journal is empty at the end"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Waits until the daemon's log holds `text`.
fn wait_for_log(dir: &Path, text: &str) -> String {
    let t0 = std::time::Instant::now();
    loop {
        let log = std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();
        if log.contains(text) {
            return log;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no {text:?} in the log:\n{log}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn sighup_rereads_the_configuration_and_keeps_the_old_one_when_the_new_has_problems() {
    let dir = station("reload", "2026-12-12T00:55:00Z");
    let db = dir.join("difluxd-sim.sqlite");
    let config = dir.join("station.toml");
    let mut daemon = start_daemon(&dir);
    let done = |n: usize| {
        move |o: &[diflux_store::ObservationSummary]| {
            o.iter().filter(|x| x.status == Status::Complete).count() >= n
        }
    };
    let log = dir.join("daemon.log");
    wait_for_observations(
        &db,
        "a first observation",
        Duration::from_secs(120),
        &log,
        done(1),
    );

    // A file with a problem is refused; the daemon goes on with the configuration it has.
    let good = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &config,
        good.replace("sets_per_observation = 1", "sets_per_observation = \"one\""),
    )
    .unwrap();
    send_signal(&daemon, SIGHUP);
    let text = wait_for_log(&dir, "the daemon goes on with the configuration it has");
    assert!(text.contains("sets_per_observation"), "{text}");
    assert!(
        daemon.try_wait().unwrap().is_none(),
        "SIGHUP ended the daemon"
    );
    wait_for_observations(
        &db,
        "an observation after the refused file",
        Duration::from_secs(120),
        &log,
        done(2),
    );

    // A good file takes effect from the next observation: minutes 10, 30, 50 instead of
    // 00, 20, 40.
    std::fs::write(
        &config,
        good.replace("times = [\"*/20 * * * *\"]", "times = [\"10/20 * * * *\"]"),
    )
    .unwrap();
    send_signal(&daemon, SIGHUP);
    wait_for_log(&dir, "read again: in effect from the next observation");
    let o = wait_for_observations(
        &db,
        "an observation on the new schedule",
        Duration::from_secs(120),
        &log,
        done(3),
    );
    let minutes: Vec<i8> = o
        .iter()
        .filter_map(|x| x.scheduled_at)
        .map(|t| jiff::tz::TimeZone::UTC.to_datetime(t).minute())
        .collect();
    assert_eq!(minutes[..2], [0, 20], "{minutes:?}");
    assert!(minutes.last().is_some_and(|m| m % 20 == 10), "{minutes:?}");

    // SIGINT stops it as SIGTERM does.
    send_signal(&daemon, SIGINT);
    let status = exit_within(&mut daemon, Duration::from_secs(60), "daemon after SIGINT");
    assert!(status.success(), "exit {status:?}");
    assert!(!statuses(&db).contains(&Status::Running));
    let _ = std::fs::remove_dir_all(&dir);
}
