//! The commissioning probe: connect to every device, read identity and status, time the
//! round trip, and render the result as a table.

use std::fmt;
use std::sync::Arc;
use std::time::Duration;

use tokio::time::Instant;

use crate::config::{ConfigError, DevicesConfig};
use crate::devices::{Devices, connect};
use crate::error::DeviceError;
use crate::traits::{Device, DeviceKind, Identity};

/// The probe's finding for one device.
#[derive(Debug, Clone)]
pub struct ProbeRow {
    /// Configured name.
    pub device: String,
    /// Kind.
    pub kind: DeviceKind,
    /// Port path or TCP address.
    pub port: String,
    /// Unit id or "-".
    pub address: String,
    /// Identity, if it could be read.
    pub identity: Result<Identity, DeviceError>,
    /// Status summary, or the error that makes the device fail.
    pub status: Result<String, DeviceError>,
    /// Duration of one identity request and its reply (after the port is open), if it
    /// succeeded; none for a stream without requests.
    pub round_trip: Option<Duration>,
}

impl ProbeRow {
    /// Whether the device answered and reports no fault.
    pub fn ok(&self) -> bool {
        self.identity.is_ok() && self.status.is_ok()
    }
}

/// The probe's findings for every configured device.
#[derive(Debug, Clone)]
pub struct ProbeReport {
    /// One row per device, in configuration order.
    pub rows: Vec<ProbeRow>,
}

impl ProbeReport {
    /// Whether every device passed.
    pub fn ok(&self) -> bool {
        self.rows.iter().all(ProbeRow::ok)
    }

    /// Rows of devices that failed.
    pub fn failures(&self) -> impl Iterator<Item = &ProbeRow> {
        self.rows.iter().filter(|r| !r.ok())
    }
}

/// Probes every device of `config`; the configuration is validated first. Must run inside
/// a tokio runtime. Devices are probed concurrently (those on one bus take turns).
pub async fn probe(config: &DevicesConfig) -> Result<ProbeReport, ConfigError> {
    let devices = connect(config)?;
    Ok(probe_devices(&devices).await)
}

/// Probes an already connected set of devices: ports concurrently, the devices sharing a
/// port one after the other, so that each round trip is the device's own and not its wait
/// behind the others on the bus.
pub async fn probe_devices(devices: &Devices) -> ProbeReport {
    type Group = Vec<(usize, Arc<dyn Device>)>;
    let mut by_port: Vec<(String, Group)> = Vec::new();
    for (i, d) in devices.all().into_iter().enumerate() {
        let port = d.location().port;
        match by_port.iter_mut().find(|(p, _)| *p == port) {
            Some((_, group)) => group.push((i, d)),
            None => by_port.push((port, vec![(i, d)])),
        }
    }
    let mut tasks = tokio::task::JoinSet::new();
    for (_, group) in by_port {
        tasks.spawn(async move {
            let mut rows = Vec::with_capacity(group.len());
            for (i, d) in group {
                rows.push((i, probe_one(d).await));
            }
            rows
        });
    }
    let mut rows: Vec<(usize, ProbeRow)> = tasks.join_all().await.into_iter().flatten().collect();
    rows.sort_by_key(|(i, _)| *i);
    ProbeReport {
        rows: rows.into_iter().map(|(_, r)| r).collect(),
    }
}

async fn probe_one(d: Arc<dyn Device>) -> ProbeRow {
    let loc = d.location();
    let identity = d.identify().await;
    // Timed on a second request: the first one may include opening the port.
    let round_trip = if identity.is_ok() && d.kind() != DeviceKind::Scalar {
        let t0 = Instant::now();
        d.identify().await.ok().map(|_| t0.elapsed())
    } else {
        None
    };
    let status = d.check().await;
    ProbeRow {
        device: d.name().to_string(),
        kind: d.kind(),
        port: loc.port,
        address: loc.address,
        identity,
        status,
        round_trip,
    }
}

/// Strips the device name the error already starts with (the table has a device column).
fn error_text(device: &str, e: &DeviceError) -> String {
    let s = e.to_string();
    s.strip_prefix(&format!("{device}: "))
        .map(str::to_string)
        .unwrap_or(s)
}

impl fmt::Display for ProbeReport {
    /// The table: device, port, address, status, round trip, identity.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let header = [
            "device",
            "port",
            "address",
            "status",
            "round trip",
            "identity",
        ];
        let rows: Vec<[String; 6]> = self
            .rows
            .iter()
            .map(|r| {
                let status = match (&r.identity, &r.status) {
                    (_, Err(e)) => format!("FAIL {}", error_text(&r.device, e)),
                    (Err(e), Ok(_)) => format!("FAIL {}", error_text(&r.device, e)),
                    (Ok(_), Ok(s)) => format!("ok {s}"),
                };
                [
                    r.device.clone(),
                    r.port.clone(),
                    r.address.clone(),
                    status,
                    r.round_trip
                        .map(|d| format!("{:.1} ms", d.as_secs_f64() * 1e3))
                        .unwrap_or_else(|| "-".into()),
                    r.identity
                        .as_ref()
                        .map(ToString::to_string)
                        .unwrap_or_else(|_| "-".into()),
                ]
            })
            .collect();
        let mut widths = header.map(str::len);
        for r in &rows {
            for (w, c) in widths.iter_mut().zip(r) {
                *w = (*w).max(c.chars().count());
            }
        }
        let line = |f: &mut fmt::Formatter<'_>, cells: &[String]| -> fmt::Result {
            let parts: Vec<String> = cells
                .iter()
                .zip(widths)
                .map(|(c, w)| format!("{c:<w$}"))
                .collect();
            writeln!(f, "{}", parts.join("  ").trim_end())
        };
        line(f, &header.map(String::from))?;
        line(f, &widths.map(|w| "-".repeat(w)))?;
        for r in &rows {
            line(f, r)?;
        }
        let failed = self.failures().count();
        if failed == 0 {
            write!(f, "all {} devices ok", self.rows.len())
        } else {
            write!(f, "{failed} of {} devices FAILED", self.rows.len())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::axis::Axis;
    use crate::error::LinkError;
    use crate::fake::*;
    use crate::traits::Tilt;

    fn fake_devices() -> (Devices, Arc<FakeFluxgate>) {
        let axis = |m: &str, e: &str| {
            let motor = FakeMotor::new(m, Duration::from_millis(1));
            let encoder = FakeEncoder::following(e, motor.clone(), 1 << 24);
            Axis::new(motor, encoder, 0.01, Duration::from_secs(1))
        };
        let fluxgate = FakeFluxgate::new("fluxgate", 2000.0, || 5.0);
        let d = Devices::new(
            axis("motor_azimuth", "encoder_azimuth"),
            axis("motor_elevation", "encoder_elevation"),
            FakeInclinometer::new("inclinometer", || Tilt {
                along: 0.0,
                across: 0.0,
                temperature_c: None,
            }),
            fluxgate.clone(),
            None,
            Some(FakeScalar::new("scalar", Duration::from_millis(1), || {
                48_000.0
            })),
        );
        (d, fluxgate)
    }

    #[tokio::test]
    async fn probe_of_fakes_lists_each_device_in_order() {
        let (d, fluxgate) = fake_devices();
        let report = probe_devices(&d).await;
        assert!(report.ok(), "{report}");
        let names: Vec<&str> = report.rows.iter().map(|r| r.device.as_str()).collect();
        assert_eq!(
            names,
            [
                "motor_azimuth",
                "motor_elevation",
                "encoder_azimuth",
                "encoder_elevation",
                "inclinometer",
                "fluxgate",
                "scalar"
            ]
        );
        fluxgate
            .faults()
            .push(LinkError::Timeout(Duration::from_millis(7)).into());
        let report = probe_devices(&d).await;
        let failed: Vec<&str> = report.failures().map(|r| r.device.as_str()).collect();
        assert_eq!(failed, ["fluxgate"]);
        assert!(report.to_string().contains("FAIL no reply within 7 ms"));
    }

    #[test]
    fn table_lists_failures() {
        let ok = ProbeRow {
            device: "motor_azimuth".into(),
            kind: DeviceKind::Motor,
            port: "/dev/ttyUSB0".into(),
            address: "unit 1".into(),
            identity: Ok(Identity {
                model: "0x0a01".into(),
                firmware: "1.02".into(),
                serial: None,
            }),
            status: Ok("in position at 0.0000 deg".into()),
            round_trip: Some(Duration::from_micros(2500)),
        };
        let bad = ProbeRow {
            device: "fluxgate".into(),
            kind: DeviceKind::Fluxgate,
            port: "/dev/ttyS2".into(),
            address: "-".into(),
            identity: Err(DeviceError::new(
                "fluxgate",
                LinkError::Timeout(Duration::from_millis(500)),
            )),
            status: Err(DeviceError::new(
                "fluxgate",
                LinkError::Timeout(Duration::from_millis(500)),
            )),
            round_trip: None,
        };
        let report = ProbeReport {
            rows: vec![ok, bad],
        };
        assert!(!report.ok());
        let t = report.to_string();
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[0].starts_with("device"), "{t}");
        assert!(
            lines[2].contains("ok in position") && lines[2].contains("2.5 ms"),
            "{t}"
        );
        assert!(lines[3].contains("FAIL no reply within 500 ms"), "{t}");
        assert_eq!(lines[4], "1 of 2 devices FAILED");
    }
}
