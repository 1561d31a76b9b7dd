//! `difluxd check-config`: every problem of every section at once, each with its key and line.

use crate::helpers::{difluxd, failure, root, s, scratch, success};
use std::path::{Path, PathBuf};

/// An empty directory for one test, with a variometer directory in it.
fn tmp(name: &str) -> PathBuf {
    let dir = scratch("check-config", name);
    std::fs::create_dir(dir.join("variometer")).unwrap();
    dir
}

/// The shipped simulated station, its paths in `dir`, with each `(from, to)` edit applied
/// once (each `from` must occur).
fn station_file(dir: &Path, edits: &[(&str, &str)]) -> (PathBuf, String) {
    let mut text = std::fs::read_to_string(root().join("config/simulated.toml"))
        .unwrap()
        .replacen(
            "directory = \"difluxd-sim/variometer\"",
            &format!(
                "directory = {:?}",
                dir.join("variometer").display().to_string()
            ),
            1,
        )
        .replacen(
            "path = \"difluxd-sim.sqlite\"",
            &format!("path = {:?}", dir.join("db.sqlite").display().to_string()),
            1,
        );
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} not in simulated.toml");
        text = text.replacen(from, to, 1);
    }
    let file = dir.join("difluxd.toml");
    std::fs::write(&file, &text).unwrap();
    (file, text)
}

/// The 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).unwrap()].matches('\n').count() + 1
}

/// Runs `check-config` on `file`, expecting failure; returns its problem lines, asserting
/// that the last line counts them.
fn problems(file: &Path) -> Vec<String> {
    let err = failure(&difluxd(&["check-config", s(file)], None));
    let mut lines: Vec<String> = err.lines().map(str::to_string).collect();
    let summary = lines.pop().unwrap();
    assert_eq!(
        summary,
        format!("difluxd: {} problem(s) in {}", lines.len(), file.display()),
        "{err}"
    );
    lines
}

#[test]
fn a_usable_file_is_summarised() {
    let dir = tmp("ok");
    let (file, _) = station_file(&dir, &[]);
    let out = success(&difluxd(&["check-config", s(&file)], None));
    assert!(
        out.starts_with(&format!("{}: ok\n", file.display())),
        "{out}"
    );
    assert!(
        out.contains("station   Simulated Station (SIM), time zone Europe/Vienna"),
        "{out}"
    );
    assert!(out.contains("devices   configured"), "{out}");
}

#[test]
#[cfg(feature = "simulator")]
fn the_industrial_simulated_station_is_usable() {
    let dir = tmp("industrial");
    let text = std::fs::read_to_string(root().join("config/simulated-industrial.toml"))
        .unwrap()
        .replacen(
            "directory = \"difluxd-sim-industrial/variometer\"",
            &format!(
                "directory = {:?}",
                dir.join("variometer").display().to_string()
            ),
            1,
        );
    let file = dir.join("industrial.toml");
    std::fs::write(&file, &text).unwrap();
    let out = success(&difluxd(&["check-config", s(&file)], None));
    assert!(
        out.starts_with(&format!("{}: ok\n", file.display())),
        "{out}"
    );
    // Its simulator serves every Modbus device on one bus: unit ids that collide across two
    // buses are named.
    let clash = text
        .replacen(
            "[devices.buses.rs485]",
            "[devices.buses.second]\nport = \"/tmp/diflux-sim/second\"\n\n[devices.buses.rs485]",
            1,
        )
        .replacen(
            "rtu = { bus = \"rs485\", unit = 21 }",
            "rtu = { bus = \"second\", unit = 2 }",
            1,
        );
    std::fs::write(&file, &clash).unwrap();
    let found = problems(&file);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert!(
        found[0].contains("devices.inclinometer: unit 2 is also devices.motor_elevation's"),
        "{found:#?}"
    ); // The simulator's own profiles would not be used beside [devices].
    let both = text.replacen(
        "[sim]\n",
        "[sim]\n[sim.profiles.encoder]\ncounts_per_rev = 8192\n",
        1,
    );
    std::fs::write(&file, &both).unwrap();
    let found = problems(&file);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert!(found[0].contains("sim.profiles: not used"), "{found:#?}");
}

#[test]
#[cfg(feature = "simulator")]
fn a_typo_in_each_section_is_reported_with_its_key_and_line() {
    let dir = tmp("typos");
    let (file, text) = station_file(
        &dir,
        &[
            ("timezone = ", "time_zone = \"UTC\"\ntimezone = "),
            (
                "serial = { port = \"/tmp/diflux-sim/fluxgate\" }",
                "serial = { port = \"/tmp/diflux-sim/fluxgate\" }\ntimeout = 800",
            ),
            ("[sim]\n", "[sim]\n[sim.field]\ndeclination = 3.0\n"),
        ],
    );
    let f = file.display();
    let found = problems(&file);
    assert_eq!(found.len(), 3, "{found:#?}");
    let expect = [
        ("station.time_zone", "time_zone = "),
        ("devices.fluxgate.timeout", "timeout = 800"),
        ("sim.field.declination", "declination = 3.0"),
    ];
    for ((key, line), problem) in expect.iter().zip(&found) {
        let start = format!(
            "{f}: {key}: unknown field `{}`",
            key.rsplit('.').next().unwrap()
        );
        let end = format!("(line {}, column 1)", line_of(&text, line));
        assert!(
            problem.starts_with(&start) && problem.ends_with(&end),
            "want {start} … {end}, got {problem}"
        );
    }
}

#[test]
#[cfg(feature = "simulator")]
fn every_bad_value_of_every_section_is_reported_at_once() {
    let dir = tmp("values");
    let (file, text) = station_file(
        &dir,
        &[
            ("latitude_deg = 48.265", "latitude_deg = 91.0"),
            (
                "times = [\"01:00\", \"03:00\"]",
                "times = [\"01:00\", \"25:00\"]",
            ),
            ("unit = 12 }", "unit = 11 }"),
            ("[sim]\n", "[sim]\nclock = { speed = 0.0 }\n"),
        ],
    );
    std::fs::remove_dir(dir.join("variometer")).unwrap();
    let f = file.display();
    let at = |needle: &str| line_of(&text, needle);
    let found = problems(&file);
    let want = [
        format!(
            "{f}: station.latitude_deg: 91 ° is outside the allowed range -90 to 90 ° (line {}, column 16)",
            at("latitude_deg = ")
        ),
        format!(
            "{f}: schedule.times[1]: \"25:00\" is not a valid time: hour 25 is outside 0-23 (line {}, column 19)",
            at("times = ")
        ),
        format!("{f}: variometer.directory: "),
        format!(
            "{f}: devices.encoder_elevation: bus rs485 unit 11 is also used by devices.encoder_azimuth (line {}, column 1)",
            at("[devices.encoder_elevation]")
        ),
        format!(
            "{f}: sim.clock.speed: 0 must be in (0, 10000] (line {}, column 19)",
            at("clock = { speed")
        ),
    ];
    assert_eq!(found.len(), want.len(), "{found:#?}");
    for (want, problem) in want.iter().zip(&found) {
        assert!(
            problem.starts_with(want.as_str()),
            "want {want}\n got {problem}"
        );
    }
    assert!(
        found[2].ends_with(&format!("(line {}, column 13)", at("directory = "))),
        "{}",
        found[2]
    );
}

#[test]
fn a_toml_syntax_error_is_located() {
    let dir = tmp("syntax");
    let (file, text) = station_file(&dir, &[("[instrument]\n", "[instrument\n")]);
    let found = problems(&file);
    assert_eq!(found.len(), 1, "{found:#?}");
    let line = line_of(&text, "[instrument\n");
    assert!(
        found[0].starts_with(&format!("{}: line {line}, column 12: ", file.display())),
        "{}",
        found[0]
    );
}

#[test]
fn the_http_section_is_checked_and_its_exposure_summarised() {
    let dir = tmp("http");
    let (file, _) = station_file(&dir, &[("[sim]\n", "[http]\n\n[sim]\n")]);
    let out = success(&difluxd(&["check-config", s(&file)], None));
    assert!(
        out.contains("http      metrics and status page at 127.0.0.1:9464 (this machine only)"),
        "{out}"
    );
    let (file, _) = station_file(
        &dir,
        &[("[sim]\n", "[http]\nlisten = \"0.0.0.0:9100\"\n\n[sim]\n")],
    );
    let out = success(&difluxd(&["check-config", s(&file)], None));
    assert!(
        out.contains("0.0.0.0:9100: reachable from other machines"),
        "{out}"
    );

    let (file, text) = station_file(
        &dir,
        &[("[sim]\n", "[http]\nlisten = \"localhost\"\n\n[sim]\n")],
    );
    let line = line_of(&text, "listen = \"localhost\"");
    let problems = problems(&file);
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].starts_with(&format!(
            "{}: http.listen: \"localhost\" is not an address",
            file.display()
        )),
        "{problems:?}"
    );
    assert!(
        problems[0].ends_with(&format!("(line {line}, column 10)")),
        "{problems:?}"
    );
}
