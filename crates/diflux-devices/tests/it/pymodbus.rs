//! The drivers against independent Modbus servers written with pymodbus from
//! `docs/devices.md` alone (the scripts of `tests/pymodbus/`): a typed-register encoder with
//! a hole in its map, a CiA 402 profile-position drive, and a gateway that answers 0x0A and
//! 0x0B.
//!
//! pymodbus (PyPI, the version `scripts/test.sh` pins) runs in the virtual environment that
//! script creates in the build directory (`target/magpy-venv`). Its interpreter is
//! `$DIFLUX_MAGPY_PYTHON`, else `target/magpy-venv/bin/python`. Without pymodbus these tests
//! fail saying so; `DIFLUX_SKIP_PYMODBUS=1` skips them (and says that too).

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use diflux_devices::config::DevicesConfig;
use diflux_devices::transport::modbus::{
    ModbusEndpoint, ModbusLink, ModbusLinkOptions, ModbusRequest,
};
use diflux_devices::{DeviceErrorKind, LinkError, RawDevice, RawRequest, connect};
use diflux_protocol::ExceptionCode;

/// The Python that has pymodbus; `None` (after saying so) when the run skips these tests.
fn pymodbus_python() -> Option<PathBuf> {
    let python = std::env::var_os("DIFLUX_MAGPY_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_TARGET_TMPDIR"))
                .parent()
                .expect("the build directory")
                .join("magpy-venv/bin/python")
        });
    let has_it = Command::new(&python)
        .args(["-c", "import pymodbus"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if has_it {
        return Some(python);
    }
    if std::env::var_os("DIFLUX_SKIP_PYMODBUS").is_some_and(|v| v == "1") {
        eprintln!("pymodbus peer tests skipped (DIFLUX_SKIP_PYMODBUS=1)");
        return None;
    }
    panic!(
        "pymodbus not importable by {}: run scripts/test.sh, which installs it into that \
         virtual environment, or set DIFLUX_MAGPY_PYTHON (DIFLUX_SKIP_PYMODBUS=1 skips these \
         tests)",
        python.display()
    );
}

/// A pymodbus server script, killed when dropped.
struct Server {
    child: Child,
    addr: SocketAddr,
}

impl Server {
    fn start(python: &Path, script: &str, args: &[&str]) -> Self {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/pymodbus")
            .join(script);
        let mut child = Command::new(python)
            .arg(&path)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("python starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("piped"))
            .read_line(&mut line)
            .expect("the server's first line");
        let port: u16 = line
            .strip_prefix("listening ")
            .and_then(|p| p.trim().parse().ok())
            .unwrap_or_else(|| panic!("{script} did not start: {line:?}"));
        Self {
            child,
            addr: SocketAddr::from(([127, 0, 0, 1], port)),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The standalone simulator's device section with its serial ports pointed nowhere (those
/// devices are not used) and `encoder_azimuth` replaced by `encoder`.
fn config_with_encoder(encoder: &str) -> DevicesConfig {
    let text = include_str!("../../config/sim-devices.toml")
        .replace("/tmp/diflux-sim/", "/nonexistent/diflux-pymodbus/")
        .replace(
            "[devices.encoder_azimuth]\nrtu = { bus = \"rs485\", unit = 11 }",
            encoder,
        );
    DevicesConfig::from_toml_section(&text).expect("valid configuration")
}

/// Counts the server reports: 0x0012_3456.
const COUNTS: u32 = 1_193_046;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_typed_encoder_with_a_hole_in_its_map() {
    let Some(python) = pymodbus_python() else {
        return;
    };
    let server = Server::start(&python, "typed_encoder.py", &[&COUNTS.to_string()]);
    let config = config_with_encoder(&format!(
        "[devices.encoder_azimuth]\n\
         tcp = {{ address = \"{}\", unit = 11 }}\n\
         timeout_ms = 1000\n\
         [devices.encoder_azimuth.profile]\n\
         position = {{ table = \"input\", address = 0x0010 }}\n\
         position_type = \"i32\"\n\
         word_order = \"low_first\"\n\
         status = {{ table = \"input\", address = 0x0018 }}\n\
         counts_per_rev_readback = \"none\"\n\
         model = \"none\"\n\
         firmware = \"none\"\n",
        server.addr
    ));
    let d = connect(&config).expect("devices start");
    let encoder = &d.azimuth.encoder;
    // Position and status are read separately: the hole between them is never asked for.
    let r = encoder.read().await.unwrap();
    assert_eq!(r.counts, COUNTS);
    let check = encoder.check().await.unwrap();
    assert!(check.ends_with("(1193046 counts of 16777216)"), "{check}");
    let id = encoder.identify().await.unwrap();
    assert_eq!(id.model, "not reported (no register)");
    assert_eq!(id.firmware, "not reported (no register)");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_across_the_hole_names_its_register_range() {
    let Some(python) = pymodbus_python() else {
        return;
    };
    let server = Server::start(&python, "typed_encoder.py", &[&COUNTS.to_string()]);
    let link = ModbusLink::spawn(
        ModbusEndpoint::Tcp { addr: server.addr },
        ModbusLinkOptions::default(),
    );
    let timeout = Duration::from_secs(1);
    let across = ModbusRequest::ReadInput {
        address: 0x10,
        count: 9,
    };
    let err = link.read(11, across, timeout).await.unwrap_err();
    assert_eq!(
        err,
        LinkError::Exception {
            code: ExceptionCode::IllegalDataAddress,
            request: "read of input registers 0x0010..=0x0018".into()
        }
    );
    assert_eq!(
        err.to_string(),
        "Modbus exception 0x02 (illegal data address) in reply to the read of input \
         registers 0x0010..=0x0018"
    );
    // The link carries on after an exception.
    let position = ModbusRequest::ReadInput {
        address: 0x10,
        count: 2,
    };
    assert_eq!(
        link.read(11, position, timeout).await.unwrap(),
        [0x3456, 0x0012]
    );
}

/// The standalone simulator's device section with `motor_azimuth` on a CiA 402 drive at
/// `addr`, unit 1.
fn config_with_cia402_motor(addr: SocketAddr) -> DevicesConfig {
    let text = include_str!("../../config/sim-devices.toml")
        .replace("/tmp/diflux-sim/", "/nonexistent/diflux-pymodbus/")
        .replace(
            "[devices.motor_azimuth]\nrtu = { bus = \"rs485\", unit = 1 }",
            &format!(
                "[devices.motor_azimuth]\ntcp = {{ address = \"{addr}\", unit = 1 }}\n\
                 timeout_ms = 1000\npoll_ms = 20\nprofile = {{ name = \"cia402\" }}\n"
            ),
        );
    DevicesConfig::from_toml_section(&text).expect("valid configuration")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cia402_drive_moves_faults_and_is_reset() {
    let Some(python) = pymodbus_python() else {
        return;
    };
    let server = Server::start(&python, "cia402_drive.py", &[]);
    let d = connect(&config_with_cia402_motor(server.addr)).expect("devices start");
    let motor = &d.azimuth.motor;
    let timeout = Duration::from_secs(5);
    // Enable through the state machine, profile position, new set-point, target reached.
    let s = motor
        .move_to(std::f64::consts::FRAC_PI_2, timeout)
        .await
        .unwrap();
    assert!(s.in_position && !s.fault, "{s:?}");
    assert!((s.position - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert_eq!(s.status_word, 0x0427);
    assert!(
        motor
            .check()
            .await
            .unwrap()
            .starts_with("in position at 90.0000 deg")
    );
    // The drive faults on a target past its travel (4 000 000 counts, 312.5°).
    let err = motor
        .move_to(320f64.to_radians(), timeout)
        .await
        .unwrap_err();
    assert_eq!(
        err.kind,
        DeviceErrorKind::MotorFault {
            status_word: 0x0008,
            fault_code: 0x8611
        },
        "{err}"
    );
    assert_eq!(
        err.to_string(),
        "motor_azimuth: motor fault: status word 0x0008, fault code 0x8611"
    );
    // Fault reset, then the next move enables the drive again.
    motor.reset().await.unwrap();
    let s = motor.move_to(1.0, timeout).await.unwrap();
    assert!(s.in_position, "{s:?}");
    let want = f64::from(diflux_protocol::motor::angle_to_counts(1.0, 4_608_000)) / 4_608_000.0
        * std::f64::consts::TAU;
    assert!((s.position - want).abs() < 1e-12);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cia402_drive_quick_stopped_by_another_master_is_enabled_again() {
    let Some(python) = pymodbus_python() else {
        return;
    };
    let server = Server::start(&python, "cia402_drive.py", &[]);
    let config = config_with_cia402_motor(server.addr);
    let d = connect(&config).expect("devices start");
    let motor = &d.azimuth.motor;
    let timeout = Duration::from_secs(5);
    motor.move_to(1.0, timeout).await.unwrap();
    // A quick stop from elsewhere (the drive's panel, a second master): the drive ends in
    // switch on disabled, where it ignores a set-point.
    let panel = RawDevice::open(&config, "motor_azimuth").unwrap();
    let quick_stop = RawRequest::Modbus(ModbusRequest::WriteSingle {
        address: 0x6040,
        value: 0x0002,
    });
    let x = panel.exchange(quick_stop, None).await.unwrap();
    assert!(x.ok(), "{x}");
    assert_eq!(motor.state().await.unwrap().status_word & 0x004F, 0x0040);
    // The next move sees the drive is no longer enabled and runs `enable` again.
    let s = motor.move_to(2.0, timeout).await.unwrap();
    assert!(s.in_position && !s.fault, "{s:?}");
    assert_eq!(s.status_word, 0x0427);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gateway_exceptions_name_the_likely_cause() {
    let Some(python) = pymodbus_python() else {
        return;
    };
    let server = Server::start(&python, "gateway.py", &[&COUNTS.to_string()]);
    let encoder_profile = "[devices.encoder_azimuth.profile]\n\
         position = { table = \"input\", address = 0x0010 }\n\
         position_type = \"i32\"\nword_order = \"low_first\"\n\
         status = { table = \"input\", address = 0x0018 }\n\
         counts_per_rev_readback = \"none\"\nmodel = \"none\"\nfirmware = \"none\"\n";
    let read_unit = |unit: u8| {
        let config = config_with_encoder(&format!(
            "[devices.encoder_azimuth]\ntcp = {{ address = \"{}\", unit = {unit} }}\n\
             timeout_ms = 1000\n{encoder_profile}",
            server.addr
        ));
        async move {
            let d = connect(&config).expect("devices start");
            d.azimuth.encoder.read().await
        }
    };
    assert_eq!(read_unit(11).await.unwrap().counts, COUNTS);
    // A wrong unit id behind the gateway.
    let err = read_unit(9).await.unwrap_err();
    assert!(
        matches!(
            &err.kind,
            DeviceErrorKind::Link(LinkError::Exception {
                code: ExceptionCode::GatewayTargetFailed,
                ..
            })
        ),
        "{err}"
    );
    assert_eq!(
        err.to_string(),
        "encoder_azimuth: Modbus exception 0x0b (gateway target device failed to respond: \
         usually a wrong unit id behind the gateway, or the device is unpowered or unwired) \
         in reply to the read of input registers 0x0010..=0x0011"
    );
    // A unit the gateway has no route to.
    let err = read_unit(2).await.unwrap_err();
    assert!(
        err.to_string().starts_with(
            "encoder_azimuth: Modbus exception 0x0a (gateway path unavailable: the gateway \
             has no route to this unit id"
        ),
        "{err}"
    );
}
