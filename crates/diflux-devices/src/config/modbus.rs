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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DevicesConfig;
    use diflux_protocol::drive::controlword;
    use diflux_protocol::modbus::{RegRef, WordOrder};

    const DOC: &str = include_str!("../../../../docs/devices.md");
    const SAMPLE: &str = include_str!("../../config/sim-devices.toml");

    /// The TOML block of docs/devices.md that begins with `first_lines`.
    fn doc_block(first_lines: &str) -> &'static str {
        let start = DOC
            .find(&format!("```toml\n{first_lines}"))
            .expect("the example is in docs/devices.md")
            + "```toml\n".len();
        let len = DOC[start..].find("```").expect("the block ends");
        &DOC[start..start + len]
    }

    /// The simulator's sample configuration with the section `[devices.NAME]` and its
    /// sub-tables replaced by `block`.
    fn with_section(name: &str, block: &str) -> Result<DevicesConfig, crate::ConfigError> {
        let header = format!("[devices.{name}]\n");
        let start = SAMPLE.find(&header).expect("the section");
        let end = SAMPLE[start + header.len()..]
            .find("\n[devices.")
            .map_or(SAMPLE.len(), |i| start + header.len() + i + 1);
        let text = format!("{}{block}\n{}", &SAMPLE[..start], &SAMPLE[end..]);
        DevicesConfig::from_toml_section(&text)
    }

    #[test]
    fn the_documented_encoder_example_resolves() {
        let block = doc_block("[devices.encoder_azimuth]\nrtu");
        let r = with_section("encoder_azimuth", block)
            .unwrap()
            .resolve()
            .unwrap();
        let p = r.encoder_azimuth.1;
        assert_eq!(p.counts_per_rev, 8192);
        assert_eq!(p.position, RegRef::input(0x10));
        assert_eq!(p.position_type, ValueType::I32);
        assert_eq!(p.word_order, WordOrder::LowFirst);
        assert_eq!((p.model, p.counts_per_rev_readback), (None, None));
    }

    #[test]
    fn the_documented_cia402_override_resolves() {
        let block = doc_block("[devices.motor_azimuth]\ntcp");
        let r = with_section("motor_azimuth", block)
            .unwrap()
            .resolve()
            .unwrap();
        let d = r.motor_azimuth.1;
        assert_eq!(d.status, RegRef::holding(0x1041));
        assert_eq!(d.target.address, 0x107A);
        assert_eq!(d.speed.unwrap().scale, 0.001);
        assert_eq!(
            d.move_to[4],
            Step::Write {
                register: 0x1040,
                value: controlword::NEW_SET_POINT
            }
        );
        // What was not overridden stays the base's.
        assert_eq!(d.flags, DriveDescription::cia402().flags);
        assert_eq!(d.stop, DriveDescription::cia402().stop);
    }

    #[test]
    fn a_described_drive_is_checked_by_key() {
        let block = "[devices.motor_azimuth]\nrtu = { bus = \"rs485\", unit = 1 }\n\
                     [devices.motor_azimuth.profile]\nname = \"cia402\"\n\
                     status = { table = \"holding\", address = 0x607A }\n\
                     flags = { in_position = { bit = 16 }, fault = { bit = 3 } }\n\
                     target = { type = \"f32\" }\n";
        let e = with_section("motor_azimuth", block).unwrap_err();
        let p: Vec<String> = e.issues.iter().map(|i| i.path.clone()).collect();
        for key in ["status", "flags.in_position", "target.type"] {
            let key = format!("devices.motor_azimuth.profile.{key}");
            assert!(p.contains(&key), "{key} not in {p:#?}");
        }
        let block = "[devices.motor_azimuth]\nrtu = { bus = \"rs485\", unit = 1 }\n\
                     profile = { name = \"acme\" }\n";
        let e = with_section("motor_azimuth", block).unwrap_err();
        assert_eq!(
            e.issues[0].reason,
            "unknown profile \"acme\" (known: default, cia402)"
        );
    }
}
