//! The instrument's devices as trait objects, built from a [`DevicesConfig`]: one task per
//! RS-485 bus, per Modbus TCP server and per serial line.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use crate::axis::Axis;
use crate::config::{ConfigError, DevicesConfig, Issue, LineAt, ModbusAt, Resolved, SerialTarget};
use crate::drivers::encoder::ModbusEncoder;
use crate::drivers::fluxgate::AsciiFluxgate;
use crate::drivers::inclinometer::{AsciiInclinometer, ModbusInclinometer};
use crate::drivers::mark::AsciiMarkDetector;
use crate::drivers::motor::ModbusMotor;
use crate::drivers::scalar::StreamScalar;
use crate::drivers::scpi::ScpiFluxgate;
use crate::drivers::{AsciiUnit, ModbusUnit};
use crate::traits::{Device, Fluxgate, Inclinometer, MarkDetector, ScalarMagnetometer};
use crate::transport::LineLink;
use crate::transport::line::{AsciiLine, LineOptions};
use crate::transport::modbus::{ModbusEndpoint, ModbusLink, ModbusLinkOptions};
use crate::transport::tcp_line::TcpLine;
use diflux_protocol::line::{LineCodec, TemplateError};
use diflux_protocol::serial::SerialSettings;

/// Every device of the instrument.
#[derive(Clone)]
pub struct Devices {
    /// Azimuth axis (vertical axis, φ): motor and encoder.
    pub azimuth: Axis,
    /// Elevation axis (horizontal axis, β): motor and encoder.
    pub elevation: Axis,
    /// Inclinometer on the alidade.
    pub inclinometer: Arc<dyn Inclinometer>,
    /// Fluxgate electronics.
    pub fluxgate: Arc<dyn Fluxgate>,
    /// Laser mark detector.
    pub mark_detector: Option<Arc<dyn MarkDetector>>,
    /// Scalar magnetometer.
    pub scalar: Option<Arc<dyn ScalarMagnetometer>>,
    links: Vec<ModbusLink>,
    line_links: Vec<(&'static str, LineLink)>,
}

impl std::fmt::Debug for Devices {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list()
            .entries(self.all().iter().map(|d| d.name().to_string()))
            .finish()
    }
}

impl Devices {
    /// Builds the set from trait objects (drivers or fakes).
    pub fn new(
        azimuth: Axis,
        elevation: Axis,
        inclinometer: Arc<dyn Inclinometer>,
        fluxgate: Arc<dyn Fluxgate>,
        mark_detector: Option<Arc<dyn MarkDetector>>,
        scalar: Option<Arc<dyn ScalarMagnetometer>>,
    ) -> Self {
        Self {
            azimuth,
            elevation,
            inclinometer,
            fluxgate,
            mark_detector,
            scalar,
            links: Vec::new(),
            line_links: Vec::new(),
        }
    }

    /// Every device, in configuration order.
    pub fn all(&self) -> Vec<Arc<dyn Device>> {
        let mut v: Vec<Arc<dyn Device>> = vec![
            self.azimuth.motor.clone(),
            self.elevation.motor.clone(),
            self.azimuth.encoder.clone(),
            self.elevation.encoder.clone(),
            self.inclinometer.clone(),
            self.fluxgate.clone(),
        ];
        if let Some(m) = &self.mark_detector {
            v.push(m.clone());
        }
        if let Some(s) = &self.scalar {
            v.push(s.clone());
        }
        v
    }

    /// The Modbus links (buses and TCP connections) the drivers use, for diagnostics.
    pub fn modbus_links(&self) -> &[ModbusLink] {
        &self.links
    }

    /// The link of the query/response line device `name` (`inclinometer` on a serial line,
    /// `fluxgate`, `mark_detector`), for diagnostics.
    pub fn line_link(&self, name: &str) -> Option<&LineLink> {
        self.line_links
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, l)| l)
    }
}

pub(crate) fn line(t: &SerialTarget, settings: SerialSettings) -> AsciiLine {
    AsciiLine::spawn(
        t.port.clone(),
        settings,
        LineOptions {
            backoff: t.backoff,
            ..LineOptions::default()
        },
    )
}

/// The longest request timeout (ms) of the devices on each RS-485 bus: the slowest reply a
/// bus may legitimately carry, from which its late-reply window follows.
fn slowest_on_buses(config: &DevicesConfig, r: &Resolved) -> HashMap<String, u64> {
    let mut slowest = HashMap::new();
    let inclinometer = r
        .inclinometer_modbus
        .as_ref()
        .map(|at| (at, config.inclinometer.timeout_ms));
    for (at, timeout_ms) in [
        (&r.motor_azimuth.0, config.motor_azimuth.timeout_ms),
        (&r.motor_elevation.0, config.motor_elevation.timeout_ms),
        (&r.encoder_azimuth.0, config.encoder_azimuth.timeout_ms),
        (&r.encoder_elevation.0, config.encoder_elevation.timeout_ms),
    ]
    .into_iter()
    .chain(inclinometer)
    {
        if let ModbusAt::Rtu { bus, .. } = at {
            let t = slowest.entry(bus.clone()).or_insert(0);
            *t = timeout_ms.max(*t);
        }
    }
    slowest
}

/// The Modbus links of the devices: one per RS-485 bus and one per TCP address, started
/// when a device first asks for it and shared by every device behind it.
pub(crate) struct ModbusLinks<'r> {
    resolved: &'r Resolved,
    slowest: HashMap<String, u64>,
    buses: HashMap<String, ModbusLink>,
    tcp: HashMap<SocketAddr, ModbusLink>,
}

impl<'r> ModbusLinks<'r> {
    pub(crate) fn new(config: &DevicesConfig, resolved: &'r Resolved) -> Self {
        Self {
            resolved,
            slowest: slowest_on_buses(config, resolved),
            buses: HashMap::new(),
            tcp: HashMap::new(),
        }
    }

    /// Returns the link a device at `at` talks through, starting it if it is the first.
    pub(crate) fn link_for(&mut self, at: &ModbusAt) -> ModbusLink {
        match at {
            ModbusAt::Rtu { bus, .. } => {
                let (buses, slowest) = (&self.resolved.buses, &self.slowest);
                self.buses
                    .entry(bus.clone())
                    .or_insert_with(|| {
                        let b = &buses[bus];
                        ModbusLink::spawn(
                            ModbusEndpoint::Rtu {
                                port: b.port.clone(),
                                settings: b.settings.settings(),
                            },
                            ModbusLinkOptions {
                                backoff: b.backoff,
                                drain_quiet: Duration::from_millis(b.drain_ms),
                                late_reply_quiet: Some(Duration::from_millis(
                                    b.late_reply_quiet_ms
                                        .unwrap_or(2 * slowest.get(bus).copied().unwrap_or(0)),
                                )),
                                repeats: b.repeats,
                                ..ModbusLinkOptions::default()
                            },
                        )
                    })
                    .clone()
            }
            ModbusAt::Tcp { addr, .. } => self
                .tcp
                .entry(*addr)
                .or_insert_with(|| {
                    ModbusLink::spawn(
                        ModbusEndpoint::Tcp { addr: *addr },
                        ModbusLinkOptions::default(),
                    )
                })
                .clone(),
        }
    }

    fn into_links(self) -> Vec<ModbusLink> {
        let mut links: Vec<ModbusLink> = self.buses.into_values().collect();
        links.extend(self.tcp.into_values());
        links
    }
}

/// Starts the motors and encoders and pairs them into the two axes.
fn connect_axes(c: &DevicesConfig, r: &Resolved, links: &mut ModbusLinks<'_>) -> (Axis, Axis) {
    let scale = r.time_scale;
    let unit = |name: &str, at: &ModbusAt, link: ModbusLink, timeout_ms: u64| ModbusUnit {
        name: name.to_string(),
        link,
        unit: at.unit(),
        timeout: Duration::from_millis(timeout_ms),
    };
    let motor = |name: &str, (at, prof): &(ModbusAt, _), c: &crate::config::MotorConfig, link| {
        Arc::new(ModbusMotor::new(
            unit(name, at, link, c.timeout_ms),
            Clone::clone(prof),
            Duration::from_secs_f64(c.poll_ms as f64 / 1000.0 / scale)
                .max(Duration::from_millis(2)),
            c.speed_deg_s,
            c.accel_deg_s2,
        ))
    };
    let encoder =
        |name: &str, (at, prof): &(ModbusAt, _), c: &crate::config::EncoderConfig, link| {
            Arc::new(ModbusEncoder::new(
                unit(name, at, link, c.timeout_ms),
                Clone::clone(prof),
                c.max_rate_deg_s.to_radians() * scale,
            ))
        };
    let axis = |m: Arc<ModbusMotor>,
                e: Arc<ModbusEncoder>,
                mc: &crate::config::MotorConfig,
                ec: &crate::config::EncoderConfig| {
        Axis::new(
            m,
            e,
            ec.motor_agreement_deg.to_radians(),
            Duration::from_secs_f64(mc.move_timeout_ms as f64 / 1000.0 / scale),
        )
    };
    let ma = motor(
        "motor_azimuth",
        &r.motor_azimuth,
        &c.motor_azimuth,
        links.link_for(&r.motor_azimuth.0),
    );
    let me = motor(
        "motor_elevation",
        &r.motor_elevation,
        &c.motor_elevation,
        links.link_for(&r.motor_elevation.0),
    );
    let ea = encoder(
        "encoder_azimuth",
        &r.encoder_azimuth,
        &c.encoder_azimuth,
        links.link_for(&r.encoder_azimuth.0),
    );
    let ee = encoder(
        "encoder_elevation",
        &r.encoder_elevation,
        &c.encoder_elevation,
        links.link_for(&r.encoder_elevation.0),
    );
    (
        axis(ma, ea, &c.motor_azimuth, &c.encoder_azimuth),
        axis(me, ee, &c.motor_elevation, &c.encoder_elevation),
    )
}

/// The compiled line description of device `name`; the profiles were checked by `resolve`,
/// their line descriptions among them, so this only names a key should one still fail.
pub(crate) fn line_codec<T>(
    name: &str,
    compiled: Result<T, TemplateError>,
) -> Result<T, ConfigError> {
    compiled.map_err(|e| {
        ConfigError::from(Issue::new(
            format!("devices.{name}.profile.line.{}", e.key),
            e.reason,
        ))
    })
}

/// A query/response device on a serial line of its own.
fn ascii_unit(
    name: &str,
    t: &SerialTarget,
    settings: SerialSettings,
    timeout_ms: u64,
    codec: LineCodec,
    repeats: u32,
) -> AsciiUnit {
    AsciiUnit::new(
        name,
        LineLink::Serial(line(t, settings)),
        Duration::from_millis(timeout_ms),
        codec,
        repeats,
    )
}

/// Starts the link of the fluxgate electronics (or of the voltmeter reading them).
pub(crate) fn fluxgate_link(r: &Resolved) -> LineLink {
    // A voltmeter's reading carries every sample on one line.
    let max_line = match &r.fluxgate_at.voltmeter {
        Some(v) => v.longest_reply().max(LineOptions::default().max_line),
        None => LineOptions::default().max_line,
    };
    match &r.fluxgate_at.link {
        LineAt::Serial { target, settings } => LineLink::Serial(AsciiLine::spawn(
            target.port.clone(),
            *settings,
            LineOptions {
                backoff: target.backoff,
                max_line,
            },
        )),
        LineAt::Tcp { addr, backoff } => LineLink::Tcp(TcpLine::new(*addr, *backoff, max_line)),
    }
}

/// Starts the fluxgate electronics: a line device of their own, or a SCPI voltmeter that
/// reads their analog output, on a serial line or over TCP.
fn connect_fluxgate(
    c: &DevicesConfig,
    r: &Resolved,
    line_links: &mut Vec<(&'static str, LineLink)>,
) -> Result<Arc<dyn Fluxgate>, ConfigError> {
    let fluxgate_link = fluxgate_link(r);
    line_links.push(("fluxgate", fluxgate_link.clone()));
    let timeout = Duration::from_millis(c.fluxgate.timeout_ms);
    Ok(match &r.fluxgate_at.voltmeter {
        Some(voltmeter) => Arc::new(ScpiFluxgate::new(
            "fluxgate",
            fluxgate_link,
            timeout,
            voltmeter.clone(),
            r.time_scale,
            c.fluxgate.probe_samples,
            c.fluxgate.repeats,
        )),
        None => Arc::new(AsciiFluxgate::new(
            AsciiUnit::new(
                "fluxgate",
                fluxgate_link,
                timeout,
                line_codec("fluxgate", r.fluxgate.codec())?,
                c.fluxgate.repeats,
            ),
            r.fluxgate.clone(),
            r.time_scale,
            c.fluxgate.probe_samples,
        )),
    })
}

/// Starts the inclinometer: a line device on its serial line, or a Modbus unit.
fn connect_inclinometer(
    c: &DevicesConfig,
    r: &Resolved,
    links: &mut ModbusLinks<'_>,
    line_links: &mut Vec<(&'static str, LineLink)>,
) -> Result<Arc<dyn Inclinometer>, ConfigError> {
    const NAME: &str = "inclinometer";
    let missing = |key: &str, reason: &str| {
        ConfigError::from(Issue::new(format!("devices.{NAME}.{key}"), reason))
    };
    match (&r.inclinometer_modbus, &c.inclinometer.serial) {
        (Some(at), _) => {
            let unit = ModbusUnit {
                name: NAME.to_string(),
                link: links.link_for(at),
                unit: at.unit(),
                timeout: Duration::from_millis(c.inclinometer.timeout_ms),
            };
            let driver = ModbusInclinometer::new(unit, r.inclinometer.clone())
                .ok_or_else(|| missing("profile.registers", "no register map"))?;
            Ok(Arc::new(driver))
        }
        (None, Some(serial)) => {
            let unit = ascii_unit(
                NAME,
                serial,
                r.inclinometer.serial,
                c.inclinometer.timeout_ms,
                line_codec(NAME, r.inclinometer.codec())?,
                c.inclinometer.repeats,
            );
            line_links.push((NAME, unit.line.clone()));
            Ok(Arc::new(AsciiInclinometer::new(
                unit,
                r.inclinometer.clone(),
            )))
        }
        (None, None) => Err(missing("serial", "no transport")),
    }
}

/// Validates `config` and starts the drivers' tasks on the current tokio runtime. Ports
/// are opened in the background; an unreachable device shows up as errors of its calls.
pub fn connect(config: &DevicesConfig) -> Result<Devices, ConfigError> {
    let r = config.resolve()?;
    let c = config;
    let mut links = ModbusLinks::new(c, &r);
    let (azimuth, elevation) = connect_axes(c, &r, &mut links);
    let mut line_links = Vec::new();
    let inclinometer = connect_inclinometer(c, &r, &mut links, &mut line_links)?;
    let fluxgate = connect_fluxgate(c, &r, &mut line_links)?;
    let mark_detector = match (&c.mark_detector, &r.mark_detector) {
        (Some(mc), Some(p)) => {
            let unit = ascii_unit(
                "mark_detector",
                &mc.serial,
                p.serial,
                mc.timeout_ms,
                line_codec("mark_detector", p.codec())?,
                mc.repeats,
            );
            line_links.push(("mark_detector", unit.line.clone()));
            Some(
                Arc::new(AsciiMarkDetector::new(unit, p.clone(), mc.threshold))
                    as Arc<dyn MarkDetector>,
            )
        }
        _ => None,
    };
    let scalar = match (&c.scalar, &r.scalar) {
        (Some(sc), Some(p)) => Some(Arc::new(StreamScalar::new(
            "scalar".into(),
            line(&sc.serial, p.serial),
            line_codec("scalar", p.stream())?,
            r.time_scale,
            Duration::from_millis(sc.timeout_ms),
        )) as Arc<dyn ScalarMagnetometer>),
        _ => None,
    };
    Ok(Devices {
        azimuth,
        elevation,
        inclinometer,
        fluxgate,
        mark_detector,
        scalar,
        links: links.into_links(),
        line_links,
    })
}
