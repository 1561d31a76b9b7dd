//! `logging.format`: with the journal asked for and no journal socket on the machine (as on
//! these build machines, which run no systemd), the daemon logs text to stderr and says so.

use crate::helpers::root;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const JOURNAL_SOCKET: &str = "/run/systemd/journal/socket";

/// A configuration of the simulated station with `format`, and no `[devices]`: `difluxd run`
/// sets up its logging, then stops at once because it has no instrument to observe.
fn station(name: &str, format: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("difluxd-logging-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("config/simulated.toml")).unwrap();
    let mut t: toml::Table = text.parse().unwrap();
    t.remove("devices");
    t.remove("sim");
    t["logging"]
        .as_table_mut()
        .unwrap()
        .insert("format".into(), format.into());
    std::fs::write(dir.join("station.toml"), toml::to_string(&t).unwrap()).unwrap();
    dir
}

/// Runs the daemon in `dir` with stderr to a file; `journal_stream` makes `JOURNAL_STREAM`
/// name that file (as systemd does for a unit logging to the journal). Returns stderr.
fn run(dir: &Path, journal_stream: bool) -> String {
    let log = dir.join("stderr.log");
    let file = std::fs::File::create(&log).unwrap();
    let meta = file.metadata().unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_difluxd"));
    cmd.args(["run", "--config", "station.toml"])
        .current_dir(dir)
        .env_remove("RUST_LOG")
        .env_remove("JOURNAL_STREAM")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file);
    if journal_stream {
        cmd.env("JOURNAL_STREAM", format!("{}:{}", meta.dev(), meta.ino()));
    }
    let status = cmd.status().expect("difluxd starts");
    let stderr = std::fs::read_to_string(&log).unwrap();
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains("the configuration has no [devices] section"),
        "{stderr}"
    );
    stderr
}

fn fell_back(stderr: &str, format: &str) -> bool {
    stderr.lines().any(|l| {
        l.contains("WARN")
            && l.contains(&format!(
                "logging.format = \"{format}\": the systemd journal cannot be reached"
            ))
            && l.contains("logging to stderr as text instead")
    })
}

#[test]
fn without_a_journal_the_records_go_to_stderr_as_text_with_a_warning() {
    if Path::new(JOURNAL_SOCKET).exists() {
        eprintln!("{JOURNAL_SOCKET} exists: the records go to the journal, nothing to check here");
        return;
    }
    let dir = station("journald", "journald");
    let stderr = run(&dir, false);
    assert!(fell_back(&stderr, "journald"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
    // "auto" under systemd (stderr is the journal stream) wants the journal too.
    let dir = station("auto", "auto");
    let stderr = run(&dir, true);
    assert!(fell_back(&stderr, "auto"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn text_and_auto_on_a_terminal_or_file_log_text_without_a_warning() {
    for format in ["text", "auto"] {
        let dir = station(&format!("{format}-plain"), format);
        let stderr = run(&dir, false);
        assert!(!stderr.contains("journal"), "{format}: {stderr}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
