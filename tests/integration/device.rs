//! `difluxd device read|move|stop|raw` against `difluxd sim` running as a second process, as
//! an engineer commissions an instrument from a second terminal; and the instrument lock that
//! keeps these commands and an observation apart.

use crate::helpers::{
    SIGINT, SIGTERM, difluxd, exit_within, failure, s, scratch, send_signal, success,
};
use diflux_store::{InstrumentLock, Role};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A `difluxd sim` serving in its own directory, and a configuration whose `[devices]` point
/// at it; stopped (SIGTERM) when dropped.
struct Sim {
    child: Child,
    dir: PathBuf,
    config: PathBuf,
    /// The simulator's Modbus TCP address.
    tcp: String,
}

impl Drop for Sim {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            send_signal(&self.child, SIGTERM);
            let _ = self.child.wait();
        }
    }
}

/// The simulated station's configuration with its devices in `links`, its database in `dir`
/// and both clocks at `speed`.
fn configuration(dir: &Path, links: &Path, speed: f64) -> toml::Table {
    configuration_with(dir, links, speed, "")
}

/// [`configuration`] with `sim` added to the simulator's section.
fn configuration_with(dir: &Path, links: &Path, speed: f64, sim: &str) -> toml::Table {
    let root = crate::helpers::root();
    let text = std::fs::read_to_string(root.join("config/simulated.toml")).unwrap();
    let mut t: toml::Table = text.parse().unwrap();
    let link = |name: &str| toml::Value::from(s(&links.join(name)));
    let table = |t: &toml::Table, key: &str| -> toml::Table {
        t.get(key)
            .and_then(|v| v.as_table())
            .cloned()
            .unwrap_or_default()
    };
    let mut devices = table(&t, "devices");
    devices.insert("time_scale".into(), speed.into());
    devices["buses"]["rs485"]
        .as_table_mut()
        .unwrap()
        .insert("port".into(), link("rs485"));
    for (device, port) in [
        ("inclinometer", "inclinometer"),
        ("fluxgate", "fluxgate"),
        ("mark_detector", "mark"),
        ("scalar", "scalar"),
    ] {
        devices[device]["serial"]
            .as_table_mut()
            .unwrap()
            .insert("port".into(), link(port));
    }
    t.insert("devices".into(), devices.into());
    let mut database = table(&t, "database");
    database.insert("path".into(), s(&dir.join("station.sqlite")).into());
    t.insert("database".into(), database.into());
    let sim: toml::Table = format!(
        "seed = 3\nclock = {{ speed = {speed:?} }}\nendpoints = {{ tcp_port = 0 }}\n\
         variometer = {{ backfill = false }}\n{sim}"
    )
    .parse()
    .unwrap();
    t.insert("sim".into(), sim.into());
    t
}

/// Starts `difluxd sim` in a fresh directory `name`, its clock at `speed`, and waits until it
/// serves.
fn start_sim(name: &str, speed: f64) -> Sim {
    start_sim_with(name, speed, |_| {}, "")
}

/// [`start_sim`] with the configuration changed by `edit` and `sim` added to its `[sim]`.
fn start_sim_with(name: &str, speed: f64, edit: impl Fn(&mut toml::Table), sim: &str) -> Sim {
    let dir = scratch("device", name);
    let links = dir.join("sim");
    let config = dir.join("station.toml");
    let mut t = configuration_with(&dir, &links, speed, sim);
    edit(&mut t);
    std::fs::write(&config, toml::to_string(&t).unwrap()).unwrap();
    let log = dir.join("sim.out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(["sim", "--config", s(&config), "--dir", s(&links)])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(std::fs::File::create(dir.join("sim.err")).unwrap())
        .spawn()
        .expect("difluxd sim starts");
    let t0 = Instant::now();
    let table = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if text.contains("Ctrl-C stops") {
            break text;
        }
        let err = std::fs::read_to_string(dir.join("sim.err")).unwrap_or_default();
        let exited = child.try_wait().unwrap();
        assert!(
            exited.is_none() && t0.elapsed() < Duration::from_secs(120),
            "the simulator does not start ({exited:?}): {err}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let tcp = table
        .lines()
        .find(|l| l.starts_with("azimuth motor"))
        .and_then(|l| l.split("/ tcp ").nth(1))
        .and_then(|rest| rest.split_whitespace().next())
        .expect("the table shows the TCP address")
        .to_string();
    Sim {
        child,
        dir,
        config,
        tcp,
    }
}

impl Sim {
    /// Runs `difluxd device ARGS…` with this simulator's configuration.
    fn device(&self, args: &[&str]) -> std::process::Output {
        difluxd(&self.device_args(args), None)
    }

    /// Starts `difluxd device ARGS[0] --config … ARGS[1..]` with its output piped, for a test
    /// that reads it as it comes and signals the command.
    fn spawn_device(&self, args: &[&str]) -> Child {
        Command::new(env!("CARGO_BIN_EXE_difluxd"))
            .args(self.device_args(args))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    fn device_args<'a>(&'a self, args: &[&'a str]) -> Vec<&'a str> {
        let mut all = vec!["device", args[0], "--config", s(&self.config)];
        all.extend_from_slice(&args[1..]);
        all
    }
}

/// Parses JSON lines.
fn json_lines(text: &str) -> Vec<Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// The value of `quantity` in the JSON lines of reading `n`.
fn quantity<'a>(lines: &'a [Value], n: u64, quantity: &str) -> &'a Value {
    lines
        .iter()
        .find(|l| l["reading"] == n && l["quantity"] == quantity)
        .unwrap_or_else(|| panic!("no {quantity} in reading {n}: {lines:?}"))
}

/// The encoder angle of `device`, degrees, as `device read --json` gives it.
fn encoder_angle(sim: &Sim, device: &str) -> f64 {
    let lines = json_lines(&success(&sim.device(&["read", device, "--json"])));
    quantity(&lines, 1, "angle")["value"].as_f64().unwrap()
}

/// Difference of two angles in degrees, in (−180, 180].
fn degrees_apart(a: f64, b: f64) -> f64 {
    (a - b + 180.0).rem_euclid(360.0) - 180.0
}

#[test]
fn every_kind_of_device_is_read_with_units_as_text_and_json() {
    // A fluxgate of wide linear range, so that it is not saturated wherever the axes are
    // (the simulator serves the fluxgate as [devices] describes it).
    let wide = |t: &mut toml::Table| {
        let range: toml::Table = "range_nt = 100000.0".parse().unwrap();
        t["devices"]["fluxgate"]
            .as_table_mut()
            .unwrap()
            .insert("profile".into(), range.into());
    };
    let sim = start_sim_with("read", 10.0, wide, "");
    let expected: [(&str, &[(&str, &str)]); 8] = [
        (
            "motor_azimuth",
            &[("position", "deg"), ("moving", ""), ("status_word", "")],
        ),
        (
            "motor_elevation",
            &[("position", "deg"), ("in_position", "")],
        ),
        ("encoder_azimuth", &[("angle", "deg"), ("counts", "counts")]),
        (
            "encoder_elevation",
            &[("angle", "deg"), ("counts", "counts")],
        ),
        (
            "inclinometer",
            &[
                ("along", "arcsec"),
                ("across", "arcsec"),
                ("temperature", "°C"),
            ],
        ),
        (
            "fluxgate",
            &[
                ("saturated", ""),
                ("mean", "nT"),
                ("std", "nT"),
                ("samples", "samples"),
            ],
        ),
        (
            "mark_detector",
            &[("level", "full scale"), ("detected", "")],
        ),
        ("scalar", &[("field", "nT"), ("time", "UTC")]),
    ];
    for (device, quantities) in expected {
        let text = success(&sim.device(&["read", device]));
        assert!(text.starts_with(&format!("{device} reading 1\n")), "{text}");
        for (q, unit) in quantities {
            let line = text
                .lines()
                .find(|l| l.split_whitespace().next() == Some(q))
                .unwrap_or_else(|| panic!("{device}: no {q} in\n{text}"));
            assert!(line.trim_end().ends_with(unit), "{device}: {line}");
        }
        let lines = json_lines(&success(
            &sim.device(&["read", device, "--json", "--count", "2"]),
        ));
        for n in [1, 2] {
            for (q, unit) in quantities {
                let v = quantity(&lines, n, q);
                assert_eq!(v["device"], device);
                assert_eq!(v["unit"], *unit, "{v}");
                assert!(!v["value"].is_null(), "{v}");
            }
        }
    }
    // The values are the simulated instrument's.
    let read = |device: &str, q: &str| {
        let lines = json_lines(&success(&sim.device(&["read", device, "--json"])));
        quantity(&lines, 1, q)["value"].as_f64().unwrap()
    };
    let field = read("scalar", "field");
    assert!((40_000.0..60_000.0).contains(&field), "{field} nT");
    let angle = read("encoder_azimuth", "angle");
    assert!((0.0..360.0).contains(&angle), "{angle}");
    let tilt = read("inclinometer", "along");
    assert!(tilt.abs() < 3600.0, "{tilt}″");
    let samples = read("fluxgate", "samples");
    assert_eq!(samples, 10.0, "probe_samples of the configuration");
}

#[test]
fn an_axis_moves_to_its_target_and_stops() {
    let sim = start_sim("move", 10.0);
    for (axis, encoder, by) in [
        ("azimuth", "encoder_azimuth", 30.0),
        ("elevation", "encoder_elevation", -20.0),
    ] {
        let from = encoder_angle(&sim, encoder);
        let target = (from + by).rem_euclid(360.0);
        let out = success(&sim.device(&["move", axis, &format!("{target:.4}")]));
        assert!(out.starts_with(&format!("{axis}: encoder at ")), "{out}");
        let stopped = out
            .lines()
            .find_map(|l| l.strip_prefix("stopped: encoder "))
            .unwrap_or_else(|| panic!("{out}"));
        let at: f64 = stopped.split('°').next().unwrap().parse().unwrap();
        // The simulated drives stop within 10′ of the commanded count on a long move (the
        // near-zero method needs no more), and the axis aims by the encoder.
        assert!(
            degrees_apart(at, target).abs() < 0.4,
            "{axis} stopped at {at}, target {target}"
        );
        // The encoder agrees, read by another process.
        let now = encoder_angle(&sim, encoder);
        assert!(degrees_apart(now, at).abs() < 0.001, "{now} against {at}");
        let out = success(&sim.device(&["stop", axis]));
        assert!(
            out.starts_with(&format!("{axis}: stopped; encoder ")),
            "{out}"
        );
        let lines = json_lines(&success(&sim.device(&[
            "read",
            &format!("motor_{axis}"),
            "--json",
        ])));
        assert_eq!(quantity(&lines, 1, "moving")["value"], false);
    }
    // Away from a field null the fluxgate of ±1000 nT is saturated: a reading, not a failure.
    let out = success(&sim.device(&["read", "fluxgate"]));
    assert!(
        out.contains("  saturated      yes (the sensor is not near a field null)"),
        "{out}"
    );
}

/// The number after `prefix` in `text`, up to the degree sign.
fn degrees_after(text: &str, prefix: &str) -> f64 {
    let rest = text
        .split(prefix)
        .nth(1)
        .unwrap_or_else(|| panic!("no {prefix:?} in {text}"));
    rest.split('°').next().unwrap().parse().unwrap()
}

#[test]
fn a_target_just_beyond_the_end_of_the_travel_stops_at_the_end() {
    let sim = start_sim("end-zone", 10.0);
    success(&sim.device(&["move", "azimuth", "30"]));
    // The travel ends at the motor's count 0: at the encoder angle minus the motor's.
    let motor = json_lines(&success(&sim.device(&["read", "motor_azimuth", "--json"])));
    let motor = quantity(&motor, 1, "position")["value"].as_f64().unwrap();
    let end = (encoder_angle(&sim, "encoder_azimuth") - motor).rem_euclid(360.0);
    // 5′ beyond the end, coming down from 30°: the station stops such a move at the end
    // instead of going the long way round.
    let target = (end - 5.0 / 60.0).rem_euclid(360.0);
    let out = success(&sim.device(&["move", "azimuth", &format!("{target:.4}")]));
    assert!(
        out.contains(
            "the target lies within 10′ beyond the end of the travel: the axis stops at the end"
        ),
        "{out}"
    );
    let turning = degrees_after(&out, "turning ");
    assert!(turning < 31.0, "the short way: {out}");
    let at = degrees_after(&out, "stopped: encoder ");
    assert!(
        degrees_apart(at, end).abs() < 0.4,
        "{at} against the end {end}"
    );
}

#[test]
fn ctrl_c_during_a_move_stops_the_motor() {
    // Real time: a half-turn at the configured 10 °/s takes most of 20 s.
    let sim = start_sim("ctrl-c", 1.0);
    let from = encoder_angle(&sim, "encoder_azimuth");
    let target = (from + 170.0).rem_euclid(360.0);
    let mut child = sim.spawn_device(&["move", "azimuth", &format!("{target:.4}")]);
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    // Interrupted once it reports the axis moving.
    let moving = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.starts_with("  moving, near "));
    assert!(moving.is_some(), "the move reports its progress");
    send_signal(&child, SIGINT);
    let status = exit_within(&mut child, Duration::from_secs(60), "the interrupted move");
    assert!(!status.success());
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let rest = err
        .split("Ctrl-C: the move was stopped; the axis came to rest with its encoder at ")
        .nth(1)
        .unwrap_or_else(|| panic!("{err}"));
    let at: f64 = rest.split('°').next().unwrap().parse().unwrap();
    assert!(
        degrees_apart(at, target).abs() > 1.0,
        "stopped short of the target: {at} ({target})"
    );
    assert!(
        degrees_apart(at, from).abs() > 0.0,
        "it had moved: {at} ({from})"
    );
    let lines = json_lines(&success(&sim.device(&["read", "motor_azimuth", "--json"])));
    assert_eq!(quantity(&lines, 1, "moving")["value"], false, "{lines:?}");
    let now = encoder_angle(&sim, "encoder_azimuth");
    assert!(degrees_apart(now, at).abs() < 0.001, "{now} against {at}");
}

/// CRC-16/MODBUS, as the protocol's specification defines it.
fn crc16(data: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

/// An RTU frame: the bytes, then their CRC low byte first.
fn rtu(bytes: &[u8]) -> Vec<u8> {
    let crc = crc16(bytes);
    let mut v = bytes.to_vec();
    v.extend_from_slice(&crc.to_le_bytes());
    v
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn unhex(text: &str) -> Vec<u8> {
    text.split_whitespace()
        .take_while(|w| w.len() == 2 && w.bytes().all(|b| b.is_ascii_hexdigit()))
        .map(|w| u8::from_str_radix(w, 16).unwrap())
        .collect()
}

/// The text after `label` on its line of a raw exchange.
fn field<'a>(out: &'a str, label: &str) -> &'a str {
    out.lines()
        .find_map(|l| l.strip_prefix(label).filter(|r| r.starts_with(' ')))
        .map(str::trim)
        .unwrap_or_else(|| panic!("no {label} in\n{out}"))
}

#[test]
fn raw_modbus_reads_and_writes_show_the_bytes_and_the_profile_s_quantities() {
    let sim = start_sim("raw-modbus", 10.0);
    let out = success(&sim.device(&["raw", "encoder_azimuth", "read", "input", "0", "3"]));
    assert_eq!(field(&out, "sent"), hex(&rtu(&[11, 0x04, 0, 0, 0, 3])));
    let received = unhex(field(&out, "received"));
    assert_eq!(received.len(), 3 + 6 + 2, "{out}");
    assert_eq!(&received[..3], [11, 0x04, 6]);
    assert_eq!(rtu(&received[..9]), received, "the reply's CRC");
    let counts = u32::from_be_bytes([received[3], received[4], received[5], received[6]]);
    let position = field(&out, "position");
    assert!(
        position.starts_with(&format!("{counts} counts = ")),
        "{position}"
    );
    let degrees: f64 = position
        .split(" = ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(degrees_apart(degrees, encoder_angle(&sim, "encoder_azimuth")).abs() < 0.001);
    assert!(
        field(&out, "status").starts_with("0x0001: valid yes, error no"),
        "{out}"
    );
    assert_eq!(
        out.lines().filter(|l| l.starts_with("register ")).count(),
        3,
        "{out}"
    );

    // A write of the speed register: its echo, and what it means by the profile.
    let out = success(&sim.device(&["raw", "motor_azimuth", "write", "0x0002", "1000"]));
    let sent = rtu(&[1, 0x06, 0, 2, 0x03, 0xE8]);
    assert_eq!(field(&out, "sent"), hex(&sent));
    assert_eq!(
        field(&out, "received"),
        hex(&sent),
        "a single write is echoed"
    );
    assert_eq!(field(&out, "speed"), "10 deg/s  (holding 0x0002)");

    // The same encoder over Modbus TCP: the MBAP header on the wire.
    let mut t = configuration(&sim.dir, &sim.dir.join("sim"), 10.0);
    t["devices"]["encoder_azimuth"] = format!("tcp = {{ address = \"{}\", unit = 11 }}", sim.tcp)
        .parse::<toml::Table>()
        .unwrap()
        .into();
    let tcp_config = sim.dir.join("tcp.toml");
    std::fs::write(&tcp_config, toml::to_string(&t).unwrap()).unwrap();
    let out = success(&difluxd(
        &[
            "device",
            "raw",
            "--config",
            s(&tcp_config),
            "encoder_azimuth",
            "read",
            "input",
            "0",
            "3",
        ],
        None,
    ));
    assert_eq!(field(&out, "sent"), "00 01 00 00 00 06 0B 04 00 00 00 03");
    assert!(
        field(&out, "received").starts_with("00 01 00 00 00 09 0B 04 06"),
        "{out}"
    );
    assert!(
        field(&out, "position").contains(&format!("{counts} counts")),
        "{out}"
    );

    // An exception: the bytes still shown, the error named with the register range.
    let out = sim.device(&["raw", "encoder_azimuth", "read", "input", "0x0200", "2"]);
    assert!(!out.status.success());
    let shown = String::from_utf8(out.stdout).unwrap();
    assert!(field(&shown, "received").starts_with("0B 84"), "{shown}");
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("Modbus exception 0x02") && err.contains("input registers 0x0200..=0x0201"),
        "{err}"
    );
}

/// A `$BODY*HH` line: the XOR of the body in upper-case hex.
fn dollar_star(body: &str) -> String {
    let x = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{x:02X}\r\n")
}

#[test]
fn raw_line_exchanges_show_the_text_and_the_reply_s_fields() {
    let sim = start_sim("raw-line", 10.0);
    let out = success(&sim.device(&["raw", "inclinometer", "TLT?"]));
    let line = dollar_star("TLT?");
    assert_eq!(
        field(&out, "sent"),
        format!(
            "{}  \"{}\"",
            hex(line.as_bytes()),
            line.replace("\r\n", "\\r\\n")
        )
    );
    assert!(field(&out, "received").contains("\"$TLT,"), "{out}");
    assert_eq!(field(&out, "command"), "read");
    for f in ["x", "y", "temperature", "status"] {
        field(&out, &format!("field {f}"));
    }
    // The identity query, sent exactly as written.
    let idn = dollar_star("IDN?").replace("\r\n", "\\r\\n");
    let out = success(&sim.device(&["raw", "mark_detector", "--as-is", &idn]));
    assert_eq!(field(&out, "command"), "identify");
    field(&out, "field model");
    // The scalar magnetometer's next line.
    let out = success(&sim.device(&["raw", "scalar"]));
    let nt: f64 = field(&out, "field")
        .trim_end_matches(" nT")
        .parse()
        .unwrap();
    assert!((40_000.0..60_000.0).contains(&nt), "{out}");
    // A malformed escape is named before anything is sent.
    let err = failure(&sim.device(&["raw", "inclinometer", "--as-is", "\\xZZ"]));
    assert!(err.contains("\\x takes two hex digits"), "{err}");
}

/// A configuration whose devices are nowhere: the commands below must be refused before
/// they try them.
fn station_without_instrument(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch("device", name);
    let config = dir.join("station.toml");
    std::fs::write(
        &config,
        toml::to_string(&configuration(&dir, &dir.join("nowhere"), 1.0)).unwrap(),
    )
    .unwrap();
    (config, dir.join("station.sqlite"))
}

#[test]
fn device_commands_and_probe_are_refused_while_an_observation_holds_the_instrument() {
    let (config, db) = station_without_instrument("refused");
    let _held = InstrumentLock::acquire(&db, Role::Observing).unwrap();
    let c = s(&config);
    for args in [
        &["device", "read", "--config", c, "encoder_azimuth"][..],
        &["device", "move", "--config", c, "azimuth", "10"],
        &["device", "stop", "--config", c, "elevation"],
        &["device", "raw", "--config", c, "inclinometer", "TLT?"],
        &["probe", "--config", c],
    ] {
        let err = failure(&difluxd(args, None));
        assert!(
            err.contains(&format!("is in use by process {} (`", std::process::id()))
                && err.contains("observing since"),
            "{args:?}: {err}"
        );
        assert!(
            err.contains("no device is read or moved while an observation may run"),
            "{err}"
        );
    }
}

#[test]
fn observe_run_and_a_second_command_are_refused_while_a_commissioning_command_holds_it() {
    let (config, db) = station_without_instrument("commissioning");
    let _held = InstrumentLock::acquire(&db, Role::Commissioning).unwrap();
    for args in [
        &["observe", "--config", s(&config)][..],
        &["run", "--config", s(&config)],
    ] {
        let err = failure(&difluxd(args, None));
        assert!(
            err.contains(&format!("is in use by process {} (`", std::process::id()))
                && err.contains("commissioning since"),
            "{args:?}: {err}"
        );
    }
    // One commissioning command at a time.
    let err = failure(&difluxd(
        &["device", "read", "--config", s(&config), "inclinometer"],
        None,
    ));
    assert!(
        err.contains("commissioning since") && err.contains("one commissioning command at a time"),
        "{err}"
    );
}

#[test]
fn unknown_devices_and_targets_outside_the_circle_are_named() {
    let (config, _) = station_without_instrument("unknown");
    let c = s(&config);
    let err = failure(&difluxd(&["device", "read", "--config", c, "mark"], None));
    assert!(
        err.contains(
            "no device \"mark\" in the configuration; its devices are motor_azimuth, \
             motor_elevation, encoder_azimuth, encoder_elevation, inclinometer, fluxgate, \
             mark_detector, scalar"
        ),
        "{err}"
    );
    let err = failure(&difluxd(
        &["device", "move", "--config", c, "turret", "10"],
        None,
    ));
    assert!(
        err.contains("no axis \"turret\"; the axes are azimuth and elevation"),
        "{err}"
    );
    for target in ["400", "-10", "360"] {
        let err = failure(&difluxd(
            &["device", "move", "--config", c, "azimuth", target],
            None,
        ));
        assert!(
            err.contains(&format!(
                "target {target}° is outside the circle: an encoder angle is in [0, 360)"
            )),
            "{err}"
        );
    }
    let err = failure(&difluxd(
        &[
            "device",
            "raw",
            "--config",
            c,
            "encoder_azimuth",
            "read",
            "coils",
            "0",
            "1",
        ],
        None,
    ));
    assert!(
        err.contains("no register table \"coils\": input or holding"),
        "{err}"
    );
    let err = failure(&difluxd(
        &["device", "raw", "--config", c, "encoder_azimuth", "TLT?"],
        None,
    ));
    assert!(
        err.contains("a Modbus request is `read input|holding ADDRESS COUNT`"),
        "{err}"
    );
}

/// The JSON lines of a `device move --json`, each with its `event`.
fn events<'a>(lines: &'a [Value], event: &str) -> Vec<&'a Value> {
    lines.iter().filter(|l| l["event"] == event).collect()
}

/// Checks the fields every line of a JSON move has: the axis, and a time in RFC 3339.
fn check_move_lines(lines: &[Value], axis: &str) {
    for l in lines {
        assert_eq!(l["axis"], axis, "{l}");
        let time = l["time"].as_str().unwrap_or_else(|| panic!("{l}"));
        time.parse::<jiff::Timestamp>()
            .unwrap_or_else(|e| panic!("{e}: {l}"));
    }
}

/// Checks that a motor object's degrees and counts agree (4 608 000 counts per turn).
fn check_motor(m: &Value) {
    let counts = m["motor_counts"].as_f64().unwrap_or_else(|| panic!("{m}"));
    let deg = m["motor_deg"].as_f64().unwrap();
    assert!(
        (counts * 360.0 / 4_608_000.0 - deg).abs() < 1e-3,
        "counts and degrees: {m}"
    );
    assert!(m["status_word"].is_u64(), "{m}");
}

#[test]
fn a_json_move_reports_its_start_progress_and_end() {
    let sim = start_sim("move-json", 10.0);
    let from = encoder_angle(&sim, "encoder_azimuth");
    let target = (from + 90.0).rem_euclid(360.0);
    let out = success(&sim.device(&["move", "azimuth", &format!("{target:.4}"), "--json"]));
    let lines = json_lines(&out);
    check_move_lines(&lines, "azimuth");
    assert_eq!(lines[0]["event"], "start", "{out}");
    assert_eq!(lines.last().unwrap()["event"], "end", "{out}");
    let start = &lines[0];
    assert!(degrees_apart(start["encoder_deg"].as_f64().unwrap(), from).abs() < 0.001);
    assert!((start["target_deg"].as_f64().unwrap() - target).abs() < 1e-3);
    assert!(
        (start["turn_deg"].as_f64().unwrap().abs() - 90.0).abs() < 1e-3,
        "{start}"
    );
    assert_eq!(start["stops_at_end"], false);
    check_motor(&start["motor"]);
    // Progress: the motor's position in the encoder's frame, on the way from the start to
    // the target while it moves.
    let progress = events(&lines, "progress");
    assert!(!progress.is_empty(), "{out}");
    let mut moving = 0;
    for p in &progress {
        check_motor(p);
        let at = p["position_deg"].as_f64().unwrap();
        if p["state"] == "moving" {
            moving += 1;
            let gone = degrees_apart(at, from);
            assert!(
                (-0.5..90.5).contains(&gone),
                "between start and target: {p}"
            );
        } else {
            assert!(
                ["in_position", "stopped"].contains(&p["state"].as_str().unwrap()),
                "{p}"
            );
        }
    }
    assert!(moving > 0, "a progress line while moving: {out}");
    let end = lines.last().unwrap();
    assert_eq!(end["outcome"], "reached", "{end}");
    assert!(end["signal"].is_null() && end["error"].is_null(), "{end}");
    let at = end["encoder_deg"].as_f64().unwrap();
    assert!(degrees_apart(at, target).abs() < 0.4, "{end}");
    let off = end["from_target_arcsec"].as_f64().unwrap();
    assert!(
        (off - degrees_apart(at, target) * 3600.0).abs() < 0.5,
        "{end}"
    );
    let counts = end["encoder_counts"].as_f64().unwrap();
    assert!(
        (counts / f64::from(1 << 24) * 360.0 - at).abs() < 1e-4,
        "encoder counts and degrees: {end}"
    );
    assert_eq!(end["motor"]["state"], "in_position", "{end}");
    check_motor(&end["motor"]);
    // Another process reads the encoder where the end line says it stopped.
    let now = encoder_angle(&sim, "encoder_azimuth");
    assert!(degrees_apart(now, at).abs() < 0.001, "{now} against {at}");
}

#[test]
fn a_json_move_that_fails_ends_with_its_error_and_exits_non_zero() {
    // A move may take 2 s of instrument time: a 90° turn at 10 °/s takes longer.
    let short = |t: &mut toml::Table| {
        t["devices"]["motor_elevation"]
            .as_table_mut()
            .unwrap()
            .insert("move_timeout_ms".into(), 2000.into());
    };
    let sim = start_sim_with("move-json-fails", 10.0, short, "");
    let from = encoder_angle(&sim, "encoder_elevation");
    let target = (from + 90.0).rem_euclid(360.0);
    let out = sim.device(&["move", "elevation", &format!("{target:.4}"), "--json"]);
    assert!(!out.status.success());
    let lines = json_lines(&String::from_utf8(out.stdout).unwrap());
    check_move_lines(&lines, "elevation");
    let end = lines.last().unwrap();
    assert_eq!(end["event"], "end", "{lines:?}");
    assert_eq!(end["outcome"], "failed", "{end}");
    assert!(end["signal"].is_null(), "{end}");
    let error = end["error"].as_str().unwrap();
    // 2 s of instrument time at 10×.
    assert!(error.contains("move not finished within 200 ms"), "{end}");
    // Where it rests is read after the failure.
    assert!(end["encoder_deg"].is_f64(), "{end}");
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("move not finished within 200 ms"), "{err}");
}

#[test]
fn ctrl_c_during_a_json_move_ends_with_a_stopped_line() {
    // Real time: a half-turn at the configured 10 °/s takes most of 20 s.
    let sim = start_sim("ctrl-c-json", 1.0);
    let from = encoder_angle(&sim, "encoder_azimuth");
    let target = (from + 170.0).rem_euclid(360.0);
    let mut child = sim.spawn_device(&["move", "azimuth", &format!("{target:.4}"), "--json"]);
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut seen = Vec::new();
    for l in lines.by_ref().map_while(Result::ok) {
        let v: Value = serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}"));
        let moving = v["event"] == "progress" && v["state"] == "moving";
        seen.push(v);
        if moving {
            break;
        }
    }
    assert!(
        seen.last().is_some_and(|v| v["state"] == "moving"),
        "the move reports its progress: {seen:?}"
    );
    send_signal(&child, SIGINT);
    let rest: Vec<Value> = lines
        .map_while(Result::ok)
        .map(|l| serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let status = exit_within(&mut child, Duration::from_secs(60), "the interrupted move");
    assert!(!status.success());
    let end = rest.last().unwrap_or_else(|| panic!("no end line"));
    assert_eq!(end["event"], "end", "{rest:?}");
    assert_eq!(end["outcome"], "stopped", "{end}");
    assert_eq!(end["signal"], "SIGINT", "{end}");
    assert!(end["error"].is_null(), "{end}");
    let at = end["encoder_deg"].as_f64().unwrap();
    assert!(
        degrees_apart(at, target).abs() > 1.0,
        "short of the target: {end}"
    );
    assert!(degrees_apart(at, from).abs() > 0.0, "it had moved: {end}");
    assert_ne!(end["motor"]["state"], "moving", "{end}");
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(
        err.contains("Ctrl-C: the move was stopped; the axis came to rest with its encoder at "),
        "{err}"
    );
    let now = encoder_angle(&sim, "encoder_azimuth");
    assert!(degrees_apart(now, at).abs() < 0.001, "{now} against {at}");
}

/// The one JSON object of a `device raw --json` (standard output), and the command's error
/// output.
fn raw_json(out: &std::process::Output) -> (Value, String) {
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    let lines = json_lines(&text);
    assert_eq!(lines.len(), 1, "one object: {text}");
    (
        lines[0].clone(),
        String::from_utf8(out.stderr.clone()).unwrap(),
    )
}

/// The entry of `list` (an array of objects) whose `name` is `name`.
fn named<'a>(list: &'a Value, name: &str) -> &'a Value {
    list.as_array()
        .unwrap_or_else(|| panic!("not an array: {list}"))
        .iter()
        .find(|v| v["name"] == name)
        .unwrap_or_else(|| panic!("no {name} in {list}"))
}

#[test]
fn raw_exchanges_as_json_give_the_bytes_registers_quantities_and_fields() {
    let sim = start_sim("raw-json", 10.0);
    // A read of the encoder: the bytes both ways, each register, and the quantities.
    let out = sim.device(&[
        "raw",
        "--json",
        "encoder_azimuth",
        "read",
        "input",
        "0",
        "3",
    ]);
    let (x, _) = raw_json(&out);
    assert!(out.status.success(), "{x}");
    assert_eq!(x["device"], "encoder_azimuth");
    assert_eq!(x["address"], "unit 11");
    assert_eq!(x["request_hex"], hex(&rtu(&[11, 0x04, 0, 0, 0, 3])));
    assert!(x["request_text"].is_null(), "binary: no text");
    let reply = unhex(x["reply_hex"].as_str().unwrap());
    assert_eq!(reply.len(), 3 + 6 + 2, "{x}");
    assert_eq!(rtu(&reply[..9]), reply, "the reply's CRC");
    let registers = x["registers"].as_array().unwrap();
    assert_eq!(registers.len(), 3, "{x}");
    for (k, r) in registers.iter().enumerate() {
        assert_eq!(r["table"], "input");
        assert_eq!(r["address"], k as u64);
        let word = u16::from_be_bytes([reply[3 + 2 * k], reply[4 + 2 * k]]);
        assert_eq!(r["value"], u64::from(word), "{r}");
    }
    let counts = u32::from_be_bytes([reply[3], reply[4], reply[5], reply[6]]);
    let position = named(&x["quantities"], "position");
    assert_eq!(position["value"], u64::from(counts), "{position}");
    assert_eq!(position["unit"], "counts");
    assert_eq!(position["place"], "input 0x0000..=0x0001");
    assert_eq!(position["in_circle"], true);
    let degrees = position["degrees"].as_f64().unwrap();
    assert!((degrees - f64::from(counts) / f64::from(1 << 24) * 360.0).abs() < 1e-9);
    assert!(degrees_apart(degrees, encoder_angle(&sim, "encoder_azimuth")).abs() < 0.001);
    let status = named(&x["quantities"], "status");
    assert_eq!(status["value"], 1);
    assert_eq!(status["flags"]["valid"], true);
    assert_eq!(status["flags"]["error"], false);
    assert_eq!(x["ok"], true);
    assert!(x["error"].is_null());

    // A write of the speed and one of the stop command: the echo, the quantity with its
    // unit, the sequence step it is.
    let (x, _) = raw_json(&sim.device(&["raw", "--json", "motor_azimuth", "write", "2", "1000"]));
    assert_eq!(x["request_hex"], x["reply_hex"], "a single write is echoed");
    let speed = named(&x["quantities"], "speed");
    assert_eq!(speed["value"], 10.0);
    assert_eq!(speed["unit"], "deg/s");
    assert_eq!(x["notes"]["written"], "the device echoed the write");
    let (x, _) = raw_json(&sim.device(&["raw", "--json", "motor_azimuth", "write", "4", "2"]));
    assert_eq!(
        x["steps"],
        serde_json::json!([{"register": 4, "value": 2, "sequences": ["stop"]}])
    );

    // An exception: the object still printed, the exit status and standard error say it.
    let out = sim.device(&[
        "raw",
        "--json",
        "encoder_azimuth",
        "read",
        "input",
        "0x0200",
        "2",
    ]);
    assert!(!out.status.success());
    let (x, err) = raw_json(&out);
    assert_eq!(x["ok"], false);
    assert!(
        x["reply_hex"].as_str().unwrap().starts_with("0B 84 02"),
        "{x}"
    );
    let error = x["error"].as_str().unwrap();
    assert!(error.contains("Modbus exception 0x02"), "{x}");
    assert!(err.contains(error), "{err}");

    // A line exchange: the text both ways, the command, the reply's fields.
    let (x, _) = raw_json(&sim.device(&["raw", "--json", "inclinometer", "TLT?"]));
    assert_eq!(x["request_text"], "$TLT?*73\\r\\n");
    assert_eq!(x["request_hex"], hex(dollar_star("TLT?").as_bytes()));
    assert!(
        x["reply_text"].as_str().unwrap().starts_with("$TLT,"),
        "{x}"
    );
    assert_eq!(x["notes"]["command"], "read");
    let along = named(&x["fields"], "x");
    let text: f64 = along["text"].as_str().unwrap().parse().unwrap();
    assert!(text.abs() < 1800.0, "{along}");
    let status = named(&x["fields"], "status");
    assert_eq!(status["text"], "00");
    assert_eq!(status["value"], 0.0, "hex field converted: {status}");
    // The scalar magnetometer's next line: its field in nT.
    let (x, _) = raw_json(&sim.device(&["raw", "--json", "scalar"]));
    assert_eq!(x["request_hex"], "");
    let field = named(&x["values"], "field");
    assert_eq!(field["unit"], "nT");
    assert!(
        (40_000.0..60_000.0).contains(&field["value"].as_f64().unwrap()),
        "{x}"
    );
    assert!(
        x["notes"]["time"].as_str().unwrap().ends_with(" UTC"),
        "{x}"
    );
}

/// A simulator whose azimuth drive is a CiA 402 drive of the base profile.
fn start_cia402_sim(name: &str, speed: f64) -> Sim {
    let cia402 = |t: &mut toml::Table| {
        let profile: toml::Table = "name = \"cia402\"".parse().unwrap();
        t["devices"]["motor_azimuth"]
            .as_table_mut()
            .unwrap()
            .insert("profile".into(), profile.into());
    };
    start_sim_with(name, speed, cia402, "")
}

impl Sim {
    /// `device raw --json motor_azimuth WORDS…`, which must succeed.
    fn drive(&self, words: &[&str]) -> Value {
        let mut args = vec!["raw", "--json", "motor_azimuth"];
        args.extend_from_slice(words);
        let out = self.device(&args);
        let (x, err) = raw_json(&out);
        assert!(out.status.success(), "{words:?}: {x} {err}");
        x
    }

    /// The CiA 402 statusword, read raw, with the flags the profile reads from it.
    fn statusword(&self) -> (u16, Value) {
        let x = self.drive(&["read", "holding", "0x6041", "1"]);
        let status = named(&x["quantities"], "status").clone();
        (
            status["value"].as_u64().unwrap() as u16,
            status["flags"].clone(),
        )
    }

    /// Starts a move of the CiA 402 azimuth drive by `degrees` with raw writes, as another
    /// master would: a target, then a new set-point.
    fn start_raw_move(&self, degrees: f64) {
        let motor = json_lines(&success(&self.device(&["read", "motor_azimuth", "--json"])));
        let at = quantity(&motor, 1, "position")["value"].as_f64().unwrap();
        let counts = ((at + degrees).rem_euclid(360.0) / 360.0 * 4_608_000.0).round() as u32;
        let (hi, lo) = ((counts >> 16).to_string(), (counts & 0xFFFF).to_string());
        self.drive(&["write", "0x607A", &hi, &lo]);
        let x = self.drive(&["write", "0x6040", "0x001F"]);
        assert_eq!(
            x["steps"][0]["sequences"],
            serde_json::json!(["move_to"]),
            "{x}"
        );
    }

    /// Reads the azimuth encoder until the axis has turned `degrees` from `from`.
    fn turned(&self, from: f64, degrees: f64) {
        for _ in 0..200 {
            if degrees_apart(encoder_angle(self, "encoder_azimuth"), from) >= degrees {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        panic!("the axis never turned {degrees}° from {from}°");
    }

    /// Reads the statusword until `done` holds for it (the simulator's clock runs on).
    fn statusword_until(&self, what: &str, done: impl Fn(u16) -> bool) -> u16 {
        for _ in 0..200 {
            let (w, _) = self.statusword();
            if done(w) {
                return w;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("the statusword never showed {what}");
    }
}

#[test]
fn a_cia402_drive_quick_stopped_by_hand_is_moved_again_by_the_driver() {
    let sim = start_cia402_sim("cia402-quick-stop", 4.0);
    let from = encoder_angle(&sim, "encoder_azimuth");
    // The driver enables the drive through its state machine and moves it.
    success(&sim.device(&["move", "azimuth", &format!("{:.4}", (from + 20.0) % 360.0)]));
    let (w, flags) = sim.statusword();
    assert_eq!(w & 0x006F, 0x0027, "operation enabled: {w:#06x}");
    assert_eq!(flags["in_position"], true, "{flags}");

    // Option code 6: a quick stop stops the axis and stays in quick stop active.
    let x = sim.drive(&["write", "0x605A", "6"]);
    assert_eq!(x["ok"], true, "{x}");
    let start = encoder_angle(&sim, "encoder_azimuth");
    sim.start_raw_move(90.0);
    // Quick stop once the axis runs at its speed (10 °/s; 10° to stop at 5 °/s²).
    sim.turned(start, 15.0);
    sim.drive(&["write", "0x6040", "0x0002"]);
    let w = sim.statusword_until("the axis still", |w| w & 0x0400 != 0);
    assert_eq!(
        w, 0x0417,
        "quick stop active, target reached once still: {w:#06x}"
    );
    let rest = degrees_apart(encoder_angle(&sim, "encoder_azimuth"), start);
    assert!(
        (20.0..85.0).contains(&rest),
        "decelerated on the way: {rest}° of 90°"
    );
    // The driver's enable sequence leaves quick stop active (enable operation) and moves.
    let target = (from + 40.0) % 360.0;
    let lines = json_lines(&success(&sim.device(&[
        "move",
        "azimuth",
        &format!("{target:.4}"),
        "--json",
    ])));
    let end = lines.last().unwrap();
    assert_eq!(end["outcome"], "reached", "{end}");
    assert_eq!(end["motor"]["status_word"], 0x0437, "{end}");

    // Option code 2, the standard's default: after the stop, switch on disabled.
    sim.drive(&["write", "0x605A", "2"]);
    let start = encoder_angle(&sim, "encoder_azimuth");
    sim.start_raw_move(90.0);
    sim.turned(start, 15.0);
    sim.drive(&["write", "0x6040", "0x0002"]);
    let w = sim.statusword_until("switch on disabled", |w| w & 0x004F == 0x0040);
    assert_eq!(w & 0x0007, 0, "{w:#06x}");
    let target = (from + 10.0) % 360.0;
    let out = success(&sim.device(&["move", "azimuth", &format!("{target:.4}")]));
    let at = degrees_after(&out, "stopped: encoder ");
    assert!(degrees_apart(at, target).abs() < 0.4, "{out}");

    // A mode the drive lacks is refused, and the statusword stays.
    let out = sim.device(&["raw", "--json", "motor_azimuth", "write", "0x6060", "3"]);
    assert!(!out.status.success());
    let (x, err) = raw_json(&out);
    assert!(
        x["error"]
            .as_str()
            .unwrap()
            .contains("Modbus exception 0x03"),
        "{x}"
    );
    assert!(err.contains("illegal data value"), "{err}");
    let (w, _) = sim.statusword();
    assert_eq!(w & 0x006F, 0x0027, "{w:#06x}");
}

#[test]
fn device_stop_halts_a_cia402_drive_and_sees_it_still() {
    let sim = start_cia402_sim("cia402-halt", 4.0);
    let from = encoder_angle(&sim, "encoder_azimuth");
    success(&sim.device(&["move", "azimuth", &format!("{:.4}", (from + 5.0) % 360.0)]));
    let start = encoder_angle(&sim, "encoder_azimuth");
    sim.start_raw_move(170.0);
    sim.turned(start, 15.0);
    // Halt (controlword 0x010F): the drive stays in operation enabled and sets target
    // reached once the axis stands, which the base profile reads as no longer moving.
    let out = success(&sim.device(&["stop", "azimuth"]));
    assert!(
        out.contains("motor in position, status word 0x0437"),
        "{out}"
    );
    let at = degrees_after(&out, "stopped; encoder ");
    assert!(
        degrees_apart(at, from + 175.0).abs() > 1.0,
        "halted short of the target: {out}"
    );
}

#[test]
fn a_cia402_profile_that_stops_by_quick_stop_moves_again() {
    // The docs' profile: quick stop option code 6 in `enable`, quick stop as `stop`.
    let quick = |t: &mut toml::Table| {
        let profile: toml::Table = "name = \"cia402\"\n\
             enable = [\n\
               { step = \"write\", register = 0x605A, value = 6 },\n\
               { step = \"write\", register = 0x6040, value = 0x0006 },\n\
               { step = \"write\", register = 0x6040, value = 0x0007 },\n\
               { step = \"write\", register = 0x6040, value = 0x000F },\n\
               { step = \"wait\", bit = 2 },\n\
             ]\n\
             stop = [{ step = \"write\", register = 0x6040, value = 0x0002 }]\n"
            .parse()
            .unwrap();
        t["devices"]["motor_azimuth"]
            .as_table_mut()
            .unwrap()
            .insert("profile".into(), profile.into());
    };
    let sim = start_sim_with("cia402-quick-stop-profile", 4.0, quick, "");
    let from = encoder_angle(&sim, "encoder_azimuth");
    success(&sim.device(&["move", "azimuth", &format!("{:.4}", (from + 5.0) % 360.0)]));
    let (_, flags) = sim.statusword();
    assert_eq!(flags["in_position"], true, "{flags}");
    let x = sim.drive(&["read", "holding", "0x605A", "1"]);
    assert_eq!(
        x["registers"][0]["value"], 6,
        "enable wrote the option code: {x}"
    );
    let start = encoder_angle(&sim, "encoder_azimuth");
    sim.start_raw_move(170.0);
    sim.turned(start, 15.0);
    // `device stop` runs the quick stop and waits for the standstill (bit 10).
    let out = success(&sim.device(&["stop", "azimuth"]));
    assert!(
        out.contains("status word 0x0417"),
        "quick stop active: {out}"
    );
    let at = degrees_after(&out, "stopped; encoder ");
    assert!(
        (20.0..170.0).contains(&degrees_apart(at, start)),
        "decelerated on the way: {out}"
    );
    let target = (from + 30.0) % 360.0;
    let out = success(&sim.device(&["move", "azimuth", &format!("{target:.4}")]));
    let at = degrees_after(&out, "stopped: encoder ");
    assert!(degrees_apart(at, target).abs() < 0.4, "{out}");
    let (w, _) = sim.statusword();
    assert_eq!(w & 0x006F, 0x0027, "operation enabled again: {w:#06x}");
}
