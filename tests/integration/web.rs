//! The metrics and the status page of a daemon running on the built-in simulator: the
//! metrics read by the Prometheus reference client's parser (PyPI `prometheus-client`, in the
//! virtual environment `scripts/test.sh` makes for the Python peers) agree with the database;
//! the page, loaded in headless Chromium, shows the station, its last sets and their flags,
//! and the baseline plot; a port in use leaves the observations going.
//!
//! Without the Python environment these tests fail as the MagPy tests do
//! (`DIFLUX_SKIP_MAGPY=1` skips them); without `chromium` they fail saying to run
//! `scripts/test.sh`, which installs it (`DIFLUX_SKIP_BROWSER=1` skips the browser check).

use crate::daemon::{start_daemon, station, statuses, terminate, wait_for};
use crate::helpers::{root, runtime};
use crate::magpy_peer::magpy_python;
use diflux_reports::{DateRange, SetRow, load_sets};
use diflux_store::{Baselines, DaemonState, ObservationSummary, Status, Store};
use serde_json::Value as Json;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A station that observes once at 01:00 local time (00:00 UTC in Vienna's winter; the
/// simulated clock starts a minute before, two sets) and then not for a simulated day,
/// serving on `listen`.
fn quiet_station(name: &str, listen: &str) -> PathBuf {
    let dir = station(name, "2026-12-11T23:59:00Z");
    let file = dir.join("station.toml");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("times = [\"*/20 * * * *\"]", "times = [\"01:00\"]")
        .replace("sets_per_observation = 1", "sets_per_observation = 2");
    let text = format!("{text}\n[http]\nlisten = \"{listen}\"\n");
    std::fs::write(&file, text).unwrap();
    dir
}

/// The address the daemon logged for its status page.
fn served_address(dir: &Path) -> String {
    let t0 = Instant::now();
    loop {
        let log = std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();
        if let Some(at) = log.find("status page at http://") {
            let rest = &log[at + "status page at http://".len()..];
            return rest[..rest.find('/').unwrap()].to_string();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no status page address in the log:\n{log}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One HTTP/1.1 request; the status code and the body.
fn http(address: &str, method: &str, path: &str) -> (u16, String) {
    let mut stream = TcpStream::connect(address).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut answer = String::new();
    stream.read_to_string(&mut answer).unwrap();
    let (head, body) = answer.split_once("\r\n\r\n").unwrap();
    let code = head.split(' ').nth(1).unwrap().parse().unwrap();
    (code, body.to_string())
}

/// What the database holds for the metrics: the daemon's state, the last observation, and
/// the good sets of every stored observation (oldest first).
fn stored(db: &Path) -> (DaemonState, ObservationSummary, Vec<SetRow>) {
    runtime().block_on(async {
        let store = Store::open_read_only(db).await.unwrap();
        let range = DateRange::parse("2026-01-01", "2027-12-31").unwrap();
        let (rows, _) = load_sets(&store, &range).await.unwrap();
        (
            store.daemon_state().await.unwrap().unwrap(),
            store.last_observation().await.unwrap().unwrap(),
            rows.into_iter().filter(SetRow::is_good).collect(),
        )
    })
}

/// The families the parser read, by name.
fn parse_metrics(python: &Path, text: &str) -> Vec<Json> {
    let mut child = Command::new(python)
        .arg(root().join("tests/prometheus/parse_metrics.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("No module named 'prometheus_client'"),
        "PyPI prometheus-client is not in {}: run scripts/test.sh, which installs it",
        python.display()
    );
    assert!(
        out.status.success(),
        "the Prometheus parser refused the metrics: {stderr}\n{text}"
    );
    serde_json::from_slice::<Json>(&out.stdout)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

/// The value of the one sample `sample` of family `family` whose labels include `labels`.
fn value(families: &[Json], family: &str, sample: &str, labels: &[(&str, &str)]) -> f64 {
    let f = families
        .iter()
        .find(|f| f["name"] == family)
        .unwrap_or_else(|| panic!("no family {family}"));
    let matching: Vec<&Json> = f["samples"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| {
            s["name"] == sample
                && s["labels"]["station"] == "SIM"
                && labels.iter().all(|(k, v)| s["labels"][*k] == *v)
        })
        .collect();
    assert_eq!(matching.len(), 1, "{family} {labels:?}: {matching:?}");
    matching[0]["value"].as_f64().unwrap()
}

fn kind<'a>(families: &'a [Json], family: &str) -> &'a str {
    families
        .iter()
        .find(|f| f["name"] == family)
        .and_then(|f| f["type"].as_str())
        .unwrap_or_else(|| panic!("no family {family}"))
}

fn close(got: f64, expected: f64, what: &str) {
    assert!(
        (got - expected).abs() <= 1e-9 * expected.abs().max(1.0),
        "{what}: {got} in the metrics, {expected} in the database"
    );
}

fn unix(t: jiff::Timestamp) -> f64 {
    t.as_nanosecond() as f64 / 1e9
}

fn checks_metrics(python: &Path, address: &str, db: &Path) {
    let (code, text) = http(address, "GET", "/metrics");
    assert_eq!(code, 200, "{text}");
    let families = parse_metrics(python, &text);
    let (daemon, last, good) = stored(db);
    for f in &families {
        assert!(f["name"].as_str().unwrap().starts_with("diflux_"), "{f}");
        assert!(!f["documentation"].as_str().unwrap().is_empty(), "{f}");
    }
    assert_eq!(kind(&families, "diflux_device_errors"), "counter");
    assert_eq!(kind(&families, "diflux_device_reconnects"), "counter");
    assert_eq!(kind(&families, "diflux_baseline_nanotesla"), "gauge");
    assert!(
        !families
            .iter()
            .any(|f| f["name"] == "diflux_sync_backlog_observations"),
        "no [central] section, no sync backlog"
    );

    let state = daemon.state.as_str();
    assert_eq!(
        value(
            &families,
            "diflux_daemon_state",
            "diflux_daemon_state",
            &[("state", state)]
        ),
        1.0
    );
    let next = daemon.next_run_at.expect("idle with a next run");
    let g = |name: &str| value(&families, name, name, &[]);
    close(
        g("diflux_next_observation_timestamp_seconds"),
        unix(next),
        "next run",
    );
    assert_eq!(last.status, Status::Complete);
    assert_eq!(
        value(
            &families,
            "diflux_last_observation_status",
            "diflux_last_observation_status",
            &[("status", "complete")]
        ),
        1.0
    );
    close(
        g("diflux_last_observation_start_timestamp_seconds"),
        unix(last.started_at),
        "start",
    );
    close(
        g("diflux_last_observation_end_timestamp_seconds"),
        unix(last.ended_at.unwrap()),
        "end",
    );
    close(
        g("diflux_last_observation_duration_seconds"),
        last.instrument_time_s.unwrap(),
        "duration",
    );

    let [.., before, newest] = good.as_slice() else {
        panic!("two good sets expected: {}", good.len());
    };
    let r = &newest.result;
    close(
        g("diflux_baseline_timestamp_seconds"),
        newest.time(),
        "baseline time",
    );
    let Baselines::Hez { h_nt, d_rad, z_nt } = r.baselines else {
        panic!("the simulated station is HEZ");
    };
    let Baselines::Hez {
        h_nt: h0,
        d_rad: d0,
        z_nt: z0,
    } = before.result.baselines
    else {
        panic!("the simulated station is HEZ");
    };
    let nt = |c: &str| {
        value(
            &families,
            "diflux_baseline_nanotesla",
            "diflux_baseline_nanotesla",
            &[("component", c)],
        )
    };
    let nt_change = |c: &str| {
        value(
            &families,
            "diflux_baseline_change_nanotesla",
            "diflux_baseline_change_nanotesla",
            &[("component", c)],
        )
    };
    close(nt("N0"), h_nt, "N0");
    close(nt("Z0"), z_nt, "Z0");
    close(nt("F0"), r.baseline_f_nt.unwrap(), "F0");
    close(nt_change("N0"), h_nt - h0, "N0 change");
    close(nt_change("Z0"), z_nt - z0, "Z0 change");
    let deg = |family: &str| value(&families, family, family, &[("component", "D0")]);
    close(deg("diflux_baseline_degrees"), d_rad.to_degrees(), "D0");
    assert!(
        (deg("diflux_baseline_change_degrees") - (d_rad - d0).to_degrees()).abs() < 1e-12,
        "D0 change"
    );
    for (name, expected) in [
        ("diflux_fluxgate_offset_nanotesla", r.s0_nt),
        ("diflux_collimation_delta_h_nanotesla", r.delta_h_nt),
        ("diflux_collimation_epsilon_z_nanotesla", r.epsilon_z_nt),
        ("diflux_residual_rms_nanotesla", r.residual_rms_nt),
        ("diflux_fluxgate_scale_ratio", r.fluxgate_scale),
    ] {
        close(g(name), expected.unwrap(), name);
    }

    // Every simulated device is counted, errors and reconnects alike.
    for device in ["motor_azimuth", "encoder_elevation", "fluxgate", "scalar"] {
        for family in ["diflux_device_errors", "diflux_device_reconnects"] {
            let n = value(
                &families,
                family,
                &format!("{family}_total"),
                &[("device", device)],
            );
            assert!(n >= 0.0 && n.fract() == 0.0, "{family} {device}: {n}");
        }
    }
}

/// Headless Chromium, or `None` (after saying so) when the run skips the browser.
fn chromium() -> Option<&'static str> {
    let found = Command::new("chromium")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        return Some("chromium");
    }
    if std::env::var_os("DIFLUX_SKIP_BROWSER").is_some_and(|v| v == "1") {
        eprintln!("browser check skipped (DIFLUX_SKIP_BROWSER=1)");
        return None;
    }
    panic!(
        "chromium not found: run scripts/test.sh, which installs Debian's chromium \
         (DIFLUX_SKIP_BROWSER=1 skips this check)"
    );
}

fn browser(binary: &str, profile: &Path, args: &[&str], url: &str) -> String {
    let out = Command::new(binary)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(url)
        .output()
        .expect("chromium starts");
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn checks_page(address: &str, db: &Path) {
    let (_, _, good) = stored(db);
    let newest = &good.last().unwrap().result;
    let (code, served) = http(address, "GET", "/");
    assert_eq!(code, 200);
    assert!(
        !served.contains("<form") && !served.contains("<script"),
        "{served}"
    );
    assert_eq!(http(address, "POST", "/").0, 405);
    let Some(binary) = chromium() else {
        return;
    };
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("web");
    std::fs::create_dir_all(&out).unwrap();
    let url = format!("http://{address}/");
    let dom = browser(binary, &out.join("profile"), &["--dump-dom"], &url);
    assert!(dom.contains("Simulated Station (SIM)"), "{dom}");
    assert!(dom.contains("<span id=\"state\">idle</span>"), "{dom}");
    assert!(dom.contains("<table id=\"sets\">"), "{dom}");
    // The newest set's values and flags, as the page writes them.
    assert!(
        dom.contains(&format!("{:.4}", newest.d_rad.to_degrees())),
        "{dom}"
    );
    assert!(dom.contains(&format!("{:.2}", newest.f_nt)), "{dom}");
    for flag in &newest.flags {
        assert!(dom.contains(&flag.code), "flag {} not shown", flag.code);
    }
    if newest.flags.is_empty() {
        assert!(dom.contains("<td class=\"text flags\">none</td>"), "{dom}");
    }
    assert!(dom.contains("<table id=\"devices\">"), "{dom}");
    assert!(dom.contains("encoder_azimuth"), "{dom}");
    let plot = &dom[dom.find("<div id=\"plot\">").expect("the plot")..];
    assert!(plot.contains("<svg") && plot.contains("N0"), "{plot}");
    let shot = out.join("status-page.png");
    let _ = std::fs::remove_file(&shot);
    browser(
        binary,
        &out.join("profile"),
        &[
            "--window-size=1280,2000",
            &format!("--screenshot={}", shot.display()),
        ],
        &url,
    );
    let png = std::fs::read(&shot).expect("the screenshot");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{}",
        png.len()
    );
}

#[test]
fn the_metrics_and_the_page_show_what_the_database_holds() {
    let Some(python) = magpy_python() else {
        return;
    };
    let dir = quiet_station("web", "127.0.0.1:0");
    let mut daemon = start_daemon(&dir);
    let address = served_address(&dir);
    let db = dir.join("difluxd-sim.sqlite");
    wait_for(
        &dir,
        "one complete observation",
        Duration::from_secs(240),
        |s| s == [Status::Complete],
    );
    // The state turns idle once the observation is stored; the next run is a simulated day
    // away, so nothing changes while the checks run.
    let t0 = Instant::now();
    while stored(&db).0.state != "idle" {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the daemon stays busy"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    checks_metrics(&python, &address, &db);
    checks_page(&address, &db);
    assert!(terminate(&mut daemon).success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_port_in_use_is_reported_and_the_observations_go_on() {
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let address = taken.local_addr().unwrap().to_string();
    let dir = quiet_station("web-port", &address);
    let mut daemon = start_daemon(&dir);
    wait_for(
        &dir,
        "one complete observation",
        Duration::from_secs(240),
        |s| s.contains(&Status::Complete),
    );
    let log = std::fs::read_to_string(dir.join("daemon.log")).unwrap();
    assert!(
        log.contains(&format!(
            "http.listen = {address}: cannot serve the metrics and status page"
        )),
        "{log}"
    );
    assert!(log.contains("observing without them"), "{log}");
    assert!(terminate(&mut daemon).success());
    assert_eq!(
        statuses(&dir.join("difluxd-sim.sqlite")),
        [Status::Complete]
    );
    drop(taken);
    let _ = std::fs::remove_dir_all(&dir);
}
