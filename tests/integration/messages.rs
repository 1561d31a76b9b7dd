//! Messages a new user meets first: `status` before any observation, an export of a database
//! that holds only manual sets, each said once.

use crate::helpers::{difluxd, failure, root, s, scratch, success};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    scratch("messages", name)
}

#[test]
fn status_without_a_database_says_none_is_stored_yet_and_where_it_would_be() {
    let db = tmp("status").join("station.sqlite");
    let config = root().join("config/simulated.toml");
    let out = success(&difluxd(
        &["status", "--config", s(&config), "--db", s(&db)],
        None,
    ));
    assert!(
        out.contains(&format!("database   none yet at {}", db.display())),
        "{out}"
    );
    assert!(
        out.contains("last       no observation stored yet"),
        "{out}"
    );
    assert!(out.contains("next       "), "{out}");
    assert!(!db.exists(), "status creates no database");
}

#[test]
fn an_export_of_manual_sets_only_says_how_to_include_them_once() {
    let dir = tmp("manual-only");
    let db = dir.join("manual.sqlite");
    let data = root().join("tests/data/magpy");
    success(&difluxd(
        &[
            "import-magpy",
            s(&data.join("difiles/example6a.txt")),
            "--db",
            s(&db),
            "--variometer-dir",
            s(&data.join("variometer")),
            "--iaga",
            "WIC",
        ],
        None,
    ));
    let e = failure(&difluxd(
        &[
            "export",
            "--db",
            s(&db),
            "--format",
            "blv",
            "--from",
            "2018-01-01",
            "--to",
            "2018-12-31",
        ],
        None,
    ));
    assert!(
        e.contains(
            "no usable observation: 1 given, 0 flagged, 1 from instruments not selected for the fit"
        ),
        "{e}"
    );
    assert!(e.contains("sources = [\"automatic\", \"manual\"]"), "{e}");
    assert_eq!(e.matches("no usable observation").count(), 1, "{e}");
    // With the manual instrument named, the same database exports.
    let config = dir.join("adopt.toml");
    std::fs::write(&config, "[adopt]\nsources = [\"automatic\", \"manual\"]\n").unwrap();
    let blv = success(&difluxd(
        &[
            "export",
            "--db",
            s(&db),
            "--format",
            "blv",
            "--from",
            "2018-01-01",
            "--to",
            "2018-12-31",
            "--adopt-config",
            s(&config),
        ],
        None,
    ));
    assert!(blv.starts_with("HDZF "), "{blv}");
    // An orientation given on the command line that contradicts the file's letters.
    let e = failure(&difluxd(
        &[
            "import-magpy",
            s(&data.join("difiles/example6a.txt")),
            "--db",
            s(&dir.join("other.sqlite")),
            "--variometer-dir",
            s(&data.join("variometer")),
            "--iaga",
            "WIC",
            "--orientation",
            "xyz",
        ],
        None,
    ));
    assert!(
        e.contains("columns E H Z F name an HEZ variometer, but the orientation given is XYZ"),
        "{e}"
    );
    assert_eq!(e.matches("name an HEZ").count(), 1, "{e}");
}
