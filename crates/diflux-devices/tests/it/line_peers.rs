//! The line drivers against independent peers written from `docs/devices.md` only: a SCPI
//! voltmeter on a raw TCP socket (`tests/peers/scpi_voltmeter.py`), an inclinometer with
//! its own framing and CRC-16 (`tests/peers/tilt9_inclinometer.py`) and a scalar
//! magnetometer streaming its own layout (`tests/peers/scalar_stream.py`) on
//! pseudo-terminals.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::Duration;

use diflux_devices::{DeviceErrorKind, DevicesConfig, LinkError};

/// A peer process, killed when dropped.
struct Peer {
    child: Child,
    /// What the peer printed after its tag: a port number or a device path.
    at: String,
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn peer(script: &str, tag: &str, args: &[&str]) -> Peer {
    let path = format!("{}/../../tests/peers/{script}", env!("CARGO_MANIFEST_DIR"));
    let mut child = Command::new("python3")
        .arg(&path)
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("python3 {path}: {e} (scripts/test.sh installs python3)"));
    let mut first = String::new();
    BufReader::new(child.stdout.take().expect("piped"))
        .read_line(&mut first)
        .expect("peer's first line");
    let at = first
        .trim()
        .strip_prefix(tag)
        .unwrap_or_else(|| panic!("{script} printed {first:?}, expected {tag}…"))
        .trim()
        .to_string();
    Peer { child, at }
}

fn voltmeter(args: &[&str]) -> Peer {
    peer("scpi_voltmeter.py", "PORT", args)
}

/// A whole `[devices]` section whose Modbus devices are absent (they are never asked), with
/// the given fluxgate and inclinometer tables.
fn config(fluxgate: &str, inclinometer: &str) -> String {
    format!(
        r#"
[devices.buses.rs485]
port = "/nonexistent/rs485"
[devices.motor_azimuth]
rtu = {{ bus = "rs485", unit = 1 }}
[devices.motor_elevation]
rtu = {{ bus = "rs485", unit = 2 }}
[devices.encoder_azimuth]
rtu = {{ bus = "rs485", unit = 11 }}
[devices.encoder_elevation]
rtu = {{ bus = "rs485", unit = 12 }}
{inclinometer}
{fluxgate}
"#
    )
}

const NO_INCLINOMETER: &str = "[devices.inclinometer]\nserial = { port = \"/nonexistent/tilt\" }";

fn scpi_fluxgate(port: &str, extra: &str) -> String {
    format!(
        "[devices.fluxgate]\ntcp = {{ address = \"127.0.0.1:{port}\" }}\ntimeout_ms = 1000\n\
         [devices.fluxgate.scpi]\nscale_nt_per_v = 100.0\noffset_nt = 2.0\n{extra}"
    )
}

fn connect(text: &str) -> diflux_devices::Devices {
    let c = DevicesConfig::from_toml_section(text).unwrap_or_else(|e| panic!("{e}"));
    diflux_devices::connect(&c).unwrap()
}

#[tokio::test]
async fn scpi_voltmeter_averaged_in_the_driver() {
    let dvm = voltmeter(&["--volts", "0.25", "--noise", "0.001"]);
    let d = connect(&config(&scpi_fluxgate(&dvm.at, ""), NO_INCLINOMETER));
    let id = d.fluxgate.identify().await.unwrap();
    assert_eq!(id.model, "Example Instruments DVM-5025");
    assert_eq!(id.serial.as_deref(), Some("SN000123"));
    let r = d.fluxgate.measure(40).await.unwrap();
    // 0.25 V × 100 nT/V + 2 nT, noise 0.1 nT per sample.
    assert!((r.mean_nt - 27.0).abs() < 0.1, "{r:?}");
    assert!(r.std_nt > 0.03 && r.std_nt < 0.2, "{r:?}");
    assert_eq!(r.samples, 40);
    // A new sample count is configured without a full configuration.
    let r = d.fluxgate.measure(5).await.unwrap();
    assert_eq!(r.samples, 5);
}

#[tokio::test]
async fn scpi_voltmeter_averaged_in_the_instrument_and_fetched() {
    let dvm = voltmeter(&["--volts", "-0.5"]);
    let d = connect(&config(
        &scpi_fluxgate(&dvm.at, "averaging = \"instrument\""),
        NO_INCLINOMETER,
    ));
    let r = d.fluxgate.measure(10).await.unwrap();
    assert!((r.mean_nt + 48.0).abs() < 1e-6, "{r:?}");
    assert_eq!(r.std_nt, 0.0);
    let dvm = voltmeter(&["--volts", "0.01"]);
    let d = connect(&config(
        &scpi_fluxgate(&dvm.at, "read_command = \"fetch\""),
        NO_INCLINOMETER,
    ));
    let r = d.fluxgate.measure(3).await.unwrap();
    assert!((r.mean_nt - 3.0).abs() < 1e-6, "{r:?}");
}

#[tokio::test]
async fn a_refused_setting_is_reported_with_its_command() {
    let dvm = voltmeter(&[]);
    let d = connect(&config(
        &scpi_fluxgate(&dvm.at, "range_v = 7.0"),
        NO_INCLINOMETER,
    ));
    let e = d.fluxgate.measure(10).await.unwrap_err();
    assert_eq!(
        e.kind,
        DeviceErrorKind::InstrumentError {
            command: "CONF:VOLT:DC 7".into(),
            code: -222,
            message: "Data out of range".into()
        }
    );
    assert_eq!(
        e.to_string(),
        "fluxgate: instrument error -222 \"Data out of range\" after `CONF:VOLT:DC 7`"
    );
    // The voltmeter serves one client at a time.
    drop(d);
    let d = connect(&config(
        &scpi_fluxgate(&dvm.at, "setup = [\"TRIG:SLOPE POS\"]"),
        NO_INCLINOMETER,
    ));
    let e = d.fluxgate.measure(10).await.unwrap_err();
    assert!(
        matches!(e.kind, DeviceErrorKind::InstrumentError { code: -113, ref command, .. } if command == "TRIG:SLOPE POS"),
        "{e}"
    );
}

#[tokio::test]
async fn overload_is_saturation() {
    let dvm = voltmeter(&["--overload"]);
    let d = connect(&config(&scpi_fluxgate(&dvm.at, ""), NO_INCLINOMETER));
    assert_eq!(
        d.fluxgate.measure(4).await.unwrap_err().kind,
        DeviceErrorKind::Saturated
    );
    assert!(d.fluxgate.check().await.unwrap().contains("saturated"));
}

#[tokio::test]
async fn a_late_reading_does_not_answer_the_next_request() {
    // The first READ? is answered 1.5 s late, the timeout is 1 s beyond the acquisition.
    let dvm = voltmeter(&["--volts", "0.1", "--delay-first", "1.5"]);
    let d = connect(&config(&scpi_fluxgate(&dvm.at, ""), NO_INCLINOMETER));
    let e = d.fluxgate.measure(2).await.unwrap_err();
    assert!(
        matches!(e.kind, DeviceErrorKind::Link(LinkError::Timeout(_))),
        "{e}"
    );
    // An acquisition is never repeated: the station times a reading by its call.
    assert_eq!(repeats(&d), 0);
    tokio::time::sleep(Duration::from_millis(800)).await;
    // Reconnected and reconfigured: the answer is this request's, two readings.
    let r = d.fluxgate.measure(3).await.unwrap();
    assert_eq!(r.samples, 3);
    assert!((r.mean_nt - 12.0).abs() < 1e-6, "{r:?}");
}

/// The repeats counter of the fluxgate's link.
fn repeats(d: &diflux_devices::Devices) -> u64 {
    d.line_link("fluxgate")
        .unwrap()
        .stats()
        .repeats
        .load(Ordering::Relaxed)
}

#[tokio::test]
async fn a_garbled_identity_is_asked_again_and_a_garbled_reading_is_not() {
    // One identity without its commas: asked again, unseen by the caller.
    let dvm = voltmeter(&["--garble-idn", "1"]);
    let d = connect(&config(&scpi_fluxgate(&dvm.at, ""), NO_INCLINOMETER));
    let id = d.fluxgate.identify().await.unwrap();
    assert_eq!(id.serial.as_deref(), Some("SN000123"));
    assert_eq!(repeats(&d), 1);
    // Three in a row: the default two repeats are spent, the last error reported.
    let dvm = voltmeter(&["--garble-idn", "3"]);
    let d = connect(&config(&scpi_fluxgate(&dvm.at, ""), NO_INCLINOMETER));
    let e = d.fluxgate.identify().await.unwrap_err();
    assert!(matches!(e.kind, DeviceErrorKind::BadReply(_)), "{e}");
    assert_eq!(repeats(&d), 2);
    // A reading with a letter in a number fails that reading: a repeated acquisition would
    // be of a later window than the station's call.
    let dvm = voltmeter(&["--volts", "0.1", "--garble", "1"]);
    let d = connect(&config(&scpi_fluxgate(&dvm.at, ""), NO_INCLINOMETER));
    let e = d.fluxgate.measure(2).await.unwrap_err();
    assert!(
        matches!(
            e.kind,
            DeviceErrorKind::BadReply(diflux_protocol::ProtocolError::Garbled { .. })
        ),
        "{e}"
    );
    assert_eq!(repeats(&d), 0);
    let r = d.fluxgate.measure(2).await.unwrap();
    assert!((r.mean_nt - 12.0).abs() < 1e-6, "{r:?}");
}

const TILT9: &str = r#"
[devices.inclinometer]
serial = { port = "PTY" }
timeout_ms = 1000
[devices.inclinometer.profile.line]
framing = { prefix = "", checksum = "crc16_modbus_hex", checksum_separator = ";", terminator = "\n" }
error_reply = '^E (?P<code>[0-9]+)$'
identify = { request = "ID", reply = '^ID (?P<model>\S+) (?P<firmware>\S+) (?P<serial>\S+)$' }
[devices.inclinometer.profile.line.commands.read]
request = "GA"
reply = '^A X=(?P<x>[-+][0-9]+) Y=(?P<y>[-+][0-9]+) T=(?P<temperature>[-+][0-9.]+)$'
[devices.inclinometer.profile.line.fields]
x = { number = "integer", scale = 0.206264806 }
y = { number = "integer", scale = 0.206264806 }
"#;

const SERIAL_FLUXGATE: &str = "[devices.fluxgate]\nserial = { port = \"/nonexistent/fluxgate\" }";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_inclinometer_with_its_own_framing_and_crc() {
    let tilt = peer(
        "tilt9_inclinometer.py",
        "PTY",
        &["--x-urad", "1234", "--y-urad", "-56", "--temp", "19.25"],
    );
    let d = connect(&config(SERIAL_FLUXGATE, &TILT9.replace("PTY", &tilt.at)));
    let id = d.inclinometer.identify().await.unwrap();
    assert_eq!(
        (
            id.model.as_str(),
            id.firmware.as_str(),
            id.serial.as_deref()
        ),
        ("TILT-9", "2.1", Some("SN0042"))
    );
    let t = d.inclinometer.read().await.unwrap();
    // 1 µrad is 0.206264806″ as configured: good to 1e-9 of the value.
    assert!((t.along - 1234e-6).abs() < 1e-11, "{t:?}");
    assert!((t.across + 56e-6).abs() < 1e-11, "{t:?}");
    assert_eq!(t.temperature_c, Some(19.25));
}

#[test]
fn check_config_names_key_and_line_of_a_bad_description() {
    let line_of = |text: &str, key: &str| text[..text.find(key).unwrap()].matches('\n').count() + 1;
    let cases = [
        (
            "reply = '^A X=(?P<x>[-+][0-9]+) Y",
            "reply = '^A X=(?P<x>[-+][0-9]+ Y",
            "devices.inclinometer.profile.line.commands.read.reply",
            "invalid regular expression",
        ),
        (
            "Y=(?P<y>[-+][0-9]+)",
            "Y=(?P<why>[-+][0-9]+)",
            "devices.inclinometer.profile.line.commands.read.reply",
            "no named field `y`",
        ),
        (
            "request = \"GA\"",
            "request = \"GA{axis\"",
            "devices.inclinometer.profile.line.commands.read.request",
            "unclosed placeholder",
        ),
        (
            "request = \"GA\"",
            "request = \"GA{axis}\"",
            "devices.inclinometer.profile.line.commands.read.request",
            "unknown placeholder {axis}",
        ),
    ];
    for (from, to, path, reason) in cases {
        let text = config(
            SERIAL_FLUXGATE,
            &TILT9.replace("PTY", "/dev/null").replace(from, to),
        );
        let e = DevicesConfig::from_toml_section(&text).unwrap_err();
        assert_eq!(e.paths(), [path], "{e}");
        assert!(e.issues[0].reason.contains(reason), "{e}");
        assert_eq!(
            e.issues[0].location.map(|l| l.line),
            Some(line_of(&text, to)),
            "{e}"
        );
    }
    let text = config(
        "[devices.fluxgate]\ntcp = { address = \"127.0.0.1:5025\" }\n[devices.fluxgate.scpi]\nnplc = 0.0",
        NO_INCLINOMETER,
    );
    let e = DevicesConfig::from_toml_section(&text).unwrap_err();
    assert_eq!(e.paths(), ["devices.fluxgate.scpi.nplc"], "{e}");
    assert_eq!(
        e.issues[0].location.map(|l| l.line),
        Some(line_of(&text, "nplc"))
    );
}

/// The magnetometer of another make of docs/devices.md ("Scalar magnetometer") on the peer's
/// pseudo-terminal.
fn described_scalar(port: &str) -> String {
    format!(
        r#"[devices.scalar]
serial = {{ port = "{port}" }}
[devices.scalar.profile]
interval_s = 0.05
[devices.scalar.profile.line]
framing = {{ checksum = "xor_hex", checksum_separator = "*", terminator = "\r\n" }}
stream = {{ reply = '^F=(?P<field>[0-9]+\.[0-9]{{3}}) (?P<time>\S+) Q=(?P<quality>[0-9]+)$', reply_format = "F={{field:.3}} {{time}} Q={{quality}}" }}
[devices.scalar.profile.line.fields]
time = {{ number = "datetime", format = "%Y-%m-%dT%H:%M:%S.%2f" }}
quality = {{ number = "integer" }}
"#
    )
}

/// The next good reading and the errors before it (the first line read may be a fragment).
async fn next_good(
    s: &dyn diflux_devices::traits::ScalarMagnetometer,
) -> (diflux_devices::traits::ScalarReading, Vec<DeviceErrorKind>) {
    let mut errors = Vec::new();
    for _ in 0..50 {
        match s.next_reading(Duration::from_secs(5)).await {
            Ok(r) => return (r, errors),
            Err(e) => errors.push(e.kind),
        }
    }
    panic!("no good line among 50: {errors:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scalar_magnetometer_of_another_make_streams_its_own_layout() {
    // 2026-12-12T08:15:30.50Z, then one sample every 2 s.
    const START_MS: i64 = 1_797_063_330_500;
    let mag = peer("scalar_stream.py", "PTY", &["--field", "48123.456"]);
    let text = format!(
        "{}\n{}",
        config(SERIAL_FLUXGATE, NO_INCLINOMETER),
        described_scalar(&mag.at)
    );
    let d = connect(&text);
    let s = d.scalar.as_deref().unwrap();
    let (first, _) = next_good(s).await;
    let (second, errors) = next_good(s).await;
    assert!(errors.is_empty(), "{errors:?}");
    let (t1, t2) = (
        first.device_time_ms.unwrap(),
        second.device_time_ms.unwrap(),
    );
    assert_eq!((t1 - START_MS) % 2_000, 0, "{t1}");
    assert_eq!(t2 - t1, 2_000);
    assert_eq!(second.field_nt, 48123.456);

    // A garbled line of a stream is reported as it is: nothing was asked, nothing is repeated.
    let mag = peer(
        "scalar_stream.py",
        "PTY",
        &["--field", "48123.456", "--garble-every", "3"],
    );
    let text = format!(
        "{}\n{}",
        config(SERIAL_FLUXGATE, NO_INCLINOMETER),
        described_scalar(&mag.at)
    );
    let d = connect(&text);
    let s = d.scalar.as_deref().unwrap();
    next_good(s).await;
    let mut kinds = Vec::new();
    for _ in 0..9 {
        kinds.push(
            s.next_reading(Duration::from_secs(5))
                .await
                .map(|r| r.field_nt),
        );
    }
    let bad = kinds
        .iter()
        .filter(|k| {
            matches!(
                k,
                Err(e) if matches!(e.kind, DeviceErrorKind::BadReply(diflux_protocol::ProtocolError::BadChecksum { .. }))
            )
        })
        .count();
    assert_eq!(bad, 3, "{kinds:?}");
    assert!(
        kinds
            .iter()
            .filter_map(|k| k.as_ref().ok())
            .all(|f| *f == 48123.456),
        "{kinds:?}"
    );
}
