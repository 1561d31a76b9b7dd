//! `device read`: readings of one device with their units, as text or as JSON lines.

use std::time::Duration;

use anyhow::{Context, Result, bail};
use diflux_devices::config::Resolved;
use diflux_devices::traits::{
    Encoder, Fluxgate, Inclinometer, MarkDetector, MotorAxis, ScalarMagnetometer,
};
use diflux_devices::{DeviceErrorKind, Devices, DevicesConfig};
use serde_json::{Value as Json, json};

use crate::output::outln;
use crate::settings::Settings;

/// Seconds of arc per radian.
const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// One quantity of a reading: its name, value and unit, and the value as text shows it.
struct Quantity {
    name: &'static str,
    value: Json,
    unit: &'static str,
    text: String,
}

fn real(name: &'static str, value: f64, unit: &'static str, decimals: usize) -> Quantity {
    Quantity {
        name,
        value: json!(value),
        unit,
        text: format!("{value:.decimals$}"),
    }
}

fn angle(name: &'static str, radians: f64) -> Quantity {
    real(name, radians.to_degrees(), "deg", 6)
}

fn whole(name: &'static str, value: u64, unit: &'static str) -> Quantity {
    Quantity {
        name,
        value: json!(value),
        unit,
        text: value.to_string(),
    }
}

fn word(name: &'static str, value: u16) -> Quantity {
    Quantity {
        name,
        value: json!(value),
        unit: "",
        text: format!("{value:#06x}"),
    }
}

fn flag(name: &'static str, on: bool) -> Quantity {
    Quantity {
        name,
        value: json!(on),
        unit: "",
        text: if on { "yes" } else { "no" }.into(),
    }
}

/// Takes `count` readings of `device` one after the other and prints each, as text or one
/// JSON object per line for each quantity.
pub async fn print(
    s: &Settings,
    config: &DevicesConfig,
    device: &str,
    count: u32,
    samples: Option<u16>,
    json: bool,
) -> Result<()> {
    let (devices, resolved) = crate::commands::connect_devices(s)?;
    let samples = samples.unwrap_or(config.fluxgate.probe_samples);
    for n in 1..=count {
        let quantities = read_once(&devices, &resolved, config, device, samples).await?;
        if json {
            for q in quantities {
                let line = json!({
                    "device": device,
                    "reading": n,
                    "quantity": q.name,
                    "value": q.value,
                    "unit": q.unit,
                });
                outln!("{line}");
            }
        } else {
            outln!("{device} reading {n}");
            for q in quantities {
                let line = format!("  {:<14} {} {}", q.name, q.text, q.unit);
                outln!("{}", line.trim_end());
            }
        }
    }
    Ok(())
}

async fn read_once(
    d: &Devices,
    r: &Resolved,
    c: &DevicesConfig,
    device: &str,
    samples: u16,
) -> Result<Vec<Quantity>> {
    Ok(match device {
        "motor_azimuth" => motor(d.azimuth.motor.as_ref()).await?,
        "motor_elevation" => motor(d.elevation.motor.as_ref()).await?,
        "encoder_azimuth" => encoder(d.azimuth.encoder.as_ref()).await?,
        "encoder_elevation" => encoder(d.elevation.encoder.as_ref()).await?,
        "inclinometer" => inclinometer(d.inclinometer.as_ref()).await?,
        "fluxgate" => fluxgate(d.fluxgate.as_ref(), samples).await?,
        "mark_detector" => {
            let m = d
                .mark_detector
                .as_ref()
                .context("the configuration has no [devices.mark_detector]")?;
            mark(m.as_ref()).await?
        }
        _ => {
            let (Some(sc), Some(p), Some(m)) = (&c.scalar, &r.scalar, &d.scalar) else {
                bail!("the configuration has no [devices.scalar]");
            };
            let wait = Duration::from_secs_f64(2.0 * p.interval_s / r.time_scale)
                + Duration::from_millis(sc.timeout_ms);
            scalar(m.as_ref(), wait).await?
        }
    })
}

async fn motor(m: &dyn MotorAxis) -> Result<Vec<Quantity>> {
    let s = m.state().await?;
    Ok(vec![
        angle("position", s.position),
        flag("moving", s.moving),
        flag("in_position", s.in_position),
        flag("fault", s.fault),
        flag("stall", s.stall),
        flag("homed", s.homed),
        word("status_word", s.status_word),
        word("fault_code", s.fault_code),
    ])
}

async fn encoder(e: &dyn Encoder) -> Result<Vec<Quantity>> {
    let r = e.read().await?;
    Ok(vec![
        angle("angle", r.angle),
        whole("counts", u64::from(r.counts), "counts"),
    ])
}

async fn inclinometer(i: &dyn Inclinometer) -> Result<Vec<Quantity>> {
    let t = i.read().await?;
    let mut v = vec![
        real("along", t.along * ARCSEC_PER_RAD, "arcsec", 3),
        real("across", t.across * ARCSEC_PER_RAD, "arcsec", 3),
    ];
    if let Some(c) = t.temperature_c {
        v.push(real("temperature", c, "°C", 2));
    }
    Ok(v)
}

/// The fluxgate's average; saturation is a reading here, as in the probe: away from a field
/// null the sensor is always saturated.
async fn fluxgate(f: &dyn Fluxgate, samples: u16) -> Result<Vec<Quantity>> {
    let r = match f.measure(samples).await {
        Ok(r) => r,
        Err(e) if e.kind == DeviceErrorKind::Saturated => {
            return Ok(vec![Quantity {
                text: "yes (the sensor is not near a field null)".into(),
                ..flag("saturated", true)
            }]);
        }
        Err(e) => return Err(e.into()),
    };
    Ok(vec![
        flag("saturated", false),
        real("mean", r.mean_nt, "nT", 3),
        real("std", r.std_nt, "nT", 3),
        whole("samples", u64::from(r.samples), "samples"),
        word("status", u16::from(r.status)),
    ])
}

async fn mark(m: &dyn MarkDetector) -> Result<Vec<Quantity>> {
    let s = m.read().await?;
    Ok(vec![
        real("level", s.level, "full scale", 4),
        flag("detected", s.detected),
    ])
}

async fn scalar(m: &dyn ScalarMagnetometer, wait: Duration) -> Result<Vec<Quantity>> {
    let r = m.next_reading(wait).await?;
    let mut v = vec![real("field", r.field_nt, "nT", 2)];
    if let Some(ms) = r.device_time_ms
        && let Ok(t) = jiff::Timestamp::from_millisecond(ms)
    {
        v.push(Quantity {
            name: "time",
            value: json!(t.to_string()),
            unit: "UTC",
            text: t.to_string(),
        });
    }
    Ok(v)
}
