//! The daemon against the built-in simulator: several scheduled runs stored, SIGTERM ends it
//! cleanly, SIGKILL mid-observation leaves an aborted record and the next run goes normally.

use crate::helpers::root;
use diflux_store::{Status, Store};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A station directory with the simulated configuration, a dense schedule (every 20 min)
/// and the simulator's clock starting at `start`.
pub(crate) fn station(name: &str, start: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("difluxd-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    write_config(&dir, start);
    dir
}

fn write_config(dir: &Path, start: &str) {
    let text = std::fs::read_to_string(root().join("config/simulated.toml")).unwrap();
    let text = text
        .replace(
            "times = [\"01:00\", \"03:00\"]",
            "times = [\"*/20 * * * *\"]",
        )
        .replace("retry_interval_min = 10", "retry_interval_min = 5")
        .replace("retry_window_min = 60", "retry_window_min = 15")
        .replace("missed_window_min = 120", "missed_window_min = 10")
        .replace("action = \"postpone\"", "action = \"off\"")
        .replace("sets_per_observation = 2", "sets_per_observation = 1")
        .replace(
            "[sim]\n",
            &format!("[sim]\nseed = 7\n[sim.clock]\nstart = \"{start}\"\n"),
        );
    std::fs::write(dir.join("station.toml"), text).unwrap();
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

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// Statuses of all observations, oldest first.
pub(crate) fn statuses(db: &Path) -> Vec<Status> {
    if !db.exists() {
        return Vec::new();
    }
    runtime().block_on(async {
        let Ok(store) = Store::open_read_only(db).await else {
            return Vec::new();
        };
        let from = jiff::Timestamp::from_second(0).unwrap();
        let to = jiff::Timestamp::from_second(4_000_000_000).unwrap();
        let obs = store
            .observations_between(from, to)
            .await
            .unwrap_or_default();
        obs.iter().map(|o| o.status).collect()
    })
}

pub(crate) fn wait_for(
    dir: &Path,
    what: &str,
    limit: Duration,
    done: impl Fn(&[Status]) -> bool,
) -> Vec<Status> {
    let db = dir.join("difluxd-sim.sqlite");
    let t0 = Instant::now();
    loop {
        let s = statuses(&db);
        if done(&s) {
            return s;
        }
        if t0.elapsed() > limit {
            let log = std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();
            panic!("timed out waiting for {what}: {s:?}\n{log}");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

pub(crate) fn terminate(child: &mut Child) -> std::process::ExitStatus {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc_kill(child.id() as i32, 15) };
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "daemon did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

unsafe extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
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
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("difluxd-sim/truth.json")).unwrap())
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
