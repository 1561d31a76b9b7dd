//! The storage as an operator meets it: the read-only commands on a stopped daemon's
//! database in the documented set-up (group `difluxd`, directory 0750, database 0640) and on
//! a read-only copy, and `status` naming the process that holds the instrument and the
//! writes waiting in the journal.

use crate::helpers::{difluxd, root, runtime, s, scratch, success};
use diflux_reports::synthetic::{self, YearSpec};
use diflux_store::{Entry, InstrumentLock, Journal, Role, Store};
use std::os::unix::fs::{PermissionsExt, chown};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const NOBODY: u32 = 65534;

/// A month of simulated nights in `dir/NAME`, closed as a stopped daemon leaves it (no
/// `-wal`, no `-shm`).
fn stopped_database(dir: &Path, name: &str) -> PathBuf {
    let db = dir.join(name);
    runtime().block_on(async {
        let store = Store::open(&db).await.unwrap();
        synthetic::write_year(&store, &YearSpec::default(), 0..30)
            .await
            .unwrap();
        store.close().await;
    });
    assert!(!dir.join(format!("{name}-shm")).exists());
    db
}

fn is_root() -> bool {
    // The owner of a file this process just made is this process's user.
    let probe = scratch("storage", "whoami").join("probe");
    std::fs::write(&probe, b"").unwrap();
    std::os::unix::fs::MetadataExt::uid(&std::fs::metadata(&probe).unwrap()) == 0
}

/// The documented operator set-up for a reader who is not the daemon's user: the directory
/// 0750 and the database 0640 of the reader's group (as root the reader is `nobody`, in the
/// files' group; otherwise this user, with the owner's write bits taken away too).
fn operator_setup(dir: &Path, db: &Path) {
    let root = is_root();
    if root {
        chown(dir, Some(0), Some(NOBODY)).unwrap();
        chown(db, Some(0), Some(NOBODY)).unwrap();
    }
    let (dir_mode, db_mode) = if root { (0o750, 0o640) } else { (0o550, 0o440) };
    std::fs::set_permissions(db, std::fs::Permissions::from_mode(db_mode)).unwrap();
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(dir_mode)).unwrap();
}

/// Runs `difluxd` with `args` as the operator of [`operator_setup`].
fn as_operator(args: &[&str]) -> Output {
    let mut cmd = if is_root() {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
            .arg(env!("CARGO_BIN_EXE_difluxd"));
        c
    } else {
        Command::new(env!("CARGO_BIN_EXE_difluxd"))
    };
    cmd.args(args).current_dir(root()).output().unwrap()
}

/// A scratch directory the operator may enter and write outputs to: under the system's
/// temporary directory, since the build directory may sit in a directory only its owner can
/// enter (a CI copy under a private temporary directory).
fn open_scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("difluxd-operator-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
    dir
}

/// Checks that every read-only command works on `db` as the operator.
fn read_only_commands_work(db: &Path, out_dir: &Path) {
    // A copy the operator can read wherever the checkout is (a private build directory
    // included).
    let config = out_dir.join("simulated.toml");
    std::fs::copy(root().join("config/simulated.toml"), &config).unwrap();
    std::fs::set_permissions(&config, std::fs::Permissions::from_mode(0o644)).unwrap();
    let status = success(&as_operator(&[
        "status",
        "--config",
        s(&config),
        "--db",
        s(db),
    ]));
    assert!(status.contains("last       observation "), "{status}");
    assert!(status.contains("instrument free"), "{status}");
    let csv = success(&as_operator(&[
        "export",
        "--db",
        s(db),
        "--format",
        "csv",
        "--from",
        "2026-01-01",
        "--to",
        "2026-01-30",
    ]));
    assert_eq!(
        csv.lines().count(),
        1 + 30 * 2,
        "a header and two sets a night"
    );
    let report = success(&as_operator(&[
        "report",
        "--db",
        s(db),
        "--night",
        "2026-01-05",
    ]));
    assert!(report.contains("2026-01-05"), "{report}");
    let svg = out_dir.join("baselines.svg");
    success(&as_operator(&["plot", "--db", s(db), "--out", s(&svg)]));
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
}

#[test]
fn the_operator_reads_a_stopped_daemons_database() {
    let top = open_scratch("operator");
    let dir = top.join("var-lib-difluxd");
    std::fs::create_dir(&dir).unwrap();
    let db = stopped_database(&dir, "difluxd.sqlite");
    operator_setup(&dir, &db);
    read_only_commands_work(&db, &top);
    assert!(
        !dir.join("difluxd.sqlite-shm").exists(),
        "reading left no file"
    );
}

#[test]
fn the_operator_reads_a_read_only_copy() {
    let top = open_scratch("copy");
    let live = stopped_database(&top, "live.sqlite");
    let dir = top.join("backup");
    std::fs::create_dir(&dir).unwrap();
    let copy = dir.join("copy.sqlite");
    std::fs::copy(&live, &copy).unwrap();
    operator_setup(&dir, &copy);
    read_only_commands_work(&copy, &top);
}

#[test]
fn status_names_the_instrument_holder_and_the_waiting_writes() {
    let dir = scratch("storage", "status");
    let db = stopped_database(&dir, "station.sqlite");
    let journal = Journal::beside(&db);
    let attempt = diflux_store::Attempt {
        scheduled_at: None,
        at: "2026-02-01T01:00:00Z".parse().unwrap(),
        outcome: diflux_store::Outcome::Skipped,
        stage: "schedule".into(),
        reason: "field disturbed".into(),
        observation_id: None,
    };
    journal
        .keep(
            &Entry::Attempt { attempt },
            "database error while recording an attempt: database or disk is full",
        )
        .unwrap();
    let lock = InstrumentLock::acquire(&db, Role::Observing).unwrap();
    let config = root().join("config/simulated.toml");
    let out = success(&difluxd(
        &["status", "--config", s(&config), "--db", s(&db)],
        None,
    ));
    assert!(
        out.contains(&format!(
            "instrument held by process {} (`",
            std::process::id()
        )) && out.contains("observing since"),
        "{out}"
    );
    assert!(
        out.contains("journal    1 write(s) waiting in")
            && out.contains("an attempt at 2026-02-01T01:00:00Z (skipped at schedule)")
            && out.contains("database or disk is full"),
        "{out}"
    );
    drop(lock);
    let out = success(&difluxd(
        &["status", "--config", s(&config), "--db", s(&db)],
        None,
    ));
    assert!(out.contains("instrument free"), "{out}");
}
