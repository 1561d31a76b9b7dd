//! Checking a `[devices]` section and resolving it: profiles merged onto their bases,
//! transports and durations typed, every problem collected with its key path.

use super::*;
use diflux_protocol::drive::DriveDescription;
use diflux_protocol::modbus::RegRef;
use diflux_protocol::regmap::{MapEntry, ValueType, layout_problems};
use diflux_toml::Issues;

use super::line::{self, FluxgateAt, check_line};

/// The most repeats of a failed request a bus may be configured with: beyond a few, a device
/// that does not answer only holds up the bus for the others.
const MAX_REPEATS: u32 = 10;

/// Where a Modbus device is, after validation.
#[derive(Debug, Clone, PartialEq)]
pub enum ModbusAt {
    /// The device is a unit on an RS-485 bus.
    Rtu {
        /// The bus name.
        bus: String,
        /// The unit id.
        unit: u8,
    },
    /// The device is a unit behind a Modbus TCP server.
    Tcp {
        /// The server's address.
        addr: SocketAddr,
        /// The unit id.
        unit: u8,
    },
}

/// A validated, fully resolved `[devices]` section: every profile merged onto its base, every
/// transport typed.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// The buses by name.
    pub buses: BTreeMap<String, BusConfig>,
    /// How many times faster than the wall clock the instrument's time runs.
    pub time_scale: f64,
    /// The azimuth motor.
    pub motor_azimuth: (ModbusAt, DriveDescription),
    /// The elevation motor.
    pub motor_elevation: (ModbusAt, DriveDescription),
    /// The azimuth encoder.
    pub encoder_azimuth: (ModbusAt, EncoderProfile),
    /// The elevation encoder.
    pub encoder_elevation: (ModbusAt, EncoderProfile),
    /// The inclinometer (a Modbus one has its `registers`).
    pub inclinometer: InclinometerProfile,
    /// Where a Modbus inclinometer is; `None` for one on a serial line.
    pub inclinometer_modbus: Option<ModbusAt>,
    /// The fluxgate electronics (for a SCPI voltmeter, its sampling as the station uses it).
    pub fluxgate: FluxgateProfile,
    /// Where the fluxgate electronics are, and whether a SCPI voltmeter reads them.
    pub fluxgate_at: FluxgateAt,
    /// The mark detector, if the station has one.
    pub mark_detector: Option<MarkProfile>,
    /// The scalar magnetometer, if the station streams one.
    pub scalar: Option<ScalarProfile>,
}

/// The names of the built-in base profiles. Every kind has the default hardware of
/// `docs/devices.md` as "default".
pub const PROFILE_NAMES: &[&str] = &["default"];

fn base_profile<P: Default>(name: &str) -> Option<P> {
    (name == "default").then(P::default)
}

/// Merges `overrides` (minus its `name` key) over the named base profile.
pub(super) fn resolve_profile<P>(key: &str, table: &toml::Table, issues: &mut Issues) -> Option<P>
where
    P: Default + Serialize + DeserializeOwned,
{
    let mut overrides = table.clone();
    let name = match overrides.remove("name") {
        None => "default".to_string(),
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            issues.push(
                format!("{key}.name"),
                format!("must be a string, not {}", other.type_str()),
            );
            return None;
        }
    };
    let Some(base) = base_profile::<P>(&name) else {
        issues.push(
            format!("{key}.name"),
            format!(
                "unknown profile \"{name}\" (known: {})",
                PROFILE_NAMES.join(", ")
            ),
        );
        return None;
    };
    let mut merged = match toml::Table::try_from(&base) {
        Ok(t) => t,
        Err(e) => {
            issues.push(key, format!("profile cannot be represented: {e}"));
            return None;
        }
    };
    merge(&mut merged, overrides);
    match toml::Value::Table(merged).try_into::<P>() {
        Ok(p) => Some(p),
        Err(e) => {
            issues.push(key, e.message().trim().to_string());
            None
        }
    }
}

/// Merges recursively: tables merge key by key, everything else replaces. A line-protocol
/// description (`line`) is always complete: it replaces the base's as a whole, so that no
/// command or field of the built-in protocol lingers in another device's.
pub(super) fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if k != line::LINE_KEY => {
                merge(b, o)
            }
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

pub(super) fn check_serial(key: &str, s: &SerialSettings, issues: &mut Issues) {
    if let Err(e) = s.validate() {
        issues.push(key, e.to_string());
    }
}

fn check_bits(key: &str, bits: &[(&str, u8)], issues: &mut Issues) {
    for (i, (name, b)) in bits.iter().enumerate() {
        if *b > 15 {
            issues.push(format!("{key}.{name}"), format!("bit {b} must be 0..=15"));
        }
        if let Some((other, _)) = bits[..i].iter().find(|(_, o)| o == b) {
            issues.push(
                format!("{key}.{name}"),
                format!("bit {b} is also used by {other}"),
            );
        }
    }
}

pub(super) fn positive(issues: &mut Issues, key: &str, v: f64) {
    if !(v.is_finite() && v > 0.0) {
        issues.push(key, "must be > 0");
    }
}

/// Checks a device's or bus's `repeats` against [`MAX_REPEATS`].
pub(super) fn check_repeats(issues: &mut Issues, key: &str, repeats: u32) {
    if repeats > MAX_REPEATS {
        issues.push(key, format!("{repeats} must be in 0..={MAX_REPEATS}"));
    }
}

pub(super) fn nonzero(issues: &mut Issues, key: &str, v: u64) {
    if v == 0 {
        issues.push(key, "must be > 0");
    }
}

pub(super) fn check_backoff(key: &str, b: &BackoffConfig, issues: &mut Issues) {
    if b.initial_ms == 0 {
        issues.push(format!("{key}.initial_ms"), "must be > 0");
    }
    if b.max_ms < b.initial_ms {
        issues.push(format!("{key}.max_ms"), "must be >= initial_ms");
    }
}

impl DevicesConfig {
    /// Checks the section and returns every problem with its key path.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.resolve().map(|_| ())
    }

    /// Validates the section and resolves its profiles and transports.
    pub fn resolve(&self) -> Result<Resolved, ConfigError> {
        let mut issues = Issues::under(SECTION);
        let resolved = self.resolve_into(&mut issues);
        issues.into_result()?;
        Ok(resolved.expect("a section without issues resolves"))
    }

    /// Resolves the section, recording every problem in `issues` (rooted at the section's key
    /// path); `None` when `issues` holds any.
    pub(super) fn resolve_into(&self, issues: &mut Issues) -> Option<Resolved> {
        positive(issues, "time_scale", self.time_scale);
        self.check_buses(issues);
        let mut claims = Claims::new(&self.buses);
        let motors = [
            ("motor_azimuth", &self.motor_azimuth),
            ("motor_elevation", &self.motor_elevation),
        ]
        .map(|(device, m)| m.resolve(device, &mut claims, issues));
        let encoders = [
            ("encoder_azimuth", &self.encoder_azimuth),
            ("encoder_elevation", &self.encoder_elevation),
        ]
        .map(|(device, e)| e.resolve(device, &mut claims, issues));
        let (inclinometer_modbus, inclinometer) =
            match self.inclinometer.resolve(&mut claims, issues) {
                Some((at, profile)) => (at, Some(profile)),
                None => (None, None),
            };
        let (fluxgate_at, fluxgate) = match self.fluxgate.resolve(&mut claims, issues) {
            Some((at, profile)) => (Some(at), Some(profile)),
            None => (None, None),
        };
        let mark_detector = self
            .mark_detector
            .as_ref()
            .map(|m| m.resolve(&mut claims, issues));
        let scalar = self.scalar.as_ref().map(|s| s.resolve(&mut claims, issues));
        if !issues.is_empty() {
            return None;
        }
        let [motor_azimuth, motor_elevation] = motors;
        let [encoder_azimuth, encoder_elevation] = encoders;
        Some(Resolved {
            buses: self.buses.clone(),
            time_scale: self.time_scale,
            motor_azimuth: motor_azimuth?,
            motor_elevation: motor_elevation?,
            encoder_azimuth: encoder_azimuth?,
            encoder_elevation: encoder_elevation?,
            inclinometer: inclinometer?,
            inclinometer_modbus,
            fluxgate: fluxgate?,
            fluxgate_at: fluxgate_at?,
            mark_detector: match mark_detector {
                Some(resolved) => Some(resolved?),
                None => None,
            },
            scalar: match scalar {
                Some(resolved) => Some(resolved?),
                None => None,
            },
        })
    }

    fn check_buses(&self, issues: &mut Issues) {
        for (name, bus) in &self.buses {
            let key = format!("buses.{name}");
            if bus.port.as_os_str().is_empty() {
                issues.push(format!("{key}.port"), "must not be empty");
            }
            check_serial(&format!("{key}.settings"), &bus.settings.settings(), issues);
            check_backoff(&format!("{key}.backoff"), &bus.backoff, issues);
            check_repeats(issues, &format!("{key}.repeats"), bus.repeats);
            if bus.late_reply_quiet_ms == Some(0) {
                issues.push(format!("{key}.late_reply_quiet_ms"), "must be > 0");
            }
        }
    }
}

/// The unit addresses and serial ports the devices have taken so far, so that no two devices
/// share one.
pub(super) struct Claims<'a> {
    buses: &'a BTreeMap<String, BusConfig>,
    /// The device that took each Modbus unit address.
    units: HashMap<String, String>,
    /// The device (or bus) that took each serial port.
    ports: HashMap<PathBuf, String>,
}

impl<'a> Claims<'a> {
    fn new(buses: &'a BTreeMap<String, BusConfig>) -> Self {
        Claims {
            buses,
            units: HashMap::new(),
            ports: buses
                .iter()
                .map(|(name, bus)| (bus.port.clone(), format!("buses.{name}")))
                .collect(),
        }
    }

    /// Checks the Modbus transport of `device` and takes its unit address.
    fn modbus(
        &mut self,
        issues: &mut Issues,
        device: &str,
        rtu: &Option<RtuTarget>,
        tcp: &Option<TcpTarget>,
        timeout_ms: u64,
    ) -> Option<ModbusAt> {
        nonzero(issues, &format!("{device}.timeout_ms"), timeout_ms);
        let at = match (rtu, tcp) {
            (Some(r), None) => Some(self.rtu(issues, device, r)),
            (None, Some(t)) => match t.address.parse::<SocketAddr>() {
                Ok(addr) => Some(ModbusAt::Tcp { addr, unit: t.unit }),
                Err(e) => {
                    issues.push(
                        format!("{device}.tcp.address"),
                        format!("\"{}\" is not ip:port ({e})", t.address),
                    );
                    None
                }
            },
            (None, None) => {
                issues.push(device, "needs a transport: `rtu` or `tcp`");
                None
            }
            (Some(_), Some(_)) => {
                issues.push(device, "has both `rtu` and `tcp`; choose one");
                None
            }
        }?;
        let address = match &at {
            ModbusAt::Rtu { bus, unit } => format!("bus {bus} unit {unit}"),
            ModbusAt::Tcp { addr, unit } => format!("{addr} unit {unit}"),
        };
        if let Some(other) = self.units.insert(address.clone(), device.to_string()) {
            issues.push(device, format!("{address} is also used by devices.{other}"));
        }
        Some(at)
    }

    /// Checks that an RS-485 target names a defined bus and a valid unit.
    fn rtu(&self, issues: &mut Issues, device: &str, r: &RtuTarget) -> ModbusAt {
        if !self.buses.contains_key(&r.bus) {
            let known: Vec<&str> = self.buses.keys().map(String::as_str).collect();
            let known = if known.is_empty() {
                "none".to_string()
            } else {
                known.join(", ")
            };
            issues.push(
                format!("{device}.rtu.bus"),
                format!("no bus \"{}\" in devices.buses (defined: {known})", r.bus),
            );
        }
        if !(1..=247).contains(&r.unit) {
            issues.push(format!("{device}.rtu.unit"), "must be 1..=247");
        }
        ModbusAt::Rtu {
            bus: r.bus.clone(),
            unit: r.unit,
        }
    }

    /// Resolves the profile of a device on a serial line of its own, checks the line, takes
    /// its port and applies its baud rate to the profile's line settings (which `settings`
    /// picks out of the profile). `None` when the profile does not resolve.
    pub(super) fn serial_device<P>(
        &mut self,
        issues: &mut Issues,
        device: &SerialDevice<'_>,
        settings: impl FnOnce(&mut P) -> &mut SerialSettings,
    ) -> Option<P>
    where
        P: Default + Serialize + DeserializeOwned,
    {
        let mut profile = resolve_profile::<P>(&device.profile_key(), device.profile, issues)?;
        let (name, line) = (device.name, device.line);
        if line.port.as_os_str().is_empty() {
            issues.push(format!("{name}.serial.port"), "must not be empty");
        } else if let Some(other) = self.ports.insert(line.port.clone(), name.to_string()) {
            issues.push(
                format!("{name}.serial.port"),
                format!("{} is also used by devices.{other}", line.port.display()),
            );
        }
        nonzero(issues, &format!("{name}.timeout_ms"), device.timeout_ms);
        check_backoff(&format!("{name}.serial.backoff"), &line.backoff, issues);
        let settings = settings(&mut profile);
        if let Some(baud) = line.baud {
            settings.baud = baud;
        }
        check_serial(&format!("{name}.serial"), settings, issues);
        Some(profile)
    }
}

/// What every device on a serial line of its own has in its configuration.
pub(super) struct SerialDevice<'a> {
    /// The device's key in `[devices]`.
    name: &'static str,
    line: &'a SerialTarget,
    profile: &'a toml::Table,
    timeout_ms: u64,
}

impl<'a> SerialDevice<'a> {
    pub(super) fn new(
        name: &'static str,
        line: &'a SerialTarget,
        profile: &'a toml::Table,
        timeout_ms: u64,
    ) -> Self {
        SerialDevice {
            name,
            line,
            profile,
            timeout_ms,
        }
    }

    /// Returns the key path of the device's profile, relative to `[devices]`.
    pub(super) fn profile_key(&self) -> String {
        format!("{}.profile", self.name)
    }
}

impl MotorConfig {
    fn resolve(
        &self,
        device: &str,
        claims: &mut Claims<'_>,
        issues: &mut Issues,
    ) -> Option<(ModbusAt, DriveDescription)> {
        let at = claims.modbus(issues, device, &self.rtu, &self.tcp, self.timeout_ms);
        nonzero(
            issues,
            &format!("{device}.move_timeout_ms"),
            self.move_timeout_ms,
        );
        nonzero(issues, &format!("{device}.poll_ms"), self.poll_ms);
        positive(issues, &format!("{device}.speed_deg_s"), self.speed_deg_s);
        positive(issues, &format!("{device}.accel_deg_s2"), self.accel_deg_s2);
        let key = format!("{device}.profile");
        let drive = modbus::resolve_drive(&key, &self.profile, issues)?;
        for (name, quantity, value) in [
            ("speed_deg_s", &drive.speed, self.speed_deg_s),
            ("accel_deg_s2", &drive.acceleration, self.accel_deg_s2),
        ] {
            if let Some(q) = quantity
                && q.scale > 0.0
                && q.encode(value).is_err()
            {
                issues.push(
                    format!("{device}.{name}"),
                    format!("{value} exceeds what its register can hold"),
                );
            }
        }
        Some((at?, drive))
    }
}

pub(super) fn check_motor(key: &str, pr: &MotorProfile, issues: &mut Issues) {
    if pr.counts_per_rev == 0 || pr.counts_per_rev > i32::MAX as u32 {
        issues.push(format!("{key}.counts_per_rev"), "must be 1..=2147483647");
    }
    positive(
        issues,
        &format!("{key}.speed_unit_deg_s"),
        pr.speed_unit_deg_s,
    );
    positive(
        issues,
        &format!("{key}.accel_unit_deg_s2"),
        pr.accel_unit_deg_s2,
    );
    let b = &pr.bits;
    check_bits(
        &format!("{key}.bits"),
        &[
            ("moving", b.moving),
            ("in_position", b.in_position),
            ("fault", b.fault),
            ("stall", b.stall),
            ("homed", b.homed),
        ],
        issues,
    );
    let commands = [
        ("cmd_move_absolute", pr.cmd_move_absolute),
        ("cmd_stop", pr.cmd_stop),
        ("cmd_home", pr.cmd_home),
        ("cmd_reset", pr.cmd_reset),
    ];
    for (i, (name, v)) in commands.iter().enumerate() {
        if let Some((other, _)) = commands[..i].iter().find(|(_, o)| o == v) {
            issues.push(
                format!("{key}.{name}"),
                format!("value {v} is also {other}"),
            );
        }
    }
    let h = RegRef::holding;
    check_layout(
        key,
        &[
            ("target_position", h(pr.target_position), 2),
            ("speed", h(pr.speed), 1),
            ("acceleration", h(pr.acceleration), 1),
            ("command", h(pr.command), 1),
            ("actual_position", pr.actual_position, 2),
            ("status", pr.status, 1),
            ("fault_code", pr.fault_code, 1),
            ("model", pr.model, 1),
            ("firmware", pr.firmware, 1),
        ],
        issues,
    );
}

/// Records every overlap of a device's registers and every entry that runs past 0xFFFF,
/// naming the key of the entry.
pub(super) fn check_layout(key: &str, entries: &[(&str, RegRef, u16)], issues: &mut Issues) {
    let entries: Vec<MapEntry> = entries
        .iter()
        .map(|(name, at, registers)| MapEntry {
            key: (*name).to_string(),
            at: *at,
            registers: *registers,
        })
        .collect();
    for (name, problem) in layout_problems(&entries) {
        issues.push(format!("{key}.{name}"), problem);
    }
}

fn check_encoder(key: &str, pr: &EncoderProfile, issues: &mut Issues) {
    if pr.counts_per_rev == 0 {
        issues.push(format!("{key}.counts_per_rev"), "must be > 0");
    }
    check_bits(
        key,
        &[("bit_valid", pr.bit_valid), ("bit_error", pr.bit_error)],
        issues,
    );
    match &pr.state {
        Some(field) => {
            for problem in field.problems() {
                issues.push(format!("{key}.state"), problem);
            }
            if pr.valid_states.is_empty() {
                issues.push(
                    format!("{key}.valid_states"),
                    "name the states in which the position is valid",
                );
            }
            for name in &pr.valid_states {
                if !field.values.contains_key(name) {
                    issues.push(
                        format!("{key}.valid_states"),
                        format!("{name} is not a value of state.values"),
                    );
                }
            }
        }
        None if !pr.valid_states.is_empty() => issues.push(
            format!("{key}.valid_states"),
            "needs a `state` field to name",
        ),
        None => {}
    }
    let t = pr.position_type;
    if matches!(t, ValueType::I16 | ValueType::F32) {
        issues.push(
            format!("{key}.position_type"),
            format!(
                "{} cannot carry encoder counts (use u16, u32, i32, bcd16, bcd32, gray16 or gray32)",
                type_name(t)
            ),
        );
    } else if f64::from(pr.counts_per_rev) - 1.0 > t.raw_range().1 {
        issues.push(
            format!("{key}.counts_per_rev"),
            format!(
                "{} counts do not fit the {} position (at most {} values)",
                pr.counts_per_rev,
                type_name(t),
                t.raw_range().1 + 1.0
            ),
        );
    }
    let mut entries = vec![
        ("position", pr.position, t.registers()),
        ("status", pr.status, 1),
    ];
    for (name, reg, n) in [
        ("counts_per_rev_readback", pr.counts_per_rev_readback, 2),
        ("model", pr.model, 1),
        ("firmware", pr.firmware, 1),
    ] {
        if let Some(r) = reg {
            entries.push((name, r, n));
        }
    }
    check_layout(key, &entries, issues);
}

/// The name a value type has in TOML.
fn type_name(t: ValueType) -> String {
    toml::Value::try_from(t)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| format!("{t:?}"))
}

impl EncoderConfig {
    fn resolve(
        &self,
        device: &str,
        claims: &mut Claims<'_>,
        issues: &mut Issues,
    ) -> Option<(ModbusAt, EncoderProfile)> {
        let at = claims.modbus(issues, device, &self.rtu, &self.tcp, self.timeout_ms);
        positive(
            issues,
            &format!("{device}.max_rate_deg_s"),
            self.max_rate_deg_s,
        );
        positive(
            issues,
            &format!("{device}.motor_agreement_deg"),
            self.motor_agreement_deg,
        );
        let key = format!("{device}.profile");
        let profile = resolve_profile::<EncoderProfile>(&key, &self.profile, issues)?;
        check_encoder(&key, &profile, issues);
        Some((at?, profile))
    }
}

impl InclinometerConfig {
    /// Resolves the inclinometer: on its serial line with a line description, or a Modbus
    /// unit with a register map.
    fn resolve(
        &self,
        claims: &mut Claims<'_>,
        issues: &mut Issues,
    ) -> Option<(Option<ModbusAt>, InclinometerProfile)> {
        const NAME: &str = "inclinometer";
        check_repeats(issues, &format!("{NAME}.repeats"), self.repeats);
        let key = format!("{NAME}.profile");
        let (at, profile) = match (&self.serial, self.rtu.is_some() || self.tcp.is_some()) {
            (Some(serial), false) => {
                let line = SerialDevice::new(NAME, serial, &self.profile, self.timeout_ms);
                let profile =
                    claims.serial_device(issues, &line, |p: &mut InclinometerProfile| {
                        &mut p.serial
                    })?;
                check_line(&key, profile.codec(), issues);
                if profile.registers.is_some() {
                    issues.push(
                        format!("{key}.registers"),
                        "a register map is for a Modbus inclinometer: give `rtu` or `tcp` instead of `serial`",
                    );
                }
                (None, profile)
            }
            (None, true) => {
                let at = claims.modbus(issues, NAME, &self.rtu, &self.tcp, self.timeout_ms);
                let profile = resolve_profile::<InclinometerProfile>(&key, &self.profile, issues)?;
                match &profile.registers {
                    Some(map) => check_tilt_registers(&format!("{key}.registers"), map, issues),
                    None => issues.push(
                        format!("{key}.registers"),
                        "a Modbus inclinometer needs its register map (x, y, and optionally temperature and status)",
                    ),
                }
                (Some(at?), profile)
            }
            (None, false) => {
                issues.push(NAME, "needs a transport: `serial`, `rtu` or `tcp`");
                return None;
            }
            (Some(_), true) => {
                issues.push(NAME, "has `serial` and a Modbus transport; choose one");
                return None;
            }
        };
        positive(issues, &format!("{key}.range_arcsec"), profile.range_arcsec);
        if profile.temperature_min_c >= profile.temperature_max_c {
            issues.push(
                format!("{key}.temperature_min_c"),
                "must be below temperature_max_c",
            );
        }
        Some((at, profile))
    }
}

/// Checks a Modbus inclinometer's map: finite non-zero scales, status flags within the word
/// (and only with a status register), and a layout without overlaps or entries past 0xFFFF.
fn check_tilt_registers(
    key: &str,
    map: &diflux_protocol::inclinometer::TiltRegisters,
    issues: &mut Issues,
) {
    let quantities = [
        ("x", Some(&map.x)),
        ("y", Some(&map.y)),
        ("temperature", map.temperature.as_ref()),
    ];
    for (name, q) in quantities {
        if let Some(q) = q
            && !(q.scale.is_finite() && q.scale != 0.0 && q.offset.is_finite())
        {
            issues.push(
                format!("{key}.{name}.scale"),
                "scale must be a finite non-zero number and offset finite",
            );
        }
    }
    let flags: Vec<(&str, u8)> = map
        .flags()
        .into_iter()
        .filter_map(|(name, f)| f.map(|f| (name, f.bit)))
        .collect();
    if map.status.is_none()
        && let Some((name, _)) = flags.first()
    {
        issues.push(
            format!("{key}.{name}"),
            "a status flag needs a `status` register",
        );
    }
    check_bits(key, &flags, issues);
    let entries: Vec<(String, RegRef, u16)> = map
        .entries()
        .into_iter()
        .map(|e| (e.key, e.at, e.registers))
        .collect();
    let entries: Vec<(&str, RegRef, u16)> = entries
        .iter()
        .map(|(k, a, n)| (k.as_str(), *a, *n))
        .collect();
    check_layout(key, &entries, issues);
}

impl MarkConfig {
    fn resolve(&self, claims: &mut Claims<'_>, issues: &mut Issues) -> Option<MarkProfile> {
        let line = SerialDevice::new(
            "mark_detector",
            &self.serial,
            &self.profile,
            self.timeout_ms,
        );
        check_repeats(issues, "mark_detector.repeats", self.repeats);
        if !(self.threshold > 0.0 && self.threshold < 1.0) {
            issues.push(
                format!("{}.threshold", line.name),
                "must be between 0 and 1",
            );
        }
        let profile = claims.serial_device(issues, &line, |p: &mut MarkProfile| &mut p.serial)?;
        check_line(&line.profile_key(), profile.codec(), issues);
        if profile.full_scale == 0 {
            issues.push(format!("{}.full_scale", line.profile_key()), "must be > 0");
        }
        Some(profile)
    }
}

impl ScalarConfig {
    fn resolve(&self, claims: &mut Claims<'_>, issues: &mut Issues) -> Option<ScalarProfile> {
        let line = SerialDevice::new("scalar", &self.serial, &self.profile, self.timeout_ms);
        let profile = claims.serial_device(issues, &line, |p: &mut ScalarProfile| &mut p.serial)?;
        let key = line.profile_key();
        check_line(&key, profile.stream().map(|s| s.codec().clone()), issues);
        positive(issues, &format!("{key}.interval_s"), profile.interval_s);
        if profile.min_nt >= profile.max_nt {
            issues.push(format!("{key}.min_nt"), "must be below max_nt");
        }
        if profile.min_quality > 99 {
            issues.push(format!("{key}.min_quality"), "must be 0..=99");
        }
        Some(profile)
    }
}

impl ModbusAt {
    pub(super) fn targets(&self) -> (Option<RtuTarget>, Option<TcpTarget>) {
        match self {
            Self::Rtu { bus, unit } => (
                Some(RtuTarget {
                    bus: bus.clone(),
                    unit: *unit,
                }),
                None,
            ),
            Self::Tcp { addr, unit } => (
                None,
                Some(TcpTarget {
                    address: addr.to_string(),
                    unit: *unit,
                }),
            ),
        }
    }

    /// Returns the unit id.
    pub fn unit(&self) -> u8 {
        match self {
            Self::Rtu { unit, .. } | Self::Tcp { unit, .. } => *unit,
        }
    }
}
