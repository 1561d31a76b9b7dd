//! The RTU link and the encoder driver against an independent Modbus RTU server that
//! misbehaves on purpose (`tests/peers/rtu_misbehaving.py`, standard-library Python written
//! from the Modbus serial line specification and `docs/devices.md` only) on a
//! pseudo-terminal: late replies (2.5× and 5× the timeout), a stale reply on the line before
//! the port is opened, a bad CRC, a reply from another unit, with another function or byte
//! count, exceptions 0x0A, 0x0B and 0x06, and silence. Each is checked against what
//! `docs/devices.md` promises ("The late-reply guard (RTU)", "Repeated requests", "Errors"),
//! once repeated transparently and once reported.
//!
//! The peer needs only `python3`, as the other line peers do.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use diflux_devices::config::DevicesConfig;
use diflux_devices::transport::SerialSettings;
use diflux_devices::transport::modbus::{
    LinkStats, ModbusEndpoint, ModbusLink, ModbusLinkOptions, ModbusRequest,
};
use diflux_devices::{DeviceErrorKind, LinkError, connect};
use diflux_protocol::ExceptionCode;

/// The timeout of every request below, unless a test says otherwise.
const TIMEOUT: Duration = Duration::from_millis(100);

/// The plain unit the peer serves: register `a` holds `0xB000 + a`.
const UNIT: u8 = 11;
/// A second plain unit: register `a` holds `0xC000 + a`.
const OTHER: u8 = 12;

/// The peer process, killed when dropped.
struct Peer {
    child: Child,
    path: PathBuf,
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts the peer with `args` and waits for the path of its pseudo-terminal.
fn peer(args: &[&str]) -> Peer {
    let script = format!(
        "{}/../../tests/peers/rtu_misbehaving.py",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut child = Command::new("python3")
        .arg(&script)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("python3 {script}: {e} (scripts/test.sh installs python3)"));
    let mut first = String::new();
    BufReader::new(child.stdout.take().expect("piped"))
        .read_line(&mut first)
        .expect("peer's first line");
    let path = first
        .trim()
        .strip_prefix("PTY ")
        .unwrap_or_else(|| panic!("rtu_misbehaving.py printed {first:?}, expected PTY …"))
        .into();
    Peer { child, path }
}

/// The two plain units with a script of misbehaviours.
fn units_with(script: &str) -> Peer {
    peer(&["--unit", "11", "--unit", "12", "--script", script])
}

fn link(peer: &Peer, options: ModbusLinkOptions) -> ModbusLink {
    ModbusLink::spawn(
        ModbusEndpoint::Rtu {
            port: peer.path.clone(),
            settings: SerialSettings::default(),
        },
        options,
    )
}

fn no_repeats() -> ModbusLinkOptions {
    ModbusLinkOptions {
        repeats: 0,
        ..ModbusLinkOptions::default()
    }
}

fn read(address: u16, count: u16) -> ModbusRequest {
    ModbusRequest::ReadInput { address, count }
}

/// What a plain unit holds from `address` on.
fn held(unit: u8, address: u16, count: u16) -> Vec<u16> {
    (address..address + count)
        .map(|a| (u16::from(unit) * 0x1000).wrapping_add(a))
        .collect()
}

fn count(counter: &std::sync::atomic::AtomicU64) -> u64 {
    LinkStats::get(counter)
}

#[tokio::test]
async fn a_reply_2_5_timeouts_late_is_drained_by_the_default_window() {
    // Repeated: the late reply is discarded and the repeat answered.
    let p = units_with("1=late:250");
    let l = link(&p, ModbusLinkOptions::default());
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );
    let s = l.stats();
    assert_eq!(
        (count(&s.requests), count(&s.timeouts), count(&s.repeats)),
        (2, 1, 1)
    );
    // The whole late reply (unit, function, byte count, 4 data bytes, CRC) was drained.
    assert_eq!(count(&s.drained_bytes), 9);

    // Not repeated: the timeout is reported, and the late reply is not the next answer.
    let p = units_with("1=late:250");
    let l = link(&p, no_repeats());
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(err, LinkError::Timeout(TIMEOUT));
    assert_eq!(err.to_string(), "no reply within 100 ms");
    assert_eq!(
        l.read(UNIT, read(0x20, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x20, 2)
    );
    assert_eq!(count(&l.stats().drained_bytes), 9);
}

#[tokio::test]
async fn a_reply_5_timeouts_late_is_drained_by_a_configured_window() {
    let p = units_with("1=late:500");
    let l = link(
        &p,
        ModbusLinkOptions {
            late_reply_quiet: Some(Duration::from_millis(600)),
            repeats: 0,
            ..ModbusLinkOptions::default()
        },
    );
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(err, LinkError::Timeout(TIMEOUT));
    assert_eq!(
        l.read(UNIT, read(0x20, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x20, 2)
    );
    assert_eq!(count(&l.stats().drained_bytes), 9);
}

#[tokio::test]
async fn a_reply_5_timeouts_late_past_the_default_window_is_refused_by_length() {
    // The next request (one register, a long timeout) goes out while the late reply of the
    // first (two registers) is still to come: the late reply arrives inside its timeout.
    let p = units_with("1=late:500");
    let l = link(&p, no_repeats());
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(err, LinkError::Timeout(TIMEOUT));
    let err = l
        .read(UNIT, read(0x100, 1), Duration::from_secs(2))
        .await
        .unwrap_err();
    assert!(matches!(err, LinkError::Mismatch { .. }), "{err:?}");
    assert_eq!(
        err.to_string(),
        "reply does not answer the read of input register 0x0100: 4 data bytes for a read \
         of 1 register (needs 2)"
    );
    // The line is resynchronised: the next request gets its own answer.
    assert_eq!(
        l.read(UNIT, read(0x100, 1), TIMEOUT).await.unwrap(),
        held(UNIT, 0x100, 1)
    );
}

#[tokio::test]
async fn a_reply_5_timeouts_late_past_the_default_window_is_refused_by_unit() {
    // With repeats the first request is answered by its own repeat, the second (another
    // unit), which meets the late reply, by its repeat too.
    let p = units_with("1=late:500");
    let l = link(&p, no_repeats());
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(err, LinkError::Timeout(TIMEOUT));
    let err = l
        .read(OTHER, read(0x10, 2), Duration::from_secs(2))
        .await
        .unwrap_err();
    assert_eq!(
        err,
        LinkError::WrongUnit {
            expected: OTHER,
            got: UNIT
        }
    );
    assert_eq!(
        err.to_string(),
        "reply from unit 11 to a request for unit 12: two devices share a unit id, or a late \
         reply of unit 11 is still on the line"
    );

    let p = units_with("1=late:500");
    let l = link(&p, ModbusLinkOptions::default());
    // The first request times out twice (the late reply and the first repeat's answer come
    // together in the second window) and its second repeat is answered.
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );
    assert_eq!(
        l.read(OTHER, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(OTHER, 0x10, 2)
    );
    let s = l.stats();
    assert_eq!((count(&s.requests), count(&s.repeats)), (4, 2));
}

#[tokio::test]
async fn a_stale_reply_on_the_line_before_the_port_is_opened_is_discarded() {
    // The stale reply answers exactly the first request (unit 11, two registers at 0),
    // with 0xDEAD 0xBEEF.
    let p = peer(&["--unit", "11", "--stale-unit", "11"]);
    let l = link(&p, no_repeats());
    assert_eq!(
        l.read(UNIT, read(0, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0, 2)
    );
    assert_eq!(count(&l.stats().requests), 1);
}

#[tokio::test]
async fn a_bad_crc_is_reported_as_a_bad_crc() {
    let p = units_with("1=badcrc");
    let l = link(&p, no_repeats());
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    let computed = diflux_protocol::modbus::crc16(&[UNIT, 0x04, 4, 0xB0, 0x10, 0xB0, 0x11]);
    assert_eq!(
        err,
        LinkError::BadCrc {
            got: computed ^ 0xFFFF,
            computed
        }
    );
    assert_eq!(
        err.to_string(),
        format!(
            "reply with a bad CRC (frame carries {:#06x}, its content gives {computed:#06x}): \
             line noise, a wrong baud rate or parity, or two devices answering at once",
            computed ^ 0xFFFF
        )
    );
    assert_eq!(count(&l.stats().timeouts), 0);
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );

    // Repeated once, transparently.
    let p = units_with("1=badcrc");
    let l = link(&p, ModbusLinkOptions::default());
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );
    assert_eq!(count(&l.stats().repeats), 1);
}

#[tokio::test]
async fn a_reply_from_another_unit_function_or_length_is_reported_in_words() {
    let p = units_with("1=unit:12,2=function:3,3=bytecount,4=unit:12");
    let l = link(&p, no_repeats());
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(
        err.to_string(),
        "reply from unit 12 to a request for unit 11: two devices share a unit id, or a late \
         reply of unit 12 is still on the line"
    );
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert!(matches!(err, LinkError::Mismatch { .. }), "{err:?}");
    assert_eq!(
        err.to_string(),
        "reply does not answer the read of input registers 0x0010..=0x0011: function 0x03 in \
         reply to 0x04"
    );
    let err = l.read(UNIT, read(0x10, 1), TIMEOUT).await.unwrap_err();
    assert_eq!(
        err.to_string(),
        "reply does not answer the read of input register 0x0010: 4 data bytes for a read of \
         1 register (needs 2)"
    );
    assert_eq!(count(&l.stats().timeouts), 0);

    // Each repeated once, transparently.
    let p = units_with("1=unit:12,3=function:3,5=bytecount");
    let l = link(&p, ModbusLinkOptions::default());
    for _ in 0..3 {
        assert_eq!(
            l.read(UNIT, read(0x10, 1), TIMEOUT).await.unwrap(),
            held(UNIT, 0x10, 1)
        );
    }
    let s = l.stats();
    assert_eq!((count(&s.requests), count(&s.repeats)), (6, 3));
}

#[tokio::test]
async fn gateway_exceptions_are_named_and_0x0b_is_repeated() {
    let p = units_with("1=exception:0x0a,2-4=exception:0x0b,5=exception:0x0b");
    let l = link(&p, ModbusLinkOptions::default());
    // 0x0A is a refusal: not repeated.
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert!(
        matches!(
            err,
            LinkError::Exception {
                code: ExceptionCode::GatewayPathUnavailable,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "Modbus exception 0x0a (gateway path unavailable: the gateway has no route to this \
         unit id (check the gateway's routing table and the unit id)) in reply to the read of \
         input registers 0x0010..=0x0011"
    );
    assert_eq!(count(&l.stats().repeats), 0);
    // 0x0B on every try: reported after the two repeats.
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(
        err.to_string(),
        "Modbus exception 0x0b (gateway target device failed to respond: usually a wrong unit \
         id behind the gateway, or the device is unpowered or unwired) in reply to the read \
         of input registers 0x0010..=0x0011"
    );
    assert_eq!(
        (count(&l.stats().requests), count(&l.stats().repeats)),
        (4, 2)
    );
    // 0x0B once: repeated transparently.
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );
    assert_eq!(
        (count(&l.stats().requests), count(&l.stats().repeats)),
        (6, 3)
    );
}

#[tokio::test]
async fn a_busy_device_is_asked_again() {
    let p = units_with("1=exception:0x06");
    let l = link(&p, ModbusLinkOptions::default());
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );
    assert_eq!(count(&l.stats().repeats), 1);

    let p = units_with("1=exception:0x06");
    let l = link(&p, no_repeats());
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert!(
        matches!(
            err,
            LinkError::Exception {
                code: ExceptionCode::ServerDeviceBusy,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "Modbus exception 0x06 (server device busy) in reply to the read of input registers \
         0x0010..=0x0011"
    );
}

#[tokio::test]
async fn silence_is_repeated_then_reported_as_a_timeout() {
    let p = units_with("1=silent,3-5=silent");
    let l = link(&p, ModbusLinkOptions::default());
    assert_eq!(
        l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap(),
        held(UNIT, 0x10, 2)
    );
    let err = l.read(UNIT, read(0x10, 2), TIMEOUT).await.unwrap_err();
    assert_eq!(err, LinkError::Timeout(TIMEOUT));
    let s = l.stats();
    assert_eq!(
        (count(&s.requests), count(&s.timeouts), count(&s.repeats)),
        (5, 4, 3)
    );
    assert_eq!(count(&s.drained_bytes), 0);
}

/// The standalone simulator's device section with `encoder_azimuth` on the peer's
/// pseudo-terminal (its own bus), the other Modbus devices absent.
fn config_with_encoder_on(peer: &Peer, bus: &str) -> DevicesConfig {
    let text = include_str!("../../config/sim-devices.toml")
        .replace("/tmp/diflux-sim/", "/nonexistent/diflux-rtu-peer/")
        .replace(
            "[devices.encoder_azimuth]\nrtu = { bus = \"rs485\", unit = 11 }",
            &format!(
                "[devices.buses.peer]\nport = \"{}\"\n{bus}\n\
                 [devices.encoder_azimuth]\nrtu = {{ bus = \"peer\", unit = 11 }}\n\
                 timeout_ms = 100\n",
                peer.path.display()
            ),
        );
    DevicesConfig::from_toml_section(&text).expect("valid configuration")
}

#[tokio::test]
async fn the_encoder_driver_never_takes_a_late_reply_for_the_next_answer() {
    // 0x0080_0000 counts: 180°. The position read is answered 2.5 timeouts late; the
    // repeat is answered; the counts-per-revolution check then reads its own registers.
    let p = peer(&["--encoder", "11:0x800000", "--script", "1=late:250"]);
    let d = connect(&config_with_encoder_on(&p, "")).expect("devices start");
    let encoder = &d.azimuth.encoder;
    assert_eq!(encoder.read().await.unwrap().counts, 0x0080_0000);
    let check = encoder.check().await.unwrap();
    assert!(check.ends_with("(8388608 counts of 16777216)"), "{check}");

    // Without repeats the driver reports the timeout, and the identity read next is not
    // answered by the late position.
    let p = peer(&["--encoder", "11:0x800000", "--script", "1=late:250"]);
    let d = connect(&config_with_encoder_on(&p, "repeats = 0")).expect("devices start");
    let encoder = &d.azimuth.encoder;
    let err = encoder.read().await.unwrap_err();
    assert!(
        matches!(err.kind, DeviceErrorKind::Link(LinkError::Timeout(_))),
        "{err}"
    );
    let check = encoder.check().await.unwrap();
    assert!(check.ends_with("(8388608 counts of 16777216)"), "{check}");
}
