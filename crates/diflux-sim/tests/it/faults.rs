//! Every injected fault takes effect on the wire, and clearing it restores normal answers.

use std::time::{Duration, Instant};

use crate::support::{Serial, Tcp, fast_config, start};
use diflux_protocol::fluxgate::{FluxgateReading, FluxgateRequest};
use diflux_protocol::inclinometer::{self, TiltReading};
use diflux_protocol::modbus::{self, Request, Response};
use diflux_protocol::motor::MotorCommand;
use diflux_protocol::{DeviceProfiles, ExceptionCode, ProtocolError};
use diflux_sim::{AxisId, DeviceId, LinkFault, Port};

const S: Duration = Duration::from_secs(3);
const SHORT: Duration = Duration::from_millis(300);

fn read_cpr() -> Request {
    Request::ReadInput {
        address: 3,
        count: 2,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtu_link_faults() {
    let (_dir, h) = start("rtu-faults", fast_config()).await;
    let mut bus = Serial::open(&h.devices().rs485).unwrap();
    let f = h.faults();

    f.link(DeviceId::EncoderAzimuth, LinkFault::NoReply, Some(1));
    assert!(
        bus.rtu_raw(11, &read_cpr(), SHORT).await.is_none(),
        "no reply"
    );
    assert!(
        bus.rtu(11, &read_cpr()).await.is_ok(),
        "one-shot fault is spent"
    );
    // Other units on the bus are unaffected by a fault of one unit.
    f.link(DeviceId::EncoderAzimuth, LinkFault::NoReply, None);
    assert!(bus.rtu(12, &read_cpr()).await.is_ok());
    assert!(bus.rtu_raw(11, &read_cpr(), SHORT).await.is_none());
    f.clear_link(DeviceId::EncoderAzimuth);

    f.link(DeviceId::EncoderAzimuth, LinkFault::BadChecksum, Some(1));
    let raw = bus.rtu_raw(11, &read_cpr(), S).await.unwrap();
    assert!(matches!(
        modbus::rtu_decode(&raw),
        Err(ProtocolError::BadCrc { .. })
    ));

    f.link(
        DeviceId::EncoderAzimuth,
        LinkFault::Exception(ExceptionCode::ServerDeviceBusy),
        Some(1),
    );
    let e = bus.rtu(11, &read_cpr()).await.unwrap_err();
    assert!(e.contains("busy"), "{e}");

    f.link(DeviceId::EncoderAzimuth, LinkFault::Garbage, Some(1));
    let raw = bus.read_for(Duration::ZERO).await;
    assert!(raw.is_empty());
    bus.write_all(&modbus::rtu_encode(11, &read_cpr().encode()))
        .await
        .unwrap();
    let raw = bus.read_for(SHORT).await;
    assert!(!raw.is_empty());
    let ok = modbus::rtu_decode(&raw)
        .ok()
        .and_then(|(u, p)| Response::decode(&read_cpr(), p).ok().map(|r| (u, r)));
    assert!(
        ok.is_none(),
        "garbage must not decode as the answer: {raw:02X?}"
    );

    f.link(
        DeviceId::EncoderAzimuth,
        LinkFault::LateReply(Duration::from_millis(400)),
        Some(1),
    );
    let t = Instant::now();
    assert!(
        bus.rtu_raw(11, &read_cpr(), Duration::from_millis(200))
            .await
            .is_none(),
        "late"
    );
    // The late reply arrives afterwards: exactly what a driver must not take as the next answer.
    let late = bus.read_for(Duration::from_millis(600)).await;
    assert!(t.elapsed() >= Duration::from_millis(400));
    assert_eq!(
        late,
        modbus::rtu_encode(
            11,
            &Response::Registers {
                function: 4,
                values: vec![0x0100, 0]
            }
            .encode()
        )
    );
    assert!(bus.rtu(11, &read_cpr()).await.is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_link_faults_and_disappearance() {
    let (_dir, h) = start("tcp-faults", fast_config()).await;
    let addr = h.devices().tcp;
    let f = h.faults();
    let mut c = Tcp::connect(addr).await.unwrap();
    f.link(
        DeviceId::MotorAzimuth,
        LinkFault::Exception(ExceptionCode::IllegalDataAddress),
        Some(1),
    );
    let e = c
        .req(
            1,
            &Request::ReadInput {
                address: 2,
                count: 1,
            },
        )
        .await
        .unwrap_err();
    assert!(e.contains("illegal data address"), "{e}");
    f.link(DeviceId::MotorAzimuth, LinkFault::NoReply, Some(1));
    assert!(
        c.raw(
            1,
            &Request::ReadInput {
                address: 2,
                count: 1
            },
            SHORT
        )
        .await
        .is_none()
    );
    f.link(DeviceId::MotorAzimuth, LinkFault::BadChecksum, Some(1));
    let raw = c
        .raw(
            1,
            &Request::ReadInput {
                address: 2,
                count: 1,
            },
            SHORT,
        )
        .await;
    let good = raw
        .as_deref()
        .and_then(|r| modbus::tcp_decode(r).ok())
        .is_some_and(|(_, p)| p == [4, 2, 0, 0x12]);
    assert!(!good, "corrupted TCP reply: {raw:02X?}");

    f.disappear(Port::Tcp);
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(
        c.raw(
            1,
            &Request::ReadInput {
                address: 2,
                count: 1
            },
            SHORT
        )
        .await
        .is_none(),
        "connection closed"
    );
    assert!(Tcp::connect(addr).await.is_err(), "nobody listens");
    f.reappear(Port::Tcp);
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut c = Tcp::connect(addr).await.unwrap();
    assert!(
        c.req(
            1,
            &Request::ReadInput {
                address: 2,
                count: 1
            }
        )
        .await
        .is_ok()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_port_disappears_and_comes_back_under_the_same_link() {
    let (_dir, h) = start("pty-gone", fast_config()).await;
    let link = h.devices().inclinometer.clone();
    let mut s = Serial::open(&link).unwrap();
    assert!(s.query(&inclinometer::encode_query(), S).await.is_some());
    h.faults()
        .disappear_for(Port::Inclinometer, Duration::from_millis(300));
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(!link.exists(), "link removed while gone");
    assert!(
        s.query(&inclinometer::encode_query(), SHORT)
            .await
            .is_none(),
        "old port is dead"
    );
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert!(std::fs::read_link(&link).is_ok(), "link is back");
    let mut s = Serial::open(&link).unwrap();
    let line = s.query(&inclinometer::encode_query(), S).await.unwrap();
    assert!(TiltReading::parse(&line, &DeviceProfiles::default().inclinometer).is_ok());

    // The bus too.
    h.faults().disappear(Port::Rs485);
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(!h.devices().rs485.exists());
    h.faults().reappear(Port::Rs485);
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut bus = Serial::open(&h.devices().rs485).unwrap();
    assert!(bus.rtu(11, &read_cpr()).await.is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ascii_link_faults() {
    let (_dir, h) = start("ascii-faults", fast_config()).await;
    let mut s = Serial::open(&h.devices().inclinometer).unwrap();
    let p = DeviceProfiles::default().inclinometer;
    let f = h.faults();
    let q = inclinometer::encode_query();
    f.link(DeviceId::Inclinometer, LinkFault::BadChecksum, Some(1));
    let l = s.query(&q, S).await.unwrap();
    assert!(matches!(
        TiltReading::parse(&l, &p),
        Err(ProtocolError::BadChecksum { .. })
    ));
    f.link(DeviceId::Inclinometer, LinkFault::Garbage, Some(1));
    let l = s.query(&q, S).await.unwrap();
    assert!(TiltReading::parse(&l, &p).is_err(), "{l:02X?}");
    f.link(DeviceId::Inclinometer, LinkFault::NoReply, Some(1));
    assert!(s.query(&q, SHORT).await.is_none());
    f.link(
        DeviceId::Inclinometer,
        LinkFault::Exception(ExceptionCode::ServerDeviceFailure),
        Some(1),
    );
    let l = s.query(&q, S).await.unwrap();
    assert_eq!(
        TiltReading::parse(&l, &p),
        Err(ProtocolError::DeviceError { code: 4 })
    );
    f.link(
        DeviceId::Inclinometer,
        LinkFault::LateReply(Duration::from_millis(400)),
        Some(1),
    );
    assert!(s.query(&q, Duration::from_millis(200)).await.is_none());
    assert!(
        s.read_line(S).await.is_some(),
        "the late line still arrives"
    );
    assert!(TiltReading::parse(&s.query(&q, S).await.unwrap(), &p).is_ok());
    // Out of range.
    f.inclinometer_out_of_range(true);
    let r = TiltReading::parse(&s.query(&q, S).await.unwrap(), &p).unwrap();
    assert!(matches!(
        r.checked(&p),
        Err(ProtocolError::OutOfRange { .. })
    ));
    f.inclinometer_out_of_range(false);
    let r = TiltReading::parse(&s.query(&q, S).await.unwrap(), &p).unwrap();
    assert!(r.checked(&p).is_ok());
    // A garbled request gets $ERR.
    let l = s.query("$TLT?*00\r\n", S).await.unwrap();
    assert_eq!(
        TiltReading::parse(&l, &p),
        Err(ProtocolError::DeviceError { code: 5 })
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fluxgate_saturation_and_busy() {
    let (_dir, h) = start("flux-faults", fast_config()).await;
    let mut s = Serial::open(&h.devices().fluxgate).unwrap();
    let p = DeviceProfiles::default().fluxgate;
    h.faults().fluxgate_saturation(true);
    let r = FluxgateReading::parse(
        &s.query(&FluxgateRequest::Average(5).encode(), S)
            .await
            .unwrap(),
        5,
        &p,
    )
    .unwrap();
    assert!(r.saturated());
    assert!(r.checked(&p).is_err());
    h.faults().fluxgate_saturation(false);
    // A second request while averaging is answered busy, then the reading arrives.
    s.write_all(FluxgateRequest::Average(100).encode().as_bytes())
        .await
        .unwrap();
    s.write_all(FluxgateRequest::Average(5).encode().as_bytes())
        .await
        .unwrap();
    let busy = s.read_line(S).await.unwrap();
    assert_eq!(busy, b"$ERR,3*5A\r\n");
    let l = s.read_line(S).await.unwrap();
    assert_eq!(FluxgateReading::parse(&l, 100, &p).unwrap().samples, 100);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motor_stall_fault_and_stuck_encoder() {
    let (_dir, h) = start("motor-faults", fast_config()).await;
    let mut bus = Serial::open(&h.devices().rs485).unwrap();
    let p = DeviceProfiles::default().motor;
    let e = DeviceProfiles::default().encoder;
    let f = h.faults();

    f.motor_stall(AxisId::Azimuth);
    bus.rtu(1, &p.write_target(p.angle_to_counts(90f64.to_radians())))
        .await
        .unwrap();
    bus.rtu(1, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap();
    let mut stalled = false;
    for _ in 0..300 {
        let regs = bus
            .regs(
                1,
                &Request::ReadInput {
                    address: 0,
                    count: 4,
                },
            )
            .await;
        let st = p.decode_status(regs[2]);
        if !st.moving {
            assert!(st.stall && st.fault && !st.in_position, "{st:?}");
            assert_eq!(regs[3], 1, "fault code stall");
            stalled = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(stalled);
    let err = bus
        .rtu(1, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap_err();
    assert!(err.contains("server device failure"), "{err}");
    bus.rtu(1, &p.write_command(MotorCommand::Reset))
        .await
        .unwrap();
    assert!(
        !p.decode_status(bus.regs(1, &p.status.read(1)).await[0])
            .fault
    );

    f.motor_fault(AxisId::Elevation);
    let regs = bus
        .regs(
            2,
            &Request::ReadInput {
                address: 2,
                count: 2,
            },
        )
        .await;
    assert!(p.decode_status(regs[0]).fault);
    assert_eq!(regs[1], 2);

    // Stuck encoder: the motor moves, the count does not, the status stays valid.
    f.encoder_stuck(AxisId::Azimuth, true);
    let c0 = e
        .decode_position(&bus.regs(11, &e.read_position()).await)
        .unwrap();
    bus.rtu(1, &p.write_target(p.angle_to_counts(10f64.to_radians())))
        .await
        .unwrap();
    bus.rtu(1, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let c1 = e
        .decode_position(&bus.regs(11, &e.read_position()).await)
        .unwrap();
    assert_eq!(c0, c1);
    assert!(
        e.decode_status(bus.regs(11, &e.status.read(1)).await[0])
            .valid
    );
    f.encoder_stuck(AxisId::Azimuth, false);
    let c2 = e
        .decode_position(&bus.regs(11, &e.read_position()).await)
        .unwrap();
    assert_ne!(c2, c0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn variometer_gap_and_scalar_faults() {
    let mut cfg = fast_config();
    cfg.clock.speed = 100.0;
    cfg.variometer.backfill = false;
    let (_dir, h) = start("gap-faults", cfg).await;
    h.faults().variometer_gap(20.0);
    tokio::time::sleep(Duration::from_millis(500)).await;
    let text =
        std::fs::read_to_string(h.devices().variometer_dir.join("sim20261212vsec.sec")).unwrap();
    let data: Vec<&str> = text.lines().skip(15).collect();
    let missing = data
        .iter()
        .filter(|l| l[30..].split_whitespace().all(|v| v == "99999.00"))
        .count();
    assert!((18..=21).contains(&missing), "{missing} missing seconds");
    assert!(data.len() > missing + 10, "data resumes after the gap");
    assert!(!data.last().unwrap().contains("99999.00"));

    let mut s = Serial::open(&h.devices().scalar).unwrap();
    let p = DeviceProfiles::default().scalar;
    let stream = p.stream().unwrap();
    let _ = s.read_line(S).await;
    h.faults()
        .link(DeviceId::Scalar, LinkFault::BadChecksum, Some(1));
    // Lines already in the pseudo-terminal's buffer (at 100× the stream is fast, and a busy
    // host reads it late) come before the corrupted one: read on until it arrives.
    let mut seen_bad = false;
    for _ in 0..200 {
        let l = s.read_line(S).await.unwrap();
        if stream.decode(&l).is_err() {
            seen_bad = true;
            break;
        }
    }
    assert!(seen_bad, "a corrupted line is rejected");
    h.faults().link(DeviceId::Scalar, LinkFault::NoReply, None);
    let _ = s.read_for(Duration::from_millis(50)).await;
    assert!(
        s.read_line(Duration::from_millis(200)).await.is_none(),
        "stream stopped"
    );
    h.faults().clear_all();
    assert!(stream.decode(&s.read_line(S).await.unwrap()).is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_faults_arrive_at_their_rate_and_spare_the_rest() {
    let mut cfg = fast_config();
    cfg.variometer.backfill = false;
    // Ten link faults per instrument second, on random devices: the scalar magnetometer's
    // stream (one line per instrument second, 50 a second here) sees some of them.
    cfg.faults.link_faults_per_hour = 36_000.0;
    cfg.faults.max_replies = 1;
    let (_dir, h) = start("random-faults", cfg).await;
    let mut s = Serial::open(&h.devices().scalar).unwrap();
    let p = DeviceProfiles::default().scalar;
    let stream = p.stream().unwrap();
    let (mut good, mut bad) = (0, 0);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) && (good < 20 || bad < 2) {
        match s.read_line(SHORT).await {
            Some(l) if stream.decode(&l).is_ok() => good += 1,
            Some(_) => bad += 1,
            None => {}
        }
    }
    assert!(bad >= 2, "{bad} corrupted lines among {good} good ones");
    assert!(
        good >= 20,
        "{good} good lines: the faults last one reply each"
    );
}
