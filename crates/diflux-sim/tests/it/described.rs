//! A station's own device descriptions served by the simulator: a SCPI voltmeter on the
//! fluxgate's pseudo-terminal and on its raw socket, a float32 Modbus inclinometer, a CiA 402
//! drive, and an encoder map with a hole, each answering as its description says.

use std::time::Duration;

use crate::support::{Serial, Tcp, fast_config, start};
use diflux_protocol::drive::{DriveDescription, cia402_registers as r};
use diflux_protocol::encoder::EncoderProfile;
use diflux_protocol::inclinometer::TiltRegisters;
use diflux_protocol::modbus::{RegRef, Request, WordOrder};
use diflux_protocol::regmap::{Quantity, StatusBit, ValueType};
use diflux_protocol::scpi::ScpiVoltmeter;
use diflux_sim::config::StationDevices;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};

const S: Duration = Duration::from_secs(3);

fn described() -> diflux_sim::SimConfig {
    let mut cfg = fast_config();
    let mut d = cfg.description();
    d.motors = [DriveDescription::cia402(), DriveDescription::cia402()];
    let encoder = EncoderProfile {
        position: RegRef::input(0x10),
        position_type: ValueType::I32,
        word_order: WordOrder::LowFirst,
        status: RegRef::input(0x18),
        bit_valid: 15,
        valid_active_low: true,
        counts_per_rev_readback: None,
        model: None,
        firmware: None,
        ..EncoderProfile::default()
    };
    d.encoders = [encoder.clone(), encoder];
    d.inclinometer.registers = Some(TiltRegisters {
        x: Quantity {
            scale: 3600.0,
            ..Quantity::new(RegRef::input(0), ValueType::F32)
        },
        y: Quantity {
            scale: 3600.0,
            ..Quantity::new(RegRef::input(2), ValueType::F32)
        },
        temperature: None,
        status: Some(RegRef::input(6)),
        x_out_of_range: Some(StatusBit::high(0)),
        y_out_of_range: Some(StatusBit::high(1)),
        fault: None,
        model: None,
        firmware: None,
    });
    d.units.inclinometer = Some(21);
    let voltmeter = ScpiVoltmeter::default();
    d.fluxgate.sample_rate_hz = voltmeter.sample_rate_hz();
    d.fluxgate.range_nt = voltmeter.range_v * voltmeter.scale_nt_per_v;
    d.voltmeter = Some(voltmeter);
    cfg.station = Some(StationDevices {
        description: d,
        section: toml::Table::new(),
    });
    cfg
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_voltmeter_answers_on_its_pseudo_terminal_and_its_socket() {
    let (_dir, h) = start("scpi", described()).await;
    let t = h.devices();
    let mut pty = Serial::open(&t.fluxgate).unwrap();
    let idn = pty.query("*IDN?\n", S).await.expect("an identity");
    assert_eq!(
        idn,
        format!("{}\n", diflux_sim::scpi::IDENTITY).into_bytes()
    );
    let addr = t.scpi.expect("the voltmeter's socket");
    let mut socket = BufReader::new(tokio::net::TcpStream::connect(addr).await.unwrap());
    // Configuration commands have no reply; the error queue answers for them.
    for command in ["*RST", "CONF:VOLT:DC 10", "VOLT:DC:NPLC 1", "SAMP:COUN 4"] {
        send(&mut socket, command).await;
    }
    assert_eq!(ask(&mut socket, "SYST:ERR?").await, "+0,\"No error\"\n");
    let values = ask(&mut socket, "READ?").await;
    let volts: Vec<f64> = values
        .trim()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(volts.len(), 4, "{values}");
    let reading = h
        .truth()
        .readings()
        .last()
        .cloned()
        .expect("the reading's truth");
    let mean = volts.iter().sum::<f64>() / 4.0;
    // 100 nT per volt, or the overload value beyond the range.
    if reading.true_mean_nt.abs() < 900.0 {
        assert!(
            (mean * 100.0 - reading.true_mean_nt).abs() < 1e-3,
            "{mean} V"
        );
    } else {
        assert!(volts.iter().all(|v| *v == diflux_protocol::scpi::OVERLOAD));
    }
    send(&mut socket, "SAMP:COUN 0").await;
    assert_eq!(
        ask(&mut socket, "SYST:ERR?").await,
        "-222,\"Data out of range\"\n"
    );
}

type Socket = BufReader<tokio::net::TcpStream>;

async fn send(socket: &mut Socket, command: &str) {
    let line = format!("{command}\n");
    socket.get_mut().write_all(line.as_bytes()).await.unwrap();
}

async fn ask(socket: &mut Socket, query: &str) -> String {
    send(socket, query).await;
    let mut reply = String::new();
    tokio::time::timeout(S, socket.read_line(&mut reply))
        .await
        .expect("a reply in time")
        .unwrap();
    reply
}

async fn statusword(tcp: &mut Tcp) -> u16 {
    tcp.req(1, &RegRef::holding(r::STATUSWORD).read(1))
        .await
        .unwrap()
        .into_registers()
        .unwrap()[0]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn described_modbus_devices_answer_by_their_maps() {
    let (_dir, h) = start("described-modbus", described()).await;
    let mut bus = Serial::open(&h.devices().rs485).unwrap();
    // The inclinometer's float32 registers: arcsec / 3600, well inside ±0.5°.
    let regs = bus
        .regs(
            21,
            &Request::ReadInput {
                address: 0,
                count: 2,
            },
        )
        .await;
    let x = f32::from_bits((u32::from(regs[0]) << 16) | u32::from(regs[1]));
    assert!(x.abs() < 0.5 && x != 0.0, "{x}");
    // The encoder: position and status two reads apart, the hole refused.
    let hole = bus
        .rtu(
            11,
            &Request::ReadInput {
                address: 0x10,
                count: 9,
            },
        )
        .await
        .unwrap_err();
    assert!(hole.contains("illegal data address"), "{hole}");
    let status = bus
        .regs(
            11,
            &Request::ReadInput {
                address: 0x18,
                count: 1,
            },
        )
        .await;
    assert_eq!(status, [0], "valid while bit 15 is clear");
    // The CiA 402 drive starts in switch on disabled and follows its controlword.
    let mut tcp = Tcp::connect(h.devices().tcp).await.unwrap();
    assert_eq!(statusword(&mut tcp).await & 0x006F, 0x0040);
    for (value, state) in [(0x0006, 0x0021), (0x0007, 0x0023), (0x000F, 0x0027)] {
        tcp.req(
            1,
            &Request::WriteSingle {
                address: r::CONTROLWORD,
                value,
            },
        )
        .await
        .unwrap();
        assert_eq!(statusword(&mut tcp).await & 0x006F, state);
    }
}
