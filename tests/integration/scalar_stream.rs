//! A scalar magnetometer of another make, its stream described in the station's file:
//! `check-config` names a fault of the description by key and line, and a simulated
//! observation takes its F from the simulator streaming that description.

use crate::helpers::{difluxd, failure, observations, root, s, scratch, success};
use std::path::{Path, PathBuf};

/// The field first, an ISO date and time with a `T`, the quality tagged, an XOR checksum,
/// one sample every 2 s (docs/devices.md, "Scalar magnetometer").
const DESCRIBED: &str = r#"[devices.scalar]
serial = { port = "/tmp/diflux-sim/scalar" }
[devices.scalar.profile]
interval_s = 2.0
[devices.scalar.profile.line]
framing = { checksum = "xor_hex", checksum_separator = "*", terminator = "\r\n" }
stream = { reply = '^F=(?P<field>[0-9]+\.[0-9]{3}) (?P<time>\S+) Q=(?P<quality>[0-9]+)$', reply_format = "F={field:.3} {time} Q={quality}" }
[devices.scalar.profile.line.fields]
time = { number = "datetime", format = "%Y-%m-%dT%H:%M:%S.%2f" }
quality = { number = "integer" }
"#;

/// The shipped simulated station with the described magnetometer, its paths in `dir`, and
/// `(from, to)` applied to the description.
fn station_file(dir: &Path, edit: (&str, &str)) -> (PathBuf, String) {
    std::fs::create_dir_all(dir.join("variometer")).unwrap();
    let shipped = std::fs::read_to_string(root().join("config/simulated.toml")).unwrap();
    let builtin = "[devices.scalar]\nserial = { port = \"/tmp/diflux-sim/scalar\" }\n";
    assert!(
        shipped.contains(builtin),
        "simulated.toml has its scalar table"
    );
    assert!(DESCRIBED.contains(edit.0), "{edit:?}");
    let text = shipped
        .replacen(builtin, &DESCRIBED.replacen(edit.0, edit.1, 1), 1)
        .replacen(
            "directory = \"difluxd-sim/variometer\"",
            &format!("directory = {:?}", s(&dir.join("variometer"))),
            1,
        )
        .replacen(
            "path = \"difluxd-sim.sqlite\"",
            &format!("path = {:?}", s(&dir.join("db.sqlite"))),
            1,
        );
    let file = dir.join("difluxd.toml");
    std::fs::write(&file, &text).unwrap();
    (file, text)
}

fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).unwrap()].matches('\n').count() + 1
}

#[test]
fn check_config_accepts_the_description_and_names_a_fault_by_key_and_line() {
    let dir = scratch("scalar-stream", "check");
    let (file, _) = station_file(&dir, ("", ""));
    success(&difluxd(&["check-config", s(&file)], None));
    let (file, text) = station_file(&dir, ("%S.%2f", "%S.%2f%Z"));
    let err = failure(&difluxd(&["check-config", s(&file)], None));
    let problem = err.lines().next().unwrap();
    let key = "devices.scalar.profile.line.fields.time.format";
    assert!(
        problem.starts_with(&format!("{}: {key}: ", file.display()))
            && problem.contains("unknown directive %Z")
            && problem.contains(&format!("(line {}, ", line_of(&text, "time = {"))),
        "{err}"
    );
    let (file, text) = station_file(&dir, ("(?P<field>", "(?P<f>"));
    let err = failure(&difluxd(&["check-config", s(&file)], None));
    assert!(
        err.contains("devices.scalar.profile.line.stream")
            && err.contains("{field} is not a field of the reply pattern")
            && err.contains(&format!("(line {}, ", line_of(&text, "stream = {"))),
        "{err}"
    );
}

#[test]
#[cfg(feature = "simulator")]
fn a_simulated_observation_reads_f_from_the_described_stream() {
    let dir = scratch("scalar-stream", "observe");
    let (file, _) = station_file(&dir, ("", ""));
    let db = dir.join("simulation.sqlite");
    // `scalar.source = "device"`: every reading needs its F from the magnetometer's stream.
    let out = success(&difluxd(
        &[
            "observe",
            "--simulate",
            "--speed",
            "100",
            "--config",
            s(&file),
            "--db",
            s(&db),
        ],
        None,
    ));
    assert!(out.contains("stored"), "{out}");
    let stored = observations(&db);
    assert_eq!(stored.len(), 1);
    assert_eq!(stored[0].status, diflux_store::Status::Complete, "{out}");
}
