//! The simulator's registers read with Debian's mbpoll, a Modbus master nobody here wrote,
//! over Modbus TCP and over the RS-485 pseudo-terminal (RTU), checked against the register
//! maps of `docs/devices.md`. mbpoll must be installed (`apt-get install mbpoll`): without it
//! these tests fail.

use std::collections::BTreeMap;
use std::process::Command;

use crate::support;

/// Runs mbpoll once with `args`; returns (success, stdout + stderr).
async fn mbpoll(args: Vec<String>) -> (bool, String) {
    tokio::task::spawn_blocking(move || {
        let out = Command::new("mbpoll")
            .args(&args)
            .output()
            .unwrap_or_else(|e| {
                panic!("mbpoll cannot be run ({e}): install it with `apt-get install mbpoll`")
            });
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), text)
    })
    .await
    .expect("mbpoll task")
}

/// The `[ref]: value` lines of mbpoll's output, as register contents (mbpoll prints
/// values above 32767 as `37888 (-27648)`).
fn values(out: &str) -> BTreeMap<u16, i64> {
    out.lines()
        .filter_map(|l| {
            let l = l.trim();
            let rest = l.strip_prefix('[')?;
            let (r, v) = rest.split_once("]:")?;
            let v: i64 = v.split_whitespace().next()?.parse().ok()?;
            Some((r.trim().parse().ok()?, v & 0xFFFF))
        })
        .collect()
}

/// Where mbpoll reaches the simulator's Modbus units.
#[derive(Clone, Copy)]
enum Via<'a> {
    Tcp(u16),
    Rtu(&'a str),
}

/// Reads `count` registers of `table` (3 input, 4 holding) from zero-based `start` of `unit`.
async fn read(via: Via<'_>, unit: u8, table: u8, start: u16, count: u16) -> (bool, String) {
    let mut args: Vec<String> = match via {
        Via::Tcp(port) => vec!["-m".into(), "tcp".into(), "-p".into(), port.to_string()],
        // Even parity: the bus default of docs/devices.md (a pty ignores it, mbpoll sets it).
        Via::Rtu(_) => [
            "-m", "rtu", "-b", "19200", "-P", "even", "-d", "8", "-s", "1",
        ]
        .map(String::from)
        .to_vec(),
    };
    args.extend([
        "-a".to_string(),
        unit.to_string(),
        "-t".into(),
        table.to_string(),
        "-0".into(),
        "-r".into(),
        start.to_string(),
        "-c".into(),
        count.to_string(),
        "-1".into(),
        "-o".into(),
        "1".into(),
    ]);
    args.push(match via {
        Via::Tcp(_) => "127.0.0.1".into(),
        Via::Rtu(path) => path.into(),
    });
    mbpoll(args).await
}

/// Turns the azimuth motor to 90° with the drivers (over TCP, so that they do not share the
/// pseudo-terminal with mbpoll) and closes them again.
async fn azimuth_motor_to_90_degrees(sim: &support::Sim) {
    let d = sim.devices(diflux_devices::config::ModbusVia::Tcp);
    let s = d
        .azimuth
        .motor
        .move_to(
            std::f64::consts::FRAC_PI_2,
            std::time::Duration::from_secs(3),
        )
        .await
        .unwrap();
    assert!(s.in_position);
}

async fn registers_match_the_documentation(via: Via<'_>) {
    // Motor, unit 1, holding 0x0000-0x0001: target 90° = 1 152 000 = 0x0011_9400, high word
    // first; input 0x0000-0x0003: actual position (2), status, fault code.
    let (ok, out) = read(via, 1, 4, 0, 2).await;
    assert!(ok, "{out}");
    assert_eq!(
        values(&out),
        BTreeMap::from([(0, 0x0011), (1, 0x9400)]),
        "{out}"
    );
    let (ok, out) = read(via, 1, 3, 0, 4).await;
    assert!(ok, "{out}");
    let v = values(&out);
    assert_eq!(v.len(), 4, "{out}");
    assert_eq!((v[&0] << 16) | v[&1], 1_152_000, "{out}");
    // In position (bit 1) and homed (bit 4), no fault: 0x0012.
    assert_eq!(v[&2], 0x12, "{out}");
    assert_eq!(v[&3], 0, "{out}");
    // Motor identity 0x0100-0x0101: model 0x0A01, firmware 1.02.
    let (ok, out) = read(via, 1, 3, 0x100, 2).await;
    assert!(ok, "{out}");
    assert_eq!(
        values(&out),
        BTreeMap::from([(0x100, 0x0A01), (0x101, 0x0102)]),
        "{out}"
    );
    // Motor holding registers: speed 1000 (10 °/s) and acceleration 500 (5 °/s²) by default.
    let (ok, out) = read(via, 2, 4, 2, 2).await;
    assert!(ok, "{out}");
    assert_eq!(values(&out), BTreeMap::from([(2, 1000), (3, 500)]), "{out}");
    // Encoder, unit 11: position (2, u32 < 2^24), status valid, counts per revolution 2^24.
    let (ok, out) = read(via, 11, 3, 0, 5).await;
    assert!(ok, "{out}");
    let v = values(&out);
    assert_eq!(v.len(), 5, "{out}");
    let counts = (v[&0] << 16) | v[&1];
    assert!((0..1 << 24).contains(&counts), "{out}");
    assert_eq!(v[&2] & 0b11, 0b01, "valid, no error: {out}");
    assert_eq!((v[&3], v[&4]), (0x0100, 0x0000), "{out}");
    // Encoder identity: model 0x0E18, firmware 2.00.
    let (ok, out) = read(via, 12, 3, 0x100, 2).await;
    assert!(ok, "{out}");
    assert_eq!(
        values(&out),
        BTreeMap::from([(0x100, 0x0E18), (0x101, 0x0200)]),
        "{out}"
    );
    // An unmapped register is exception 0x02, which mbpoll reports as an illegal address.
    let (ok, out) = read(via, 11, 3, 0x10, 1).await;
    assert!(values(&out).is_empty(), "{out}");
    assert!(
        out.to_lowercase().contains("illegal data address"),
        "ok={ok}: {out}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mbpoll_reads_the_documented_registers_over_tcp() {
    let sim = support::start().await;
    azimuth_motor_to_90_degrees(&sim).await;
    registers_match_the_documentation(Via::Tcp(sim.endpoints().tcp.port())).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mbpoll_reads_the_documented_registers_over_rtu() {
    let sim = support::start().await;
    azimuth_motor_to_90_degrees(&sim).await;
    let bus = sim.endpoints().rs485;
    registers_match_the_documentation(Via::Rtu(bus.to_str().expect("utf-8 path"))).await;
}
