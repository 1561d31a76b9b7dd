//! A Modbus master nobody here wrote (Debian's `mbpoll`, on libmodbus) reads and writes the
//! simulator's registers over TCP and RTU, checked against docs/devices.md. The test fails
//! when `mbpoll` is missing: `apt-get install mbpoll`.

use std::path::Path;
use std::process::Command;

use crate::support::{Serial, Tcp, fast_config, start};
use diflux_protocol::DeviceProfiles;
use diflux_protocol::modbus::Request;
use diflux_protocol::motor::MotorCommand;

/// Runs mbpoll once and returns the values it printed, in order.
fn mbpoll(args: &[&str]) -> Vec<i64> {
    let out = Command::new("mbpoll")
        .args(["-1", "-0", "-o", "2"])
        .args(args)
        .output()
        .expect("mbpoll is required for this test (Debian package mbpoll)");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "mbpoll {args:?} failed: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text.lines()
        .filter(|l| l.starts_with('['))
        .map(|l| l.split(':').nth(1).unwrap().trim().parse().unwrap())
        .collect()
}

async fn blocking(args: Vec<String>) -> Vec<i64> {
    tokio::task::spawn_blocking(move || {
        mbpoll(&args.iter().map(String::as_str).collect::<Vec<_>>())
    })
    .await
    .unwrap()
}

/// Options, then the host, then values to write (mbpoll's argument order).
fn tcp_args(port: u16, unit: u8, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "-m",
        "tcp",
        "-p",
        &port.to_string(),
        "-a",
        &unit.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (opts, writes) = split_writes(extra);
    v.extend(opts);
    v.push("127.0.0.1".into());
    v.extend(writes);
    v
}

/// Splits trailing write values (plain numbers not following an option) from options.
fn split_writes(extra: &[&str]) -> (Vec<String>, Vec<String>) {
    let is_value =
        |i: usize| extra[i].parse::<i64>().is_ok() && (i == 0 || !extra[i - 1].starts_with('-'));
    let first_write = (0..extra.len())
        .find(|&i| is_value(i))
        .unwrap_or(extra.len());
    (
        extra[..first_write].iter().map(|s| s.to_string()).collect(),
        extra[first_write..].iter().map(|s| s.to_string()).collect(),
    )
}

fn rtu_args(dev: &Path, unit: u8, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "-m",
        "rtu",
        "-b",
        "19200",
        "-P",
        "even",
        "-a",
        &unit.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (opts, writes) = split_writes(extra);
    v.extend(opts);
    v.push(dev.display().to_string());
    v.extend(writes);
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mbpoll_reads_and_writes_over_tcp() {
    let (_dir, h) = start("mbpoll-tcp", fast_config()).await;
    let port = h.devices().tcp.port();
    // Encoder: position, status (valid), counts per revolution 2^24 = 0x0100_0000.
    assert_eq!(
        blocking(tcp_args(port, 11, &["-t", "3", "-r", "2", "-c", "3"])).await,
        vec![1, 256, 0]
    );
    assert_eq!(
        blocking(tcp_args(port, 11, &["-t", "3:int", "-B", "-r", "3"])).await,
        vec![16_777_216]
    );
    // Motor identity.
    assert_eq!(
        blocking(tcp_args(port, 1, &["-t", "3", "-r", "256", "-c", "2"])).await,
        vec![0x0A01, 0x0102]
    );
    // mbpoll writes the target (32-bit, high word first) and the speed; our client reads them.
    blocking(tcp_args(
        port,
        1,
        &["-t", "4:int", "-B", "-r", "0", "1152000"],
    ))
    .await;
    blocking(tcp_args(port, 1, &["-t", "4", "-r", "2", "1500"])).await;
    let mut c = Tcp::connect(h.devices().tcp).await.unwrap();
    let regs = c
        .req(
            1,
            &Request::ReadHolding {
                address: 0,
                count: 3,
            },
        )
        .await
        .unwrap()
        .into_registers()
        .unwrap();
    assert_eq!(regs, vec![0x0011, 0x9400, 1500]);
    // Move there; mbpoll reads the actual position as a 32-bit integer.
    let p = DeviceProfiles::default().motor;
    c.req(1, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap();
    for _ in 0..300 {
        let s = c
            .req(1, &p.status.read(1))
            .await
            .unwrap()
            .into_registers()
            .unwrap()[0];
        if !p.decode_status(s).moving {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    assert_eq!(
        blocking(tcp_args(port, 1, &["-t", "3:int", "-B", "-r", "0"])).await,
        vec![1_152_000]
    );
    assert_eq!(
        blocking(tcp_args(port, 1, &["-t", "3", "-r", "2"])).await,
        vec![0x0012],
        "in position, homed"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mbpoll_reads_and_writes_over_rtu() {
    let (_dir, h) = start("mbpoll-rtu", fast_config()).await;
    let dev = h.devices().rs485.clone();
    assert_eq!(
        blocking(rtu_args(&dev, 12, &["-t", "3", "-r", "3", "-c", "2"])).await,
        vec![256, 0]
    );
    assert_eq!(
        blocking(rtu_args(&dev, 2, &["-t", "3", "-r", "0", "-c", "4"])).await,
        vec![0, 0, 0x0012, 0]
    );
    blocking(rtu_args(&dev, 2, &["-t", "4", "-r", "3", "250"])).await;
    let mut bus = Serial::open(&dev).unwrap();
    assert_eq!(
        bus.regs(
            2,
            &Request::ReadHolding {
                address: 3,
                count: 1
            }
        )
        .await,
        vec![250]
    );
}
