//! The simulator's endpoints answer exactly as docs/devices.md says, and its physics seen
//! through the protocols agrees with the model.

use std::time::Duration;

use crate::support::{Serial, Tcp, fast_config, start, variometer_lines};
use diflux_model::angles::{ARCSEC, DEG};
use diflux_model::instrument::{Pose, inclinometer_dips, sensor_output};
use diflux_protocol::DeviceProfiles;
use diflux_protocol::ascii::Identity;
use diflux_protocol::fluxgate::{FluxgateReading, FluxgateRequest};
use diflux_protocol::inclinometer::{self, TiltReading};
use diflux_protocol::mark::{self, MarkReading};
use diflux_protocol::modbus::Request;
use diflux_protocol::motor::MotorCommand;

const S: Duration = Duration::from_secs(3);

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// Moves a motor over RTU and waits until it has settled; returns after `in position`.
async fn move_axis(bus: &mut Serial, unit: u8, deg: f64) {
    let p = DeviceProfiles::default().motor;
    bus.rtu(unit, &p.write_target(p.angle_to_counts(deg * DEG)))
        .await
        .unwrap();
    bus.rtu(unit, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap();
    for _ in 0..400 {
        let w = bus.regs(unit, &p.status.read(1)).await[0];
        let s = p.decode_status(w);
        if !s.moving {
            assert!(s.in_position, "status {w:#06x}");
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("unit {unit} never stopped");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtu_bytes_match_the_documented_examples() {
    let (_dir, h) = start("rtu-bytes", fast_config()).await;
    let mut bus = Serial::open(&h.devices().rs485).unwrap();
    // docs/devices.md, encoder: counts per revolution.
    let r = Request::ReadInput {
        address: 3,
        count: 2,
    };
    assert_eq!(
        bus.rtu_raw(11, &r, S).await.unwrap(),
        hex("0B 04 04 01 00 00 00 50 78")
    );
    // Unmapped register: exception 0x02.
    let r = Request::ReadInput {
        address: 0x10,
        count: 1,
    };
    assert_eq!(bus.rtu_raw(11, &r, S).await.unwrap(), hex("0B 84 02 E2 C3"));
    // Motor: identity, and position/status/fault at start (0 counts, in position, homed).
    let r = Request::ReadInput {
        address: 0x100,
        count: 2,
    };
    assert_eq!(bus.regs(1, &r).await, vec![0x0A01, 0x0102]);
    let r = Request::ReadInput {
        address: 0,
        count: 4,
    };
    assert_eq!(bus.regs(2, &r).await, vec![0, 0, 0x0012, 0]);
    // Speed write echo, byte for byte.
    bus.write_all(&hex("01 06 00 02 03 E8 28 B4"))
        .await
        .unwrap();
    assert_eq!(
        bus.read_for(Duration::from_millis(300)).await,
        hex("01 06 00 02 03 E8 28 B4")
    );
    // Target write: the documented request and reply.
    bus.write_all(&hex("01 10 00 00 00 02 04 00 11 94 00 CD 6A"))
        .await
        .unwrap();
    assert_eq!(
        bus.read_for(Duration::from_millis(300)).await,
        hex("01 10 00 00 00 02 41 C8")
    );
    // A frame with a bad CRC and a frame for an absent unit get no reply.
    bus.write_all(&hex("0B 04 00 03 00 02 81 62"))
        .await
        .unwrap();
    assert!(bus.read_for(Duration::from_millis(200)).await.is_empty());
    let r = Request::ReadInput {
        address: 0,
        count: 2,
    };
    assert!(
        bus.rtu_raw(33, &r, Duration::from_millis(200))
            .await
            .is_none()
    );
    // An unsupported function: exception 0x01.
    let f = diflux_protocol::modbus::rtu_encode(11, &[0x2B, 0x0E, 0x01, 0x00]);
    bus.write_all(&f).await.unwrap();
    let raw = bus.read_for(Duration::from_millis(300)).await;
    assert_eq!(&raw[..3], &[0x0B, 0xAB, 0x01]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_answers_with_mbap_framing() {
    let (_dir, h) = start("tcp", fast_config()).await;
    let mut c = Tcp::connect(h.devices().tcp).await.unwrap();
    let r = Request::ReadInput {
        address: 3,
        count: 2,
    };
    assert_eq!(
        c.raw(11, &r, S).await.unwrap(),
        hex("00 01 00 00 00 07 0B 04 04 01 00 00 00")
    );
    let regs = c
        .req(
            12,
            &Request::ReadInput {
                address: 0,
                count: 3,
            },
        )
        .await
        .unwrap()
        .into_registers()
        .unwrap();
    assert_eq!(regs[2], 1, "valid");
    // A unit nobody serves: gateway exception 0x0B.
    let raw = c
        .raw(
            77,
            &Request::ReadInput {
                address: 0,
                count: 1,
            },
            S,
        )
        .await
        .unwrap();
    assert_eq!(&raw[7..], &[0x84, 0x0B]);
    // Motor holding registers read back what was written.
    let p = DeviceProfiles::default().motor;
    c.req(1, &p.write_target(123_456)).await.unwrap();
    let regs = c
        .req(
            1,
            &Request::ReadHolding {
                address: 0,
                count: 5,
            },
        )
        .await
        .unwrap()
        .into_registers()
        .unwrap();
    assert_eq!(p.decode_position(&regs[..2]).unwrap(), 123_456);
    assert_eq!(&regs[2..], &[1000, 500, 0]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fluxgate_encoders_and_inclinometer_agree_with_the_model() {
    let mut cfg = fast_config();
    cfg.field.diurnal_amplitude_nt = [0.0; 3];
    let (_dir, h) = start("physics", cfg).await;
    let d = h.devices();
    let mut bus = Serial::open(&d.rs485).unwrap();
    let mut flux = Serial::open(&d.fluxgate).unwrap();
    let mut tilt = Serial::open(&d.inclinometer).unwrap();
    let profiles = DeviceProfiles::default();
    let truth = h.truth();
    // Near the D1 position: sensor horizontal, magnetic east.
    let phi_true = (-5.0 + 90.0) * DEG;
    let enc_deg = (phi_true - truth.azimuth_zero()) / DEG;
    move_axis(&mut bus, 1, enc_deg.rem_euclid(360.0)).await;
    move_axis(&mut bus, 2, 0.0).await;
    let enc = &profiles.encoder;
    let az = enc
        .decode_position(&bus.regs(11, &enc.read_position()).await)
        .unwrap();
    let el = enc
        .decode_position(&bus.regs(12, &enc.read_position()).await)
        .unwrap();
    let line = flux
        .query(&FluxgateRequest::Average(10).encode(), S)
        .await
        .unwrap();
    let r = FluxgateReading::parse(&line, 10, &profiles.fluxgate)
        .unwrap()
        .checked(&profiles.fluxgate)
        .unwrap();
    let reading = truth.readings().pop().unwrap();
    // Reconstruct the pose from the encoder counts and the truth's zero offsets.
    let i = fast_config().instrument;
    let pose = Pose {
        phi: enc.counts_to_angle(az) + truth.azimuth_zero(),
        beta: enc.counts_to_angle(el) + truth.elevation_zero(),
        tilt_a: i.tilt_a_arcsec * ARCSEC,
        tilt_b: i.tilt_b_arcsec * ARCSEC,
    };
    let mid = 0.5 * (reading.t_start + reading.t_end);
    let errs = truth.errors_at(mid);
    let omega = truth.field_vector_at(mid);
    let model = truth.fluxgate_scale() * (sensor_output(&omega, &pose, &errs) - errs.offset_nt)
        + errs.offset_nt;
    // Encoder quantisation (0.077″) times H is below 0.02 nT; the reply has 3 decimals.
    assert!(
        (r.mean_nt - model).abs() < 0.03,
        "fluxgate {} model {model}",
        r.mean_nt
    );
    assert!(r.mean_nt.abs() < 200.0, "near the null: {}", r.mean_nt);
    assert_eq!(r.std_nt, 0.0);
    let line = tilt.query(&inclinometer::encode_query(), S).await.unwrap();
    let t = TiltReading::parse(&line, &profiles.inclinometer)
        .unwrap()
        .checked(&profiles.inclinometer)
        .unwrap();
    let (al, ac) = inclinometer_dips(pose.phi, pose.tilt_a, pose.tilt_b);
    let (ox, oy) = truth.inclinometer_offsets();
    assert!((t.x_arcsec - (al + ox) / ARCSEC).abs() < 0.01, "{t:?}");
    assert!((t.y_arcsec - (ac + oy) / ARCSEC).abs() < 0.01, "{t:?}");
    let id = Identity::parse(&tilt.query("$IDN?*7C\r\n", S).await.unwrap()).unwrap();
    assert_eq!(id.model, "DFX-TLT2");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mark_signal_peaks_on_the_mark_azimuth() {
    let (_dir, h) = start("mark", fast_config()).await;
    let d = h.devices();
    let mut bus = Serial::open(&d.rs485).unwrap();
    let mut det = Serial::open(&d.mark).unwrap();
    let p = DeviceProfiles::default().mark;
    let zero = h.truth().azimuth_zero() / DEG;
    let mark = h.truth().mark_azimuth() / DEG;
    let mut best = (0u16, 0.0);
    for k in -4..=4 {
        let off = f64::from(k) * 30.0 / 3600.0;
        move_axis(&mut bus, 1, (mark - zero + off).rem_euclid(360.0)).await;
        let r =
            MarkReading::parse(&det.query(&mark::encode_query(), S).await.unwrap(), &p).unwrap();
        if r.level > best.0 {
            best = (r.level, off);
        }
    }
    assert_eq!(best.1, 0.0, "peak at the mark");
    assert!(best.0 > 3400);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scalar_stream_lines_parse_and_carry_the_pier_difference() {
    let (_dir, h) = start("scalar", fast_config()).await;
    let mut s = Serial::open(&h.devices().scalar).unwrap();
    let p = DeviceProfiles::default().scalar;
    let stream = p.stream().unwrap();
    // The first line may be partial (opened mid-line); take the next complete ones.
    let _ = s.read_line(S).await;
    let mut last = None;
    for _ in 0..5 {
        let l = s.read_line(S).await.unwrap();
        let smp = stream.decode(&l).unwrap().checked(&p).unwrap();
        let truth = h.truth().scalar_at(smp.unix_ms as f64 / 1000.0);
        assert!(
            (smp.field_nt - truth).abs() < 0.006,
            "{} vs {truth}",
            smp.field_nt
        );
        let f_di = h.truth().field_at(smp.unix_ms as f64 / 1000.0).intensity;
        assert!((f_di - smp.field_nt - h.truth().pier_difference_nt()).abs() < 0.006);
        if let Some(prev) = last {
            assert_eq!(smp.unix_ms - prev, 1000);
        }
        last = Some(smp.unix_ms);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn iaga_files_are_well_formed_and_match_the_truth() {
    let mut cfg = fast_config();
    cfg.clock.speed = 200.0;
    let (_dir, h) = start("iaga", cfg).await;
    let path = h.devices().variometer_dir.join("sim20261212vsec.sec");
    let lines = variometer_lines(&path, 15 + 8 * 3600 + 31).await;
    let lines: Vec<&str> = lines.iter().map(String::as_str).collect();
    assert!(
        lines.iter().all(|l| l.len() == 72 && l.ends_with("\r\n")),
        "every line 70 + CR LF"
    );
    assert!(lines[..15].iter().all(|l| &l[69..70] == "|"));
    assert!(
        lines[14].starts_with("DATE       TIME         DOY     SIMH      SIME      SIMZ      SIMF")
    );
    // Backfilled from midnight to the start (08:00) and beyond, one line per second.
    let data = &lines[15..];
    assert!(data.len() > 8 * 3600 + 30, "{}", data.len());
    assert!(data[0].starts_with("2026-12-12 00:00:00.000 346"));
    assert!(data[28_800].starts_with("2026-12-12 08:00:00.000 346"));
    // Values are the noiseless record of the truth to the file's 0.01 nT.
    let l = data[28_800];
    let v: Vec<f64> = l[30..70]
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let t = 1_797_062_400.0;
    let r = h.truth().variometer_at(t);
    for k in 0..3 {
        assert!(
            (v[k] - r[k]).abs() <= 0.005 + 1e-9,
            "{k}: {} vs {}",
            v[k],
            r[k]
        );
    }
    assert!((v[3] - h.truth().scalar_at(t)).abs() <= 0.005 + 1e-9);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_observation_takes_instrument_minutes_in_real_seconds() {
    let mut cfg = fast_config();
    cfg.clock.speed = 200.0;
    let (_dir, h) = start("timing", cfg).await;
    let mut bus = Serial::open(&h.devices().rs485).unwrap();
    let t0 = h.clock().now_s();
    for (az, el) in [(85.0, 0.0), (265.0, 0.0), (265.0, 180.0), (85.0, 180.0)] {
        move_axis(&mut bus, 1, az).await;
        move_axis(&mut bus, 2, el).await;
    }
    let sim = h.clock().now_s() - t0;
    // Moves of 180° at 10°/s take > 19 s each on the instrument clock.
    assert!(sim > 40.0, "instrument time {sim}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_closes_connections_and_removes_links() {
    let (dir, h) = start("shutdown", fast_config()).await;
    let mut c = Tcp::connect(h.devices().tcp).await.unwrap();
    let r = Request::ReadInput {
        address: 3,
        count: 2,
    };
    assert!(c.req(11, &r).await.is_ok());
    let links = [
        h.devices().rs485.clone(),
        h.devices().fluxgate.clone(),
        h.devices().scalar.clone(),
    ];
    h.shutdown();
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(
        c.raw(11, &r, Duration::from_millis(300)).await.is_none(),
        "connection closed"
    );
    for l in links {
        assert!(!l.exists(), "{} removed", l.display());
    }
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    assert_eq!(truth["mark_azimuth_deg"], 7.965);
    assert!(truth["readings"].as_array().unwrap().is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_simulator_started_late_in_the_day_has_the_days_record_up_to_its_clock() {
    // A station's variometer records while difluxd is down: a simulator started (again) late
    // in the day must have the record up to its clock when it serves its devices, or the
    // first observation after the start finds it stale (the daemon's limit is 120 s).
    let mut cfg = fast_config();
    cfg.clock.speed = 10.0;
    cfg.clock.start = Some("2026-12-12T22:00:00Z".into());
    let (_dir, h) = start("late", cfg).await;
    let now = h.clock().now_s();
    let path = h.devices().variometer_dir.join("sim20261212vsec.sec");
    let text = std::fs::read_to_string(&path).expect("the day's file is there at the start");
    let data: Vec<&str> = text.lines().filter(|l| l.starts_with("2026-")).collect();
    assert!(data.len() >= 22 * 3600, "{} seconds", data.len());
    assert!(
        data[0].starts_with("2026-12-12 00:00:00.000"),
        "{}",
        data[0]
    );
    let last = data.last().unwrap();
    let (h_, m, s) = (&last[11..13], &last[14..16], &last[17..19]);
    let last_s = 1_797_033_600.0
        + h_.parse::<f64>().unwrap() * 3600.0
        + m.parse::<f64>().unwrap() * 60.0
        + s.parse::<f64>().unwrap();
    assert!(
        now - last_s < 60.0,
        "the newest second {last} is {:.0} s behind the clock",
        now - last_s
    );
    // The station task goes on from there, one line a second.
    let lines = variometer_lines(&path, 15 + data.len() + 20).await;
    let times: Vec<&str> = lines[15..].iter().map(|l| &l[..23]).collect();
    assert!(
        times.windows(2).all(|w| w[0] < w[1]),
        "seconds strictly increasing"
    );
    assert!(!path.with_extension("sec.part").exists());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_on_the_same_day_keeps_the_file_monotonic() {
    let mut cfg = fast_config();
    cfg.clock.speed = 200.0;
    let (dir, h) = start("restart", cfg.clone()).await;
    let path = h.devices().variometer_dir.join("sim20261212vsec.sec");
    let before = variometer_lines(&path, 15 + 8 * 3600).await.len();
    h.shutdown();
    let h = diflux_sim::Simulator::start(cfg, dir.path()).await.unwrap();
    // The restarted simulator appends the seconds after the last one the file holds.
    let lines = variometer_lines(&path, before + 30).await;
    assert_eq!(
        lines.iter().filter(|l| l.contains(" Format ")).count(),
        1,
        "one header"
    );
    let times: Vec<&str> = lines[15..].iter().map(|l| &l[..23]).collect();
    assert!(
        times.windows(2).all(|w| w[0] < w[1]),
        "seconds strictly increasing"
    );
    assert!(times.len() > 8 * 3600);
    h.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_simulator_speaks_an_overridden_profile() {
    let text = "[clock]\nspeed = 50.0\n[endpoints]\ntcp_port = 0\n\
                [profiles.motor]\ntarget_position = 0x10\nword_order = \"low_first\"\n\
                status = { table = \"holding\", address = 0x20 }\n\
                [profiles.encoder]\ncounts_per_rev = 8388608\n";
    let cfg = diflux_sim::SimConfig::from_toml(text).unwrap().noiseless();
    let (_dir, h) = start("override", cfg.clone()).await;
    let mut c = Tcp::connect(h.devices().tcp).await.unwrap();
    let p = &cfg.profiles.motor;
    // The documented default registers are no longer mapped where they were moved from.
    assert!(
        c.req(
            1,
            &Request::ReadInput {
                address: 2,
                count: 1
            }
        )
        .await
        .unwrap_err()
        .contains("illegal data address")
    );
    let target = p.angle_to_counts(90.0 * DEG);
    c.req(1, &p.write_target(target)).await.unwrap();
    let regs = c
        .req(
            1,
            &Request::ReadHolding {
                address: 0x10,
                count: 2,
            },
        )
        .await
        .unwrap()
        .into_registers()
        .unwrap();
    assert_eq!(regs, vec![0x9400, 0x0011], "low word first");
    c.req(1, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap();
    loop {
        let w = c
            .req(1, &p.status.read(1))
            .await
            .unwrap()
            .into_registers()
            .unwrap()[0];
        if !p.decode_status(w).moving {
            assert!(p.decode_status(w).in_position);
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let e = &cfg.profiles.encoder;
    let regs = c
        .req(11, &e.read_position())
        .await
        .unwrap()
        .into_registers()
        .unwrap();
    assert_eq!(
        e.decode_position(&regs).unwrap(),
        1 << 21,
        "90° of 2^23 counts"
    );
    let cpr = c
        .req(11, &e.counts_per_rev_readback.expect("mapped").read(2))
        .await
        .unwrap()
        .into_registers()
        .unwrap();
    assert_eq!(e.check_counts_per_rev(&cpr).unwrap(), 1 << 23);
}
