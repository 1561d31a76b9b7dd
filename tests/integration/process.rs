//! The commands as processes meet them: standard output closed by its reader (`| head`), and
//! SIGTERM, SIGINT and SIGHUP in the middle of an observation. Nothing of that may panic or
//! leave the instrument unparked and the observation `running`.

use crate::helpers::{
    SIGHUP, SIGINT, SIGTERM, exit_within, observations, root, s, scratch, send_signal,
    wait_for_observations,
};
use diflux_store::Status;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// `difluxd ARGS` in `dir` with standard output and error piped, standard input empty.
fn spawn_piped(dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("difluxd starts")
}

fn statuses(db: &Path) -> Vec<Status> {
    observations(db).iter().map(|o| o.status).collect()
}

#[test]
fn observe_into_a_pipe_closed_after_three_lines_still_parks_and_stores() {
    let dir = scratch("process", "observe-head");
    let db = dir.join("observe.sqlite");
    let mut child = spawn_piped(
        &dir,
        &["observe", "--simulate", "--speed", "20", "--db", s(&db)],
    );
    // As `| head -3` does: read three lines, then close the pipe. Standard error goes too,
    // as with `2>&1 | head -3`.
    let mut out = BufReader::new(child.stdout.take().unwrap());
    for _ in 0..3 {
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        assert!(!line.is_empty(), "observe ended before three lines");
    }
    drop(out);
    drop(child.stderr.take());
    let status = exit_within(&mut child, Duration::from_secs(180), "observe");
    // Standard error is gone too: the stored observation says why, should it have failed.
    let stored = observations(&db);
    assert_eq!(status.code(), Some(0), "{status:?}: {stored:?}");
    assert_eq!(statuses(&db), [Status::Complete], "{stored:?}");
}

#[test]
fn output_commands_into_a_closed_pipe_exit_quietly() {
    let dir = scratch("process", "closed-stdout");
    let data = root().join("tests/data/magpy");
    let db = dir.join("manual.sqlite");
    let file = data.join("difiles/example6a.txt");
    let vario = data.join("variometer");
    let cases: [(&str, Vec<&str>); 3] = [
        ("paper", vec!["paper", "--grid", "3", "--sets", "5"]),
        (
            "import-magpy",
            vec![
                "import-magpy",
                s(&file),
                "--db",
                s(&db),
                "--variometer-dir",
                s(&vario),
                "--iaga",
                "WIC",
            ],
        ),
        (
            "export",
            vec![
                "export",
                "--db",
                s(&db),
                "--format",
                "csv",
                "--from",
                "2018-01-01",
                "--to",
                "2018-12-31",
            ],
        ),
    ];
    for (name, args) in cases {
        let mut child = spawn_piped(&dir, &args);
        // The reader is gone before the first line is written.
        drop(child.stdout.take());
        let status = exit_within(&mut child, Duration::from_secs(120), name);
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        assert_eq!(status.code(), Some(0), "{name}: {status:?}\n{stderr}");
    }
    // The import was stored although its report could not be printed.
    assert_eq!(statuses(&db), [Status::Complete]);
}

/// Starts `observe` on the simulator, sends `signal` once it is measuring, and checks that it
/// parked, recorded the observation as aborted and failed saying so.
fn observe_stopped_by(signal: i32, name: &str) {
    let dir = scratch("process", &format!("observe-{name}"));
    let db = dir.join("observe.sqlite");
    let log = dir.join("observe.log");
    let mut child = Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(["observe", "--simulate", "--speed", "20", "--db", s(&db)])
        .current_dir(&dir)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join("observe.out")).unwrap())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("difluxd starts");
    wait_for_observations(
        &db,
        "the observation to start",
        Duration::from_secs(120),
        &log,
        |o| o.iter().any(|x| x.status == Status::Running),
    );
    std::thread::sleep(Duration::from_millis(1500));
    send_signal(&child, signal);
    let status = exit_within(&mut child, Duration::from_secs(120), name);
    let stderr = std::fs::read_to_string(&log).unwrap();
    let stdout = std::fs::read_to_string(dir.join("observe.out")).unwrap();
    // Ended by the command, not by the signal (which would leave no exit code).
    assert_eq!(status.code(), Some(1), "{status:?}\n{stderr}");
    assert!(
        stderr.contains(&format!("{name}: stopping safely")),
        "{stderr}"
    );
    assert!(stderr.contains("observation aborted"), "{stderr}");
    assert!(stdout.contains("parking"), "{stdout}");
    let o = observations(&db);
    assert_eq!(o.len(), 1, "{o:?}");
    assert_eq!(o[0].status, Status::Aborted, "{o:?}");
    assert!(o[0].ended_at.is_some(), "{o:?}");
}

#[test]
fn observe_parks_and_records_on_sigterm() {
    observe_stopped_by(SIGTERM, "SIGTERM");
}

#[test]
fn observe_parks_and_records_on_sigint() {
    observe_stopped_by(SIGINT, "SIGINT");
}

#[test]
fn observe_parks_and_records_on_sighup() {
    observe_stopped_by(SIGHUP, "SIGHUP");
}
