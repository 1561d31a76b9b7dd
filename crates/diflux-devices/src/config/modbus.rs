//! Resolving a motor's profile into a drive description: the built-in controller (`default`,
//! fields of `MotorProfile`) or the CiA 402 base (`cia402`, fields of `DriveDescription`),
//! each with its overrides, and the checks of the result.

use diflux_protocol::drive::{DriveDescription, Step};
use diflux_protocol::motor::MotorProfile;
use diflux_protocol::regmap::ValueType;
use diflux_toml::Issues;

use super::resolve::{check_layout, check_motor, merge, resolve_profile};

/// The base profiles a motor may name.
pub const MOTOR_PROFILE_NAMES: &[&str] = &["default", "cia402"];

/// Resolves the motor profile table at `key` (its `name`, then overrides) into a checked
/// drive description.
pub(super) fn resolve_drive(
    key: &str,
    table: &toml::Table,
    issues: &mut Issues,
) -> Option<DriveDescription> {
    let name = match table.get("name") {
        None => "default",
        Some(toml::Value::String(s)) => s.as_str(),
        // resolve_profile names the problem.
        Some(_) => "default",
    };
    let drive = match name {
        "cia402" => {
            let mut overrides = table.clone();
            overrides.remove("name");
            let mut merged = toml::Table::try_from(DriveDescription::cia402())
                .expect("the base profile is plain data");
            merge(&mut merged, overrides);
            match toml::Value::Table(merged).try_into::<DriveDescription>() {
                Ok(d) => d,
                Err(e) => {
                    issues.push(key, e.message().trim().to_string());
                    return None;
                }
            }
        }
        "default" => {
            let profile = resolve_profile::<MotorProfile>(key, table, issues)?;
            check_motor(key, &profile, issues);
            profile.description()
        }
        other => {
            issues.push(
                format!("{key}.name"),
                format!(
                    "unknown profile \"{other}\" (known: {})",
                    MOTOR_PROFILE_NAMES.join(", ")
                ),
            );
            return None;
        }
    };
    if name == "cia402" {
        check_drive(key, &drive, issues);
    }
    Some(drive)
}

/// Checks a described drive: counts that fit the position types, integer positions, status
/// bits within the word, and a register layout without overlaps or entries past 0xFFFF.
fn check_drive(key: &str, d: &DriveDescription, issues: &mut Issues) {
    for (name, q) in [
        ("target", &d.target),
        ("actual_position", &d.actual_position),
    ] {
        if q.value_type == ValueType::F32 {
            issues.push(
                format!("{key}.{name}.type"),
                "positions are counts: use an integer type",
            );
        } else if f64::from(d.counts_per_rev) - 1.0 > q.value_type.raw_range().1 {
            issues.push(
                format!("{key}.counts_per_rev"),
                format!("{} counts do not fit {name}'s type", d.counts_per_rev),
            );
        }
    }
    if d.counts_per_rev == 0 {
        issues.push(format!("{key}.counts_per_rev"), "must be > 0");
    }
    let mut bits = vec![
        ("flags.in_position", Some(d.flags.in_position.bit)),
        ("flags.fault", Some(d.flags.fault.bit)),
        ("flags.moving", d.flags.moving.map(|b| b.bit)),
        ("flags.stall", d.flags.stall.map(|b| b.bit)),
        ("flags.homed", d.flags.homed.map(|b| b.bit)),
    ];
    let sequences = [
        ("enable", &d.enable),
        ("move_to", &d.move_to),
        ("stop", &d.stop),
        ("reset", &d.reset),
    ];
    let mut step_keys = Vec::new();
    for (name, steps) in sequences {
        for (i, step) in steps.iter().enumerate() {
            if let Step::Wait { bit, .. } = step {
                step_keys.push((format!("{name}[{i}].bit"), *bit));
            }
        }
    }
    bits.extend(step_keys.iter().map(|(k, b)| (k.as_str(), Some(*b))));
    for (name, bit) in bits {
        if let Some(b) = bit
            && b > 15
        {
            issues.push(format!("{key}.{name}"), format!("bit {b} must be 0..=15"));
        }
    }
    let mut entries = vec![
        ("target", d.target.at(), d.target.registers()),
        (
            "actual_position",
            d.actual_position.at(),
            d.actual_position.registers(),
        ),
        ("status", d.status, 1),
    ];
    for (name, q) in [("speed", &d.speed), ("acceleration", &d.acceleration)] {
        if let Some(q) = q {
            entries.push((name, q.at(), q.registers()));
        }
    }
    for (name, r) in [
        ("fault_code", d.fault_code),
        ("model", d.model),
        ("firmware", d.firmware),
    ] {
        if let Some(r) = r {
            entries.push((name, r, 1));
        }
    }
    check_layout(key, &entries, issues);
}
