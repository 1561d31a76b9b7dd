//! Every fault the simulator injects: detected, reported with the device's name, and
//! recovered from where recovery is possible.

use std::time::Duration;

use diflux_devices::config::ModbusVia;
use diflux_devices::transport::modbus::{DEFAULT_REPEATS, LinkStats};
use diflux_devices::{DeviceError, DeviceErrorKind, LinkError, probe_devices};
use diflux_protocol::ExceptionCode;
use diflux_sim::{AxisId, DeviceId, LinkFault, Port};

use crate::support::{self, eventually, failure, sim_tests};

const RECOVERY: Duration = Duration::from_secs(3);

/// A Modbus link repeats a request whose reply was lost, garbled or late; a fault of this
/// many replies in a row reaches the caller.
const PAST_REPEATS: Option<u32> = Some(1 + DEFAULT_REPEATS);

/// The repeats counter of a line device's link.
fn line_repeats(d: &diflux_devices::Devices, name: &str) -> u64 {
    d.line_link(name)
        .unwrap_or_else(|| panic!("{name} is a line device"))
        .stats()
        .repeats
        .load(std::sync::atomic::Ordering::Relaxed)
}

#[track_caller]
fn named(err: &DeviceError, device: &str) {
    assert_eq!(err.device, device, "{err}");
    assert!(err.to_string().starts_with(&format!("{device}: ")), "{err}");
}

#[track_caller]
fn is_timeout(err: &DeviceError) {
    assert!(
        matches!(err.kind, DeviceErrorKind::Link(LinkError::Timeout(_))),
        "{err}"
    );
}

async fn no_reply(via: ModbusVia) {
    let sim = support::start().await;
    let d = sim.devices(via);
    let before = d.azimuth.encoder.read().await.unwrap();
    // One lost reply is repeated and never seen by the caller.
    sim.faults()
        .link(DeviceId::EncoderAzimuth, LinkFault::NoReply, Some(1));
    assert_eq!(
        d.azimuth.encoder.read().await.unwrap().counts,
        before.counts
    );
    sim.faults()
        .link(DeviceId::EncoderAzimuth, LinkFault::NoReply, PAST_REPEATS);
    let err = d.azimuth.encoder.read().await.unwrap_err();
    named(&err, "encoder_azimuth");
    is_timeout(&err);
    // The other units of the bus and the encoder itself answer again at once.
    d.azimuth.motor.state().await.unwrap();
    assert_eq!(
        d.azimuth.encoder.read().await.unwrap().counts,
        before.counts
    );
}

sim_tests! {
    no_reply_rtu => no_reply(ModbusVia::Rtu);
    no_reply_tcp => no_reply(ModbusVia::Tcp);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_reply_ascii() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    // One lost reply is repeated after the line's quiet window, unseen by the caller.
    sim.faults()
        .link(DeviceId::Inclinometer, LinkFault::NoReply, Some(1));
    d.inclinometer.read().await.unwrap();
    assert_eq!(line_repeats(&d, "inclinometer"), 1);
    sim.faults()
        .link(DeviceId::Inclinometer, LinkFault::NoReply, PAST_REPEATS);
    let err = d.inclinometer.read().await.unwrap_err();
    named(&err, "inclinometer");
    is_timeout(&err);
    assert_eq!(
        line_repeats(&d, "inclinometer"),
        1 + u64::from(DEFAULT_REPEATS)
    );
    d.inclinometer.read().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn late_rtu_reply_is_not_taken_for_the_next_answer() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    let before = d.azimuth.encoder.read().await.unwrap();
    // The encoder answers 150 ms after the driver's timeout has expired.
    sim.faults().link(
        DeviceId::EncoderAzimuth,
        LinkFault::LateReply(Duration::from_millis(support::MODBUS_TIMEOUT_MS + 150)),
        PAST_REPEATS,
    );
    let err = d.azimuth.encoder.read().await.unwrap_err();
    named(&err, "encoder_azimuth");
    is_timeout(&err);
    // Had the late reply stayed on the line, it would be taken for this answer (same unit
    // function, length) or rejected as a mismatch by the next unit's request.
    let m = d.azimuth.motor.state().await.unwrap();
    assert!(m.in_position);
    assert_eq!(
        d.azimuth.encoder.read().await.unwrap().counts,
        before.counts
    );
    let stats = d.modbus_links()[0].stats();
    assert!(
        LinkStats::get(&stats.drained_bytes) > 0,
        "late reply not seen"
    );
    assert!(LinkStats::get(&stats.resyncs) >= 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn late_ascii_reply_is_not_taken_for_the_next_answer() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    sim.faults().link(
        DeviceId::Inclinometer,
        LinkFault::LateReply(Duration::from_millis(support::ASCII_TIMEOUT_MS + 200)),
        PAST_REPEATS,
    );
    let err = d.inclinometer.identify().await.unwrap_err();
    named(&err, "inclinometer");
    is_timeout(&err);
    // The late `$IDN` lines must not answer the `$TLT?` query (that would be a mismatch).
    d.inclinometer.read().await.unwrap();
    // One late reply: the repeat, sent after the late one is discarded, is answered.
    sim.faults().link(
        DeviceId::Inclinometer,
        LinkFault::LateReply(Duration::from_millis(support::ASCII_TIMEOUT_MS + 200)),
        Some(1),
    );
    assert!(
        d.inclinometer
            .identify()
            .await
            .unwrap()
            .model
            .starts_with("DFX-TLT")
    );
}

/// Garbage may be silence, a malformed frame, a broken connection or happen to look like a
/// frame that fails its checks; a reply with a bad CRC must be reported as exactly that.
async fn garbled_modbus(via: ModbusVia, fault: LinkFault) {
    let sim = support::start().await;
    let d = sim.devices(via);
    let bad_crc = fault == LinkFault::BadChecksum;
    sim.faults()
        .link(DeviceId::MotorAzimuth, fault, PAST_REPEATS);
    let err = d.azimuth.motor.state().await.unwrap_err();
    named(&err, "motor_azimuth");
    let reported = match &err.kind {
        DeviceErrorKind::Link(LinkError::BadCrc { .. }) => true,
        DeviceErrorKind::Link(
            LinkError::Timeout(_)
            | LinkError::Malformed(_)
            | LinkError::Lost { .. }
            | LinkError::WrongUnit { .. }
            | LinkError::Mismatch { .. },
        ) => !bad_crc,
        _ => false,
    };
    assert!(reported, "{err}");
    let s = eventually(RECOVERY, || d.azimuth.motor.state())
        .await
        .unwrap();
    assert!(s.in_position);
    d.elevation.encoder.read().await.unwrap();
}

sim_tests! {
    garbage_rtu => garbled_modbus(ModbusVia::Rtu, LinkFault::Garbage);
    garbage_tcp => garbled_modbus(ModbusVia::Tcp, LinkFault::Garbage);
    bad_crc_rtu => garbled_modbus(ModbusVia::Rtu, LinkFault::BadChecksum);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_ascii() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    let mark = d.mark_detector.as_ref().unwrap();
    sim.faults()
        .link(DeviceId::Mark, LinkFault::Garbage, Some(1));
    mark.read().await.unwrap();
    sim.faults()
        .link(DeviceId::Mark, LinkFault::Garbage, PAST_REPEATS);
    let err = mark.read().await.unwrap_err();
    named(&err, "mark_detector");
    assert!(
        matches!(
            err.kind,
            DeviceErrorKind::BadReply(_)
                | DeviceErrorKind::Link(LinkError::Timeout(_) | LinkError::Malformed(_))
        ),
        "{err}"
    );
    eventually(RECOVERY, || mark.read()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_checksum_ascii() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    // One garbled reply: sent again after the line is quiet, invisible to the caller.
    sim.faults()
        .link(DeviceId::Inclinometer, LinkFault::BadChecksum, Some(1));
    d.inclinometer.read().await.unwrap();
    assert_eq!(line_repeats(&d, "inclinometer"), 1);
    // Garbled past the repeats: reported as the last try's error, counted once.
    sim.faults()
        .link(DeviceId::Inclinometer, LinkFault::BadChecksum, PAST_REPEATS);
    let err = d.inclinometer.read().await.unwrap_err();
    named(&err, "inclinometer");
    assert!(
        matches!(
            err.kind,
            DeviceErrorKind::BadReply(diflux_protocol::ProtocolError::BadChecksum { .. })
        ),
        "{err}"
    );
    d.inclinometer.read().await.unwrap();
}

async fn exceptions(via: ModbusVia) {
    let sim = support::start().await;
    let d = sim.devices(via);
    for code in [
        ExceptionCode::IllegalDataAddress,
        ExceptionCode::ServerDeviceBusy,
        ExceptionCode::ServerDeviceFailure,
    ] {
        // A busy device is asked again; a refusal or a failure is final.
        let replies = if code == ExceptionCode::ServerDeviceBusy {
            PAST_REPEATS
        } else {
            Some(1)
        };
        sim.faults().link(
            DeviceId::EncoderElevation,
            LinkFault::Exception(code),
            replies,
        );
        let err = d.elevation.encoder.read().await.unwrap_err();
        named(&err, "encoder_elevation");
        // The position and status registers, read together.
        assert_eq!(
            err.kind,
            DeviceErrorKind::Link(LinkError::Exception {
                code,
                request: "read of input registers 0x0000..=0x0002".into()
            }),
            "{err}"
        );
        d.elevation.encoder.read().await.unwrap();
    }
}

sim_tests! {
    exception_codes_rtu => exceptions(ModbusVia::Rtu);
    exception_codes_tcp => exceptions(ModbusVia::Tcp);
}

async fn modbus_port_comes_back(via: ModbusVia, port: Port) {
    let sim = support::start().await;
    let d = sim.devices(via);
    d.azimuth.motor.state().await.unwrap();
    sim.faults().disappear(port);
    let err = failure(RECOVERY, || d.azimuth.motor.state()).await;
    named(&err, "motor_azimuth");
    assert!(
        matches!(
            err.kind,
            DeviceErrorKind::Link(
                LinkError::Lost { .. } | LinkError::Unavailable { .. } | LinkError::Timeout(_)
            )
        ),
        "{err}"
    );
    // While it is gone, calls fail fast with the port named.
    let err = eventually(RECOVERY, || async {
        match d.azimuth.motor.state().await {
            Err(e) if matches!(e.kind, DeviceErrorKind::Link(LinkError::Unavailable { .. })) => {
                Ok(e)
            }
            Err(e) => Err(e),
            Ok(_) => Err(DeviceError::new(
                "-",
                DeviceErrorKind::InvalidArgument("answered".into()),
            )),
        }
    })
    .await
    .unwrap();
    let endpoint = d.modbus_links()[0].endpoint().to_string();
    assert!(err.to_string().contains(&endpoint), "{err}");
    sim.faults().reappear(port);
    eventually(RECOVERY, || d.azimuth.motor.state())
        .await
        .unwrap();
    d.elevation.encoder.read().await.unwrap();
    assert!(LinkStats::get(&d.modbus_links()[0].stats().opens) >= 2);
}

sim_tests! {
    rs485_bus_disappears_and_comes_back => modbus_port_comes_back(ModbusVia::Rtu, Port::Rs485);
    tcp_server_disappears_and_comes_back => modbus_port_comes_back(ModbusVia::Tcp, Port::Tcp);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ascii_line_disappears_and_comes_back() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    d.inclinometer.read().await.unwrap();
    sim.faults().disappear(Port::Inclinometer);
    let err = failure(RECOVERY, || d.inclinometer.read()).await;
    named(&err, "inclinometer");
    sim.faults().reappear(Port::Inclinometer);
    eventually(RECOVERY, || d.inclinometer.read())
        .await
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scalar_stream_disappears_and_comes_back() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    let s = d.scalar.as_ref().unwrap();
    s.next_reading(Duration::from_secs(1)).await.unwrap();
    sim.faults().disappear(Port::Scalar);
    // A stream that stopped is a timeout (or the lost port) for the next reading.
    let err = failure(RECOVERY, || s.next_reading(Duration::from_millis(100))).await;
    named(&err, "scalar");
    sim.faults().reappear(Port::Scalar);
    eventually(RECOVERY, || s.next_reading(Duration::from_millis(200)))
        .await
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motor_stall_is_reported_and_reset() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    sim.faults().motor_stall(AxisId::Azimuth);
    let err = d.azimuth.move_to(3.0).await.unwrap_err();
    named(&err, "motor_azimuth");
    assert!(
        matches!(err.kind, DeviceErrorKind::MotorStall { .. }),
        "{err}"
    );
    let err = d.azimuth.motor.check().await.unwrap_err();
    assert!(
        matches!(err.kind, DeviceErrorKind::MotorStall { .. }),
        "{err}"
    );
    d.azimuth.motor.reset().await.unwrap();
    d.azimuth.move_to(3.0).await.unwrap();
    d.azimuth.motor.check().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn motor_fault_refuses_moves_until_reset() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    sim.faults().motor_fault(AxisId::Elevation);
    let err = d.elevation.motor.check().await.unwrap_err();
    named(&err, "motor_elevation");
    assert!(
        matches!(
            err.kind,
            DeviceErrorKind::MotorFault {
                status_word,
                fault_code: 2
            } if status_word & 0x0004 != 0
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("status word 0x00")
            && err.to_string().ends_with("fault code 0x0002"),
        "{err}"
    );
    let err = d.elevation.move_to(1.0).await.unwrap_err();
    named(&err, "motor_elevation");
    assert!(
        matches!(
            &err.kind,
            DeviceErrorKind::Link(LinkError::Exception {
                code: ExceptionCode::ServerDeviceFailure,
                request
            }) if request.starts_with("write of holding register")
        ),
        "{err}"
    );
    d.elevation.motor.reset().await.unwrap();
    d.elevation.move_to(1.0).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stuck_encoder_is_caught_by_the_axis() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    d.azimuth.move_to(1.0).await.unwrap();
    sim.faults().encoder_stuck(AxisId::Azimuth, true);
    let err = d.azimuth.move_to(4.0).await.unwrap_err();
    named(&err, "encoder_azimuth");
    assert!(
        matches!(err.kind, DeviceErrorKind::EncoderStuck { .. }),
        "{err}"
    );
    sim.faults().encoder_stuck(AxisId::Azimuth, false);
    // Released, the count leaps to where the axis is: faster than the axis can turn, so the
    // first reading is rejected as a jump, and the next one (consistent with it) accepted.
    let err = d.azimuth.encoder.read().await.unwrap_err();
    named(&err, "encoder_azimuth");
    assert!(
        matches!(&err.kind, DeviceErrorKind::Implausible(why) if why.contains("jumped")),
        "{err}"
    );
    d.azimuth.encoder.read().await.unwrap();
    d.azimuth.move_to(2.5).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fluxgate_saturation_is_an_error() {
    let sim = support::start_ideal().await;
    let d = sim.devices(ModbusVia::Rtu);
    d.elevation.move_to(0.0).await.unwrap();
    d.azimuth.move_to(93f64.to_radians()).await.unwrap();
    d.fluxgate.measure(10).await.unwrap();
    sim.faults().fluxgate_saturation(true);
    let err = d.fluxgate.measure(10).await.unwrap_err();
    named(&err, "fluxgate");
    assert_eq!(err.kind, DeviceErrorKind::Saturated);
    sim.faults().fluxgate_saturation(false);
    d.fluxgate.measure(10).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn inclinometer_out_of_range_is_an_error() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    sim.faults().inclinometer_out_of_range(true);
    let err = d.inclinometer.read().await.unwrap_err();
    named(&err, "inclinometer");
    assert_eq!(err.kind, DeviceErrorKind::OutOfRange);
    sim.faults().inclinometer_out_of_range(false);
    d.inclinometer.read().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn probe_names_the_failing_device() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    sim.faults()
        .link(DeviceId::Fluxgate, LinkFault::NoReply, None);
    let report = probe_devices(&d).await;
    assert!(!report.ok());
    let failed: Vec<&str> = report.failures().map(|r| r.device.as_str()).collect();
    assert_eq!(failed, ["fluxgate"], "{report}");
    let table = report.to_string();
    let row = table.lines().find(|l| l.starts_with("fluxgate")).unwrap();
    assert!(row.contains("FAIL no reply within"), "{table}");
    assert!(table.ends_with("1 of 8 devices FAILED"), "{table}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scalar_stream_that_stops_is_a_timeout() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    let s = d.scalar.as_ref().unwrap();
    s.next_reading(Duration::from_secs(1)).await.unwrap();
    sim.faults()
        .link(DeviceId::Scalar, LinkFault::NoReply, None);
    // Lines already on their way may still arrive; then the stream is silent.
    let err = failure(RECOVERY, || s.next_reading(Duration::from_millis(100))).await;
    named(&err, "scalar");
    is_timeout(&err);
    sim.faults().clear_link(DeviceId::Scalar);
    s.next_reading(Duration::from_secs(1)).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fluxgate_average_is_never_repeated_its_identity_is() {
    let sim = support::start().await;
    let d = sim.devices(ModbusVia::Rtu);
    // The station times a reading by the call: a repeated average would be the samples of a
    // later window, so a lost one fails that reading.
    sim.faults()
        .link(DeviceId::Fluxgate, LinkFault::BadChecksum, Some(1));
    let err = d.fluxgate.measure(5).await.unwrap_err();
    named(&err, "fluxgate");
    assert!(matches!(err.kind, DeviceErrorKind::BadReply(_)), "{err}");
    assert_eq!(line_repeats(&d, "fluxgate"), 0);
    sim.faults()
        .link(DeviceId::Fluxgate, LinkFault::BadChecksum, Some(1));
    d.fluxgate.identify().await.unwrap();
    assert_eq!(line_repeats(&d, "fluxgate"), 1);
}
