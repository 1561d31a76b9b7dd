//! A simulated run on a station's configuration keeps apart from the station: it never writes
//! into the station's data directories or its database, stores only into a simulation's own
//! database with its simulator's files beside it, and the real instrument's runs refuse a
//! simulation's database.

use crate::helpers::{
    SIGTERM, difluxd, exit_within, failure, observations, root, runtime, s, send_signal, success,
};
use diflux_reports::synthetic::{self, YearSpec};
use diflux_store::{Holdings, Store};
use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// Every file under `dir` with a digest of its content: what a run must leave as it found.
/// SQLite's `-wal` and `-shm` files are left out: a reader (as `difluxd status` is) may
/// make them, empty; the database's content is compared through the file itself.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, String> {
    let mut files = BTreeMap::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let meta = std::fs::symlink_metadata(&path).unwrap();
            if meta.is_dir() {
                pending.push(path);
            } else if meta.file_type().is_symlink() {
                let target = std::fs::read_link(&path).unwrap();
                files.insert(path, format!("link to {}", target.display()));
            } else if !(name.ends_with("-wal") || name.ends_with("-shm")) {
                let content = std::fs::read(&path).unwrap();
                files.insert(path, diflux_store::content_key(&content));
            }
        }
    }
    files
}

/// A station with its data directory `data` (the variometer's files in `data/variometer`, a
/// day file of the station in it) and its database `data/station.sqlite` holding a week of
/// real observations; the configuration's `[sim]` names its variometer files after the
/// station, as a station's simulation does. Returns the configuration file.
fn station(name: &str) -> (PathBuf, PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("difluxd-apart-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let data = dir.join("data");
    let variometer = data.join("variometer");
    std::fs::create_dir_all(&variometer).unwrap();
    let today = jiff::Timestamp::now().strftime("%Y%m%d").to_string();
    for file in [format!("wic{today}psec.sec"), format!("sim{today}psec.sec")] {
        std::fs::write(variometer.join(file), "the station's own record\n").unwrap();
    }
    let db = data.join("station.sqlite");
    runtime().block_on(async {
        let store = Store::open(&db).await.unwrap();
        synthetic::write_year(&store, &YearSpec::default(), 0..7)
            .await
            .unwrap();
        store.close().await;
    });
    let text = std::fs::read_to_string(root().join("config/simulated.toml")).unwrap();
    let text = text
        .replace(
            "directory = \"difluxd-sim/variometer\"",
            &format!("directory = \"{}\"", variometer.display()),
        )
        .replace(
            "path = \"difluxd-sim.sqlite\"",
            &format!("path = \"{}\"", db.display()),
        )
        .replace("sets_per_observation = 2", "sets_per_observation = 1")
        .replace("iaga_code = \"SIM\"", "iaga_code = \"WIC\"")
        .replace(
            "[sim]\n",
            "[sim]\nseed = 3\n[sim.variometer]\niaga_code = \"WIC\"\n",
        );
    let config = dir.join("station.toml");
    std::fs::write(&config, text).unwrap();
    (dir, data, config)
}

#[test]
fn a_simulated_run_refuses_the_stations_database_and_writes_nothing_of_the_station() {
    let (dir, data, config) = station("refused");
    let db = data.join("station.sqlite");
    let before = snapshot(&data);
    let stored = observations(&db).len();
    assert_eq!(stored, 7);
    for args in [
        vec![
            "observe",
            "--simulate",
            "--speed",
            "100",
            "--config",
            s(&config),
        ],
        vec![
            "run",
            "--simulate",
            "--speed",
            "100",
            "--config",
            s(&config),
        ],
    ] {
        let err = failure(&difluxd(&args, None));
        assert!(
            err.contains("is a station's") && err.contains("--db"),
            "{args:?}: {err}"
        );
        assert_eq!(
            snapshot(&data),
            before,
            "{args:?} changed the station's data"
        );
    }
    assert_eq!(observations(&db).len(), stored);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_simulation_stores_into_its_own_database_and_the_instrument_refuses_it() {
    let (dir, data, config) = station("own");
    let before = snapshot(&data);
    let sim_db = dir.join("simulation.sqlite");
    let observe_simulated = || {
        difluxd(
            &[
                "observe",
                "--simulate",
                "--speed",
                "100",
                "--config",
                s(&config),
                "--db",
                s(&sim_db),
            ],
            None,
        )
    };
    let out = success(&observe_simulated());
    assert!(out.contains("stored"), "{out}");
    assert_eq!(snapshot(&data), before, "the station's data changed");
    // The simulator's files are beside the simulation's database, in a private directory.
    let sim_dir = dir.join("simulation.sqlite.sim");
    assert!(sim_dir.join("truth.json").is_file());
    assert!(sim_dir.join("variometer").is_dir());
    let mode = std::os::unix::fs::PermissionsExt::mode(
        &std::fs::metadata(&sim_dir).unwrap().permissions(),
    );
    assert_eq!(mode & 0o777, 0o700);
    let holds = runtime().block_on(async {
        let store = Store::open_read_only(&sim_db).await.unwrap();
        store.holdings().await.unwrap()
    });
    assert!(matches!(holds, Holdings::Simulation { .. }), "{holds:?}");
    assert_eq!(observations(&sim_db).len(), 1);

    // A second simulated run reuses the simulation's database and directory.
    success(&observe_simulated());
    assert_eq!(observations(&sim_db).len(), 2);

    // The real instrument's runs never store into a simulation's database.
    for command in ["observe", "run"] {
        let err = failure(&difluxd(
            &[command, "--config", s(&config), "--db", s(&sim_db)],
            None,
        ));
        assert!(err.contains("is a simulation's"), "{command}: {err}");
    }
    assert_eq!(observations(&sim_db).len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `config/simulated.toml` with the simulator's Modbus TCP on any free port, written in
/// `dir`: standalone simulators of tests that run at once must not share the default port.
fn simulated_on_any_port(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/simulated.toml")).unwrap();
    assert!(
        !text.contains("endpoints"),
        "the [sim] endpoints are set here"
    );
    let file = dir.join("simulated-any-port.toml");
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        &file,
        text.replacen("\n[sim]\n", "\n[sim]\nendpoints = { tcp_port = 0 }\n", 1),
    )
    .unwrap();
    file
}

#[test]
fn the_standalone_simulator_works_in_a_private_directory_it_removes() {
    let base = std::env::temp_dir().join(format!("difluxd-sim-private-{}", std::process::id()));
    let config = simulated_on_any_port(&base);
    let mut sim = Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(["sim", "--config", s(&config)])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let table = std::io::BufReader::new(sim.stdout.take().unwrap());
    // The device table names the truth file, in the simulator's directory.
    let dir = table
        .lines()
        .map(Result::unwrap)
        .find_map(|line| {
            let rest = line.strip_prefix("truth")?;
            let file = PathBuf::from(rest.split_whitespace().next()?);
            Some(file.parent()?.to_path_buf())
        })
        .expect("the device table names the truth file");
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("diflux-sim-") && name.len() > "diflux-sim-".len(),
        "{name}"
    );
    assert_eq!(dir.parent(), Some(std::env::temp_dir().as_path()));
    let meta = std::fs::symlink_metadata(&dir).unwrap();
    assert!(meta.is_dir());
    assert_eq!(
        std::os::unix::fs::PermissionsExt::mode(&meta.permissions()) & 0o777,
        0o700
    );
    send_signal(&sim, SIGTERM);
    assert!(exit_within(&mut sim, Duration::from_secs(30), "sim after SIGTERM").success());
    assert!(!dir.exists(), "{} left behind", dir.display());
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn the_standalone_simulator_refuses_a_linked_or_foreign_directory() {
    let base = std::env::temp_dir().join(format!("difluxd-sim-dir-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let station = base.join("station");
    std::fs::create_dir_all(&station).unwrap();
    std::fs::write(station.join("rs485"), "a station's file").unwrap();
    let link = base.join("link");
    std::os::unix::fs::symlink(&station, &link).unwrap();
    let err = failure(&difluxd(&["sim", "--dir", s(&link)], None));
    assert!(err.contains("symbolic link"), "{err}");
    let err = failure(&difluxd(&["sim", "--dir", s(&station)], None));
    assert!(err.contains("did not make"), "{err}");
    assert_eq!(
        std::fs::read_to_string(station.join("rs485")).unwrap(),
        "a station's file"
    );
    assert_eq!(std::fs::read_dir(&station).unwrap().count(), 1);
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn the_standalone_simulator_goes_on_when_nobody_reads_its_table() {
    let base = std::env::temp_dir().join(format!("difluxd-sim-unread-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let dir = base.join("sim");
    let config = simulated_on_any_port(&base);
    let mut sim = Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(["sim", "--config", s(&config), "--dir", s(&dir)])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The reader goes before the simulator has printed anything.
    drop(sim.stdout.take());
    let truth = dir.join("truth.json");
    for _ in 0..600 {
        if truth.exists() || sim.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(sim.try_wait().unwrap().is_none(), "the simulator stopped");
    send_signal(&sim, SIGTERM);
    assert!(exit_within(&mut sim, Duration::from_secs(30), "sim after SIGTERM").success());
    let _ = std::fs::remove_dir_all(&base);
}
