//! Normal operation over the RS-485 pseudo-terminal and Modbus TCP.

use std::time::Duration;

use diflux_devices::config::ModbusVia;
use diflux_devices::probe_devices;
use diflux_devices::traits::DeviceKind;

use crate::support::{self, sim_tests};

/// Where a move may land: the circle stops within ±10′ of the motor's count (the
/// simulator's stop scatter), and the encoder-to-motor offset the axis estimates from past
/// stops carries their scatter too, so up to twice that, plus margin. Radians.
const LANDING: f64 = 21.0 / 60.0 * std::f64::consts::PI / 180.0;

fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

async fn probe_over(via: ModbusVia) {
    let sim = support::start().await;
    let devices = sim.devices(via);
    let report = probe_devices(&devices).await;
    assert!(report.ok(), "{report}");
    assert_eq!(report.rows.len(), 8);
    let row = |name: &str| report.rows.iter().find(|r| r.device == name).unwrap();
    // Identities as docs/devices.md gives them for the simulator.
    assert_eq!(
        row("motor_azimuth").identity.as_ref().unwrap().model,
        "0x0a01"
    );
    assert_eq!(
        row("motor_azimuth").identity.as_ref().unwrap().firmware,
        "1.02"
    );
    assert_eq!(
        row("encoder_elevation").identity.as_ref().unwrap().model,
        "0x0e18"
    );
    assert_eq!(
        row("encoder_elevation").identity.as_ref().unwrap().firmware,
        "2.00"
    );
    assert_eq!(row("encoder_elevation").address, "unit 12");
    assert_eq!(
        row("inclinometer").identity.as_ref().unwrap().model,
        "DFX-TLT2"
    );
    assert_eq!(row("fluxgate").identity.as_ref().unwrap().model, "DFX-FGE1");
    assert_eq!(
        row("mark_detector").identity.as_ref().unwrap().model,
        "DFX-MRK1"
    );
    for r in &report.rows {
        if r.kind != DeviceKind::Scalar {
            assert!(r.round_trip.is_some(), "{} has no round trip", r.device);
        }
    }
    let table = report.to_string();
    for name in [
        "motor_elevation",
        "encoder_azimuth",
        "scalar",
        "all 8 devices ok",
    ] {
        assert!(table.contains(name), "{name} missing from\n{table}");
    }
    match via {
        ModbusVia::Rtu => assert!(table.contains(&sim.endpoints().rs485.display().to_string())),
        ModbusVia::Tcp => assert!(table.contains(&format!("tcp://{}", sim.endpoints().tcp))),
    }
}

sim_tests! {
    probe_reports_every_device_over_rtu => probe_over(ModbusVia::Rtu);
    probe_reports_every_device_over_tcp => probe_over(ModbusVia::Tcp);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn probe_from_config_validates_first() {
    let sim = support::start().await;
    let mut cfg = sim.config(ModbusVia::Rtu);
    let report = diflux_devices::probe(&cfg).await.unwrap();
    assert!(report.ok(), "{report}");
    cfg.encoder_azimuth.timeout_ms = 0;
    let err = diflux_devices::probe(&cfg).await.unwrap_err();
    assert!(
        err.to_string()
            .contains("devices.encoder_azimuth.timeout_ms: must be > 0"),
        "{err}"
    );
}

async fn axes_move(via: ModbusVia) {
    let sim = support::start().await;
    let d = sim.devices(via);
    for (axis, targets) in [
        (&d.azimuth, [1.0, 4.0, 0.2]),
        (&d.elevation, [0.1, 3.0, 1.5]),
    ] {
        for target in targets {
            let stop = axis.move_to(target).await.unwrap();
            assert!(stop.motor.in_position && !stop.motor.moving);
            let off = angle_diff(stop.encoder.angle, target);
            assert!(off.abs() < LANDING, "landed {off} rad from {target}");
            // The encoder resolves the landing to a count: 2^24 per turn.
            assert!(stop.encoder.counts < 1 << 24);
        }
    }
}

sim_tests! {
    axes_move_to_encoder_angles_over_rtu => axes_move(ModbusVia::Rtu);
    axes_move_to_encoder_angles_over_tcp => axes_move(ModbusVia::Tcp);
}

/// β = 0° (the mark, the upright D positions) is on the elevation controller's travel end:
/// the axis reaches it the short way from either side, whichever side of the end the
/// encoder's 0 falls on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_end_of_the_travel_is_reached_the_short_way_from_either_side() {
    use std::f64::consts::PI;
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    // From below π the axis stops on the end's lower side (count 0 up), from above on its upper.
    for (from, lower_side) in [(PI / 2.0, true), (3.0 * PI / 2.0, false)] {
        let start = d.elevation.move_to(from).await.unwrap();
        let end = d.elevation.move_to(0.0).await.unwrap();
        // The controller turns straight from one count to the other.
        let turned = (end.motor.position - start.motor.position).abs();
        assert!(
            (turned - PI / 2.0).abs() < 1f64.to_radians(),
            "from {}° turned {}°",
            from.to_degrees(),
            turned.to_degrees()
        );
        assert_eq!(end.motor.position < PI, lower_side, "{end:?}");
        let off = angle_diff(end.encoder.angle, 0.0);
        assert!(off.abs() < LANDING, "landed {off} rad from 0");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ascii_devices_and_scalar_stream() {
    let sim = support::start_ideal().await;
    let d = sim.devices(ModbusVia::Rtu);
    // Pointing north the sensor sees H and saturates; magnetic east (D1) is a null.
    assert_eq!(
        d.fluxgate.measure(5).await.unwrap_err().kind,
        diflux_devices::DeviceErrorKind::Saturated
    );
    d.elevation.move_to(0.0).await.unwrap();
    d.azimuth.move_to(93f64.to_radians()).await.unwrap();
    let tilt = d.inclinometer.read().await.unwrap();
    let range = 1800.0 / 206_264.806;
    assert!(tilt.along.abs() < range && tilt.across.abs() < range);
    assert!(tilt.temperature_c.is_some());
    let f = d.fluxgate.measure(20).await.unwrap();
    assert_eq!(f.samples, 20);
    // Within ±12′ of the null: |S| ≲ H·sin(12′) ≈ 100 nT, plus tilt and collimation terms.
    assert!(f.mean_nt.abs() < 300.0 && f.std_nt >= 0.0, "{f:?}");
    let m = d.mark_detector.as_ref().unwrap().read().await.unwrap();
    assert!((0.0..=1.0).contains(&m.level));
    let s = d.scalar.as_ref().unwrap();
    // Lines queued while the host was busy are instrument seconds old (the clock runs 100×,
    // a wall-clock stamp would fall behind it at once): the first line sent after this
    // instant must carry a stamp of the instrument clock between then and its arrival.
    let asked_ms = sim.handle().clock().now_ms();
    let mut r = s.next_reading(Duration::from_secs(1)).await.unwrap();
    for _ in 0..200 {
        if r.device_time_ms.unwrap() >= asked_ms - 1_000 {
            break;
        }
        r = s.next_reading(Duration::from_secs(1)).await.unwrap();
    }
    assert!((15_000.0..80_000.0).contains(&r.field_nt));
    let t = r.device_time_ms.unwrap();
    let now_ms = sim.handle().clock().now_ms();
    assert!(
        (asked_ms - 1_000..=now_ms + 1_000).contains(&t),
        "stamped {t}, instrument clock {asked_ms} before the line, {now_ms} after it"
    );
    let r2 = s.next_reading(Duration::from_secs(1)).await.unwrap();
    // One line per instrument second.
    assert!(r2.device_time_ms.unwrap() > t);
    // The latest reading is that one or a newer line.
    assert!(s.latest().unwrap().at >= r2.at);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_task_serialises_all_units_on_the_bus() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    let mut tasks = tokio::task::JoinSet::new();
    for _ in 0..10 {
        let (ea, ee) = (d.azimuth.encoder.clone(), d.elevation.encoder.clone());
        let (ma, me) = (d.azimuth.motor.clone(), d.elevation.motor.clone());
        tasks.spawn(async move {
            ea.read().await?;
            ee.read().await?;
            ma.state().await?;
            me.state().await.map(|_| ())
        });
    }
    for r in tasks.join_all().await {
        r.unwrap();
    }
    let links = d.modbus_links();
    assert_eq!(links.len(), 1, "one bus, one task");
    let stats = links[0].stats();
    use diflux_devices::transport::modbus::LinkStats;
    assert_eq!(LinkStats::get(&stats.requests), 40);
    assert_eq!(LinkStats::get(&stats.timeouts), 0);
    assert_eq!(LinkStats::get(&stats.opens), 1);
}

/// The commissioning flow of the README: the sample configuration for `difluxd sim`,
/// pointed at this test's simulator directory, probes clean.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sample_configuration_probes_the_simulator() {
    let sim = support::start().await;
    let text = include_str!("../../config/sim-devices.toml")
        .replace("/tmp/diflux-sim", &sim.dir.display().to_string())
        .replace(
            "time_scale = 1.0",
            &format!("time_scale = {:.1}", support::SPEED),
        );
    let cfg = diflux_devices::DevicesConfig::from_toml_section(&text).unwrap();
    let report = diflux_devices::probe(&cfg).await.unwrap();
    assert!(report.ok(), "{report}");
    assert_eq!(report.rows.len(), 8);
}

/// Probing with nothing behind the configured ports: every device fails, each row says
/// which port could not be opened and why.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn probe_without_a_simulator_names_every_missing_port() {
    let dir = std::env::temp_dir().join(format!("diflux-devices-none-{}", std::process::id()));
    let text = include_str!("../../config/sim-devices.toml")
        .replace("/tmp/diflux-sim", &dir.display().to_string());
    let cfg = diflux_devices::DevicesConfig::from_toml_section(&text).unwrap();
    let report = diflux_devices::probe(&cfg).await.unwrap();
    assert_eq!(report.failures().count(), 8, "{report}");
    let table = report.to_string();
    for (device, port) in [
        ("motor_azimuth", "rs485"),
        ("encoder_elevation", "rs485"),
        ("inclinometer", "inclinometer"),
        ("scalar", "scalar"),
    ] {
        let row = table.lines().find(|l| l.starts_with(device)).unwrap();
        let path = dir.join(port).display().to_string();
        assert!(row.contains(&format!("FAIL {path} unavailable")), "{row}");
        assert!(row.contains("No such file or directory"), "{row}");
    }
    assert!(table.ends_with("8 of 8 devices FAILED"), "{table}");
}

/// A station whose controllers keep the target elsewhere and swap the words of 32-bit
/// values: the simulator is configured to speak that profile, the drivers get the same
/// overrides through their configuration, and everything works as before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overridden_register_maps_work_end_to_end() {
    use diflux_protocol::modbus::{RegRef, WordOrder};
    let sim = support::start_with(|c| {
        c.profiles.motor.target_position = 0x0010;
        c.profiles.motor.word_order = WordOrder::LowFirst;
        c.profiles.motor.status = RegRef::holding(0x0020);
        c.profiles.encoder.word_order = WordOrder::LowFirst;
        c.profiles.encoder.counts_per_rev = 1 << 23;
    })
    .await;
    let cfg = sim.config(ModbusVia::Rtu);
    let r = cfg.resolve().unwrap();
    assert_eq!(r.motor_azimuth.1.target.address, 0x0010);
    assert_eq!(r.encoder_elevation.1.counts_per_rev, 1 << 23);
    let d = diflux_devices::connect(&cfg).unwrap();
    let stop = d.azimuth.move_to(2.0).await.unwrap();
    assert!(angle_diff(stop.encoder.angle, 2.0).abs() < LANDING);
    assert!(stop.encoder.counts < 1 << 23);
    assert!(probe_devices(&d).await.ok());
    // Ports are opened exclusively: a second set of drivers is refused while `d` holds them.
    let again = diflux_devices::probe(&cfg).await.unwrap();
    assert_eq!(again.failures().count(), 8, "{again}");
    assert!(
        again
            .to_string()
            .contains("in use by another program or driver"),
        "{again}"
    );
    drop(d);
    // The default profile against this simulator: the encoder's counts-per-revolution
    // readback disagrees, and the probe says so (once `d`'s tasks have released the ports).
    let mut wrong = sim.config(ModbusVia::Rtu);
    wrong.encoder_azimuth.profile = toml::Table::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    let report = loop {
        let report = diflux_devices::probe(&wrong).await.unwrap();
        if report.failures().count() <= 1 || tokio::time::Instant::now() > deadline {
            break report;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let failed: Vec<&str> = report.failures().map(|r| r.device.as_str()).collect();
    assert_eq!(failed, ["encoder_azimuth"], "{report}");
    assert!(
        report.to_string().contains("counts per revolution"),
        "{report}"
    );
}

/// A scalar magnetometer of another make, described in its profile: the field first, an ISO
/// date and time with a `T`, the quality tagged, an XOR checksum, one sample every 2 s.
const DESCRIBED_SCALAR: &str = r#"
interval_s = 2.0
[line]
framing = { checksum = "xor_hex", checksum_separator = "*", terminator = "\r\n" }
stream = { reply = '^F=(?P<field>[0-9]+\.[0-9]{3}) (?P<time>\S+) Q=(?P<quality>[0-9]+)$', reply_format = "F={field:.3} {time} Q={quality}" }
[line.fields]
time = { number = "datetime", format = "%Y-%m-%dT%H:%M:%S.%2f" }
quality = { number = "integer" }
"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_described_scalar_stream_is_served_and_read_in_its_own_layout() {
    let profile: diflux_protocol::scalar::ScalarProfile = toml::from_str(DESCRIBED_SCALAR).unwrap();
    let sim = support::start_with(|c| c.profiles.scalar = profile.clone()).await;
    let stream = profile.stream().unwrap();
    let d = sim.devices(ModbusVia::Rtu);
    let s = d.scalar.as_ref().unwrap();
    assert_eq!(s.identify().await.unwrap().model, "described stream");
    // The first line read may be a fragment of one sent before the port was open.
    let mut first = s.next_reading(Duration::from_secs(2)).await;
    for _ in 0..3 {
        if first.is_ok() {
            break;
        }
        first = s.next_reading(Duration::from_secs(2)).await;
    }
    let first = first.unwrap();
    let second = s.next_reading(Duration::from_secs(2)).await.unwrap();
    let (t1, t2) = (
        first.device_time_ms.unwrap(),
        second.device_time_ms.unwrap(),
    );
    // One sample every interval_s (a host too busy for the 100× clock loses some).
    assert!(t2 > t1 && (t2 - t1) % 2_000 == 0, "{t1} then {t2}");
    let truth = sim.handle().truth().scalar_at(t2 as f64 / 1000.0);
    // 0.01 nT noise, written to 1 pT.
    assert!(
        (second.field_nt - truth).abs() < 0.06,
        "{second:?} vs {truth}"
    );
    drop(d);
    // The bytes on the line are the described layout, and the raw listen decodes them.
    let raw = diflux_devices::RawDevice::open(&sim.config(ModbusVia::Rtu), "scalar").unwrap();
    let x = raw
        .exchange(
            diflux_devices::RawRequest::Listen,
            Some(Duration::from_secs(2)),
        )
        .await
        .unwrap();
    assert_eq!(x.error, None, "{x:?}");
    let text = String::from_utf8_lossy(&x.received).to_string();
    assert!(
        text.starts_with("F=") && text.contains('T') && text.contains(" Q=99*"),
        "{text}"
    );
    let sample = stream.decode(&x.received).unwrap();
    assert_eq!(
        stream.encode(&sample).unwrap(),
        x.received,
        "written as described"
    );
    let decoded: Vec<String> = x.decoded.iter().map(|d| d.label()).collect();
    assert_eq!(decoded, ["time", "field", "quality"]);
    // The built-in GSM-90 layout is not what this magnetometer sends.
    let builtin = diflux_protocol::scalar::ScalarProfile::default()
        .stream()
        .unwrap();
    assert!(builtin.decode(&x.received).is_err());
}
