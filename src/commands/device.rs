//! `difluxd device read|move|stop|raw`: commissioning, one device by hand.
//!
//! Every subcommand takes the instrument lock of the configured database as
//! [`Role::Commissioning`] before it touches a device, and is refused while the daemon or
//! `observe` holds it: the RS-485 bus and the serial lines are the observation's, and a second
//! program on them would take its replies. Reads are refused as moves are.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use clap::Subcommand;
use diflux_devices::raw::{OpenError, RawDevice, RawRequest, configured_devices};
use diflux_devices::transport::modbus::ModbusRequest;
use diflux_devices::{Axis, DevicesConfig};
use diflux_store::{InstrumentLock, LockError, Role};

use crate::output::outln;
use crate::settings::{self, Settings};

/// The configuration and database a `device` subcommand works with.
#[derive(Debug, clap::Args)]
pub struct Target {
    /// The configuration file (its `[devices]` section).
    #[arg(long)]
    config: PathBuf,
    /// The database whose instrument lock is taken (default: the configuration's
    /// `database.path`).
    #[arg(long)]
    db: Option<PathBuf>,
}

/// Commissioning: one device by hand.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: DeviceCommand,
}

#[derive(Debug, Subcommand)]
enum DeviceCommand {
    /// One reading of a device (or `--count N`), with units.
    Read {
        #[command(flatten)]
        target: Target,
        /// The device, as the configuration's `[devices]` names it (`encoder_azimuth`,
        /// `inclinometer`, …).
        device: String,
        /// One JSON object per line for each quantity of each reading.
        #[arg(long)]
        json: bool,
        /// Readings to take, one after the other.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        count: u32,
        /// Samples the fluxgate averages (default: the configuration's `probe_samples`).
        #[arg(long)]
        samples: Option<u16>,
    },
    /// Turn an axis until its encoder reads DEGREES (raw circle, [0, 360)); Ctrl-C stops it.
    Move {
        #[command(flatten)]
        target: Target,
        /// `azimuth` or `elevation` (or its motor's name).
        axis: String,
        /// The encoder angle to reach, degrees.
        #[arg(allow_negative_numbers = true)]
        degrees: f64,
        /// One JSON object per line: the start, the progress, and the end of the move.
        #[arg(long)]
        json: bool,
    },
    /// Stop an axis and show where its encoder is.
    Stop {
        #[command(flatten)]
        target: Target,
        /// `azimuth` or `elevation` (or its motor's name).
        axis: String,
    },
    /// One raw exchange, shown as bytes and decoded: for a Modbus device `read input|holding
    /// ADDRESS COUNT` or `write ADDRESS VALUE...`; for a line device the request text; for the
    /// scalar magnetometer nothing (its next line).
    Raw {
        #[command(flatten)]
        target: Target,
        /// The device, as the configuration's `[devices]` names it.
        device: String,
        /// Send the text exactly as given (with `\r`, `\n`, `\xHH` escapes), not framed by
        /// the device's description.
        #[arg(long)]
        as_is: bool,
        /// Write even one value with function 0x10 (write multiple registers).
        #[arg(long)]
        multiple: bool,
        /// Timeout of the exchange, ms (default: the device's configured one).
        #[arg(long)]
        timeout_ms: Option<u64>,
        /// The exchange as one JSON object (bytes in hex, registers, quantities, fields).
        #[arg(long)]
        json: bool,
        /// The request, as described above.
        #[arg(trailing_var_arg = true)]
        request: Vec<String>,
    },
}

/// Runs a `device` subcommand. A device or axis the configuration lacks is named before
/// the lock is taken; everything that touches a device happens while it is held.
pub fn run(args: &Args) -> Result<()> {
    match &args.command {
        DeviceCommand::Read {
            target,
            device,
            json,
            count,
            samples,
        } => {
            let (s, devices) = load(target)?;
            check_name(&devices, device)?;
            let _lock = lock(target, &s)?;
            let rt = crate::runtime()?;
            rt.block_on(readings::print(
                &s, &devices, device, *count, *samples, *json,
            ))
        }
        DeviceCommand::Move {
            target,
            axis,
            degrees,
            json,
        } => {
            if !(degrees.is_finite() && (0.0..360.0).contains(degrees)) {
                bail!(
                    "target {degrees}° is outside the circle: an encoder angle is in [0, 360) \
                     degrees (write 350, not -10)"
                );
            }
            let which = axis_name(axis)?;
            let (s, _) = load(target)?;
            let _lock = lock(target, &s)?;
            let rt = crate::runtime()?;
            rt.block_on(motion::move_axis(&s, which, degrees.to_radians(), *json))
        }
        DeviceCommand::Stop { target, axis } => {
            let which = axis_name(axis)?;
            let (s, _) = load(target)?;
            let _lock = lock(target, &s)?;
            let rt = crate::runtime()?;
            rt.block_on(motion::stop_axis(&s, which))
        }
        DeviceCommand::Raw {
            target,
            device,
            as_is,
            multiple,
            timeout_ms,
            request,
            json,
        } => {
            let (s, devices) = load(target)?;
            check_name(&devices, device)?;
            let request = raw_request(device, request, *as_is, *multiple)?;
            let _lock = lock(target, &s)?;
            let rt = crate::runtime()?;
            rt.block_on(raw(&devices, device, request, *timeout_ms, *json))
        }
    }
}

/// Loads the configuration, which must have a `[devices]` section.
fn load(target: &Target) -> Result<(Settings, DevicesConfig)> {
    let s = settings::load_or_fail(&target.config)?;
    let devices = s
        .devices
        .clone()
        .with_context(|| format!("{}: no [devices] section", target.config.display()))?;
    Ok((s, devices))
}

/// Takes the instrument lock of the database (`--db`, else the configuration's) as
/// commissioning.
fn lock(target: &Target, s: &Settings) -> Result<InstrumentLock> {
    let db = target
        .db
        .clone()
        .unwrap_or_else(|| s.config.database.path.clone());
    commissioning_lock(&db)
}

/// Takes the instrument lock of `db` as [`Role::Commissioning`]; the refusal names the holder
/// and says why commissioning waits for it.
pub fn commissioning_lock(db: &Path) -> Result<InstrumentLock> {
    InstrumentLock::acquire(db, Role::Commissioning).map_err(|e| match &e {
        LockError::Held {
            holder: Some(h), ..
        } if h.role == Role::Commissioning => anyhow!(
            "{e}: one commissioning command at a time (a move in progress stops with Ctrl-C \
             in its terminal)"
        ),
        LockError::Held { .. } => anyhow!(
            "{e}: no device is read or moved while an observation may run, since the \
             commissioning commands would share its bus and lines; stop the daemon first \
             (`systemctl stop difluxd` parks the instrument)"
        ),
        LockError::Io { .. } => anyhow!(e),
    })
}

/// Fails unless the configuration has a device `name`, listing those it has.
fn check_name(config: &DevicesConfig, name: &str) -> Result<()> {
    let known = configured_devices(config);
    if !known.contains(&name) {
        return Err(OpenError::Unknown {
            name: name.to_string(),
            known,
        }
        .into());
    }
    Ok(())
}

/// One of the instrument's two axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Which {
    Azimuth,
    Elevation,
}

impl Which {
    fn name(self) -> &'static str {
        match self {
            Which::Azimuth => "azimuth",
            Which::Elevation => "elevation",
        }
    }
}

fn axis_name(name: &str) -> Result<Which> {
    match name {
        "azimuth" | "motor_azimuth" => Ok(Which::Azimuth),
        "elevation" | "motor_elevation" => Ok(Which::Elevation),
        other => bail!(
            "no axis \"{other}\"; the axes are azimuth and elevation (or their motors \
             motor_azimuth, motor_elevation)"
        ),
    }
}

/// The devices connected and the one axis asked for.
fn connect_axis(s: &Settings, which: Which) -> Result<Axis> {
    let (devices, _) = super::connect_devices(s)?;
    Ok(match which {
        Which::Azimuth => devices.azimuth,
        Which::Elevation => devices.elevation,
    })
}

mod readings;

mod motion;
mod raw_json;

/// Parses a number written in decimal or as `0x` hex.
fn number(what: &str, text: &str) -> Result<i64> {
    let parsed = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => i64::from_str_radix(hex, 16),
        None => text.parse::<i64>(),
    };
    parsed.map_err(|_| anyhow!("{what} \"{text}\" is not a number (decimal, or hex as 0x1A)"))
}

fn register_address(text: &str) -> Result<u16> {
    let v = number("address", text)?;
    u16::try_from(v).map_err(|_| anyhow!("address {text} is not a register address (0..=65535)"))
}

fn register_value(text: &str) -> Result<u16> {
    let v = number("value", text)?;
    match v {
        0..=65535 => Ok(v as u16),
        // A signed 16-bit value, as manuals write negative settings.
        -32768..=-1 => Ok(v as i16 as u16),
        _ => bail!("value {text} does not fit a register (0..=65535, or -32768..=-1)"),
    }
}

/// The raw request the words after DEVICE ask for.
fn raw_request(device: &str, words: &[String], as_is: bool, multiple: bool) -> Result<RawRequest> {
    let modbus = device.starts_with("motor_") || device.starts_with("encoder_");
    if modbus {
        return modbus_request(words, multiple).map(RawRequest::Modbus);
    }
    if device == "scalar" {
        if !words.is_empty() {
            bail!(
                "the scalar magnetometer streams: `device raw scalar` takes no request and shows its next line"
            );
        }
        return Ok(RawRequest::Listen);
    }
    if words.is_empty() {
        bail!(
            "{device} is a line device: give the request text, e.g. `device raw {device} 'IDN?'`"
        );
    }
    let text = words.join(" ");
    Ok(if as_is {
        RawRequest::Bytes(unescape(&text)?)
    } else {
        RawRequest::Body(text)
    })
}

const MODBUS_USAGE: &str =
    "a Modbus request is `read input|holding ADDRESS COUNT` or `write ADDRESS VALUE...`";

fn modbus_request(words: &[String], multiple: bool) -> Result<ModbusRequest> {
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    match w.as_slice() {
        ["read", table, address, count] => {
            let address = register_address(address)?;
            let count = number("count", count)?;
            if !(1..=125).contains(&count) {
                bail!("count {count}: a read asks for 1 to 125 registers");
            }
            let count = count as u16;
            if u32::from(address) + u32::from(count) > 0x1_0000 {
                bail!("{count} registers from {address:#06x} run past 0xFFFF");
            }
            match *table {
                "input" => Ok(ModbusRequest::ReadInput { address, count }),
                "holding" => Ok(ModbusRequest::ReadHolding { address, count }),
                other => bail!("no register table \"{other}\": input or holding"),
            }
        }
        ["write", address, values @ ..] if !values.is_empty() => {
            let address = register_address(address)?;
            let values = values
                .iter()
                .map(|v| register_value(v))
                .collect::<Result<Vec<u16>>>()?;
            if values.len() > 123 {
                bail!(
                    "{} values: a write takes at most 123 registers",
                    values.len()
                );
            }
            if u32::from(address) + values.len() as u32 > 0x1_0000 {
                bail!(
                    "{} registers from {address:#06x} run past 0xFFFF",
                    values.len()
                );
            }
            Ok(match values.as_slice() {
                [value] if !multiple => ModbusRequest::WriteSingle {
                    address,
                    value: *value,
                },
                _ => ModbusRequest::WriteMultiple { address, values },
            })
        }
        _ => bail!("{MODBUS_USAGE}, not `{}`", words.join(" ")),
    }
}

/// Turns `\r`, `\n`, `\t`, `\\` and `\xHH` into their bytes.
fn unescape(text: &str) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            let mut buf = [0u8; 4];
            out.extend_from_slice(c.encode_utf8(&mut buf).as_bytes());
            continue;
        }
        match chars.next() {
            Some('r') => out.push(b'\r'),
            Some('n') => out.push(b'\n'),
            Some('t') => out.push(b'\t'),
            Some('\\') => out.push(b'\\'),
            Some('x') => {
                let hex: String = chars.by_ref().take(2).collect();
                let b = u8::from_str_radix(&hex, 16)
                    .map_err(|_| anyhow!("\\x{hex}: \\x takes two hex digits"))?;
                out.push(b);
            }
            other => bail!(
                "unknown escape \\{} (known: \\r \\n \\t \\\\ \\xHH)",
                other.map(String::from).unwrap_or_default()
            ),
        }
    }
    Ok(out)
}

async fn raw(
    config: &DevicesConfig,
    device: &str,
    request: RawRequest,
    timeout_ms: Option<u64>,
    json: bool,
) -> Result<()> {
    let dev = RawDevice::open(config, device)?;
    let timeout = timeout_ms.map(Duration::from_millis);
    let Some(exchange) = dev.exchange(request, timeout).await else {
        bail!("{device} is {}", dev.takes());
    };
    if json {
        outln!("{}", raw_json::exchange(&exchange));
    } else {
        crate::output::stdout_text(&exchange.to_string());
    }
    match &exchange.error {
        None => Ok(()),
        Some(e) => bail!("{device}: {e}"),
    }
}
