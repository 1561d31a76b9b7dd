//! A Modbus device's register map as the raw exchange reads it: every register its profile
//! names, and how the words of a read (or the values of a write) that cover it decode into
//! the device's quantities.

use diflux_protocol::drive::{DriveDescription, Step};
use diflux_protocol::encoder::EncoderProfile;
use diflux_protocol::inclinometer::TiltRegisters;
use diflux_protocol::modbus::{RegRef, Table, WordOrder};
use diflux_protocol::regmap::{Direction, Quantity, StatusBit};

/// What the registers of one map entry mean.
#[derive(Debug, Clone)]
enum Meaning {
    /// A position in counts of a circle of `counts_per_rev`, counted the way `direction` says.
    Counts {
        quantity: Quantity,
        counts_per_rev: u32,
        direction: Direction,
    },
    /// A physical value in `unit`.
    Physical {
        quantity: Quantity,
        unit: &'static str,
    },
    /// A status word of named flags.
    Flags(Vec<(&'static str, StatusBit)>),
    /// A 16-bit code (fault code, model number).
    Code,
    /// A firmware version, major in the high byte.
    Firmware,
    /// A 32-bit unsigned count in two registers.
    Count32(WordOrder),
}

/// One entry of a register map.
#[derive(Debug, Clone)]
struct Entry {
    name: &'static str,
    at: RegRef,
    registers: u16,
    meaning: Meaning,
}

/// The register map of one Modbus device, and the command sequences' writes of a drive.
#[derive(Debug, Clone, Default)]
pub(crate) struct RegisterMap {
    entries: Vec<Entry>,
    /// Each constant a drive's sequences write: register, value, the sequence's name.
    steps: Vec<(u16, u16, &'static str)>,
}

fn quantity_entry(name: &'static str, q: Quantity, meaning: Meaning) -> Entry {
    Entry {
        name,
        at: q.at(),
        registers: q.registers(),
        meaning,
    }
}

fn word_entry(name: &'static str, at: RegRef, meaning: Meaning) -> Entry {
    let registers = if matches!(meaning, Meaning::Count32(_)) {
        2
    } else {
        1
    };
    Entry {
        name,
        at,
        registers,
        meaning,
    }
}

/// The entries of the registers a profile has, of those it may leave out (`None`).
fn present<const N: usize>(
    optional: [(&'static str, Option<RegRef>, Meaning); N],
) -> impl Iterator<Item = Entry> {
    optional
        .into_iter()
        .filter_map(|(name, at, meaning)| at.map(|at| word_entry(name, at, meaning)))
}

impl RegisterMap {
    /// The map of a motor drive: positions, speed, acceleration, status flags, fault code,
    /// identity, and the constants its command sequences write.
    pub(crate) fn drive(d: &DriveDescription) -> Self {
        let counts = |q: Quantity| Meaning::Counts {
            quantity: q,
            counts_per_rev: d.counts_per_rev,
            direction: Direction::Forward,
        };
        let mut entries = vec![
            quantity_entry("target", d.target, counts(d.target)),
            quantity_entry(
                "actual_position",
                d.actual_position,
                counts(d.actual_position),
            ),
        ];
        for (name, q, unit) in [
            ("speed", d.speed, "deg/s"),
            ("acceleration", d.acceleration, "deg/s²"),
        ] {
            if let Some(q) = q {
                entries.push(quantity_entry(
                    name,
                    q,
                    Meaning::Physical { quantity: q, unit },
                ));
            }
        }
        let f = &d.flags;
        let flags: Vec<(&'static str, StatusBit)> = [
            ("moving", f.moving),
            ("in_position", Some(f.in_position)),
            ("fault", Some(f.fault)),
            ("stall", f.stall),
            ("homed", f.homed),
        ]
        .into_iter()
        .filter_map(|(n, b)| b.map(|b| (n, b)))
        .collect();
        entries.push(word_entry("status", d.status, Meaning::Flags(flags)));
        let optional = [
            ("fault_code", d.fault_code, Meaning::Code),
            ("model", d.model, Meaning::Code),
            ("firmware", d.firmware, Meaning::Firmware),
        ];
        entries.extend(present(optional));
        let mut steps = Vec::new();
        for (name, seq) in [
            ("enable", &d.enable),
            ("move_to", &d.move_to),
            ("stop", &d.stop),
            ("reset", &d.reset),
        ] {
            for step in seq {
                if let Step::Write { register, value } = step {
                    steps.push((*register, *value, name));
                }
            }
        }
        Self { entries, steps }
    }

    /// The map of an absolute encoder: position, status, counts-per-revolution readback and
    /// identity, each only where the profile has the register.
    pub(crate) fn encoder(p: &EncoderProfile) -> Self {
        let q = p.position_quantity();
        let mut entries = vec![
            quantity_entry(
                "position",
                q,
                Meaning::Counts {
                    quantity: q,
                    counts_per_rev: p.counts_per_rev,
                    direction: p.direction,
                },
            ),
            word_entry(
                "status",
                p.status,
                Meaning::Flags(vec![
                    ("valid", StatusBit::high(p.bit_valid)),
                    ("error", StatusBit::high(p.bit_error)),
                ]),
            ),
        ];
        let optional = [
            (
                "counts_per_rev",
                p.counts_per_rev_readback,
                Meaning::Count32(p.word_order),
            ),
            ("model", p.model, Meaning::Code),
            ("firmware", p.firmware, Meaning::Firmware),
        ];
        entries.extend(present(optional));
        Self {
            entries,
            steps: Vec::new(),
        }
    }

    /// The map of a Modbus inclinometer: both dips, the temperature, the status flags and
    /// identity, each only where the profile has the register.
    pub(crate) fn inclinometer(t: &TiltRegisters) -> Self {
        let physical = |q: Quantity, unit| Meaning::Physical { quantity: q, unit };
        let mut entries = vec![
            quantity_entry("x", t.x, physical(t.x, "arcsec")),
            quantity_entry("y", t.y, physical(t.y, "arcsec")),
        ];
        if let Some(q) = t.temperature {
            entries.push(quantity_entry("temperature", q, physical(q, "°C")));
        }
        if let Some(at) = t.status {
            let flags = [
                ("x_out_of_range", t.x_out_of_range),
                ("y_out_of_range", t.y_out_of_range),
                ("fault", t.fault),
            ]
            .into_iter()
            .filter_map(|(n, b)| b.map(|b| (n, b)))
            .collect();
            entries.push(word_entry("status", at, Meaning::Flags(flags)));
        }
        let optional = [
            ("model", t.model, Meaning::Code),
            ("firmware", t.firmware, Meaning::Firmware),
        ];
        entries.extend(present(optional));
        Self {
            entries,
            steps: Vec::new(),
        }
    }

    /// Decodes the words of `table` from `address` (a read's reply, or a write's values):
    /// one line per map entry they cover wholly, and one per entry they cut.
    pub(crate) fn decode(
        &self,
        table: Table,
        address: u16,
        words: &[u16],
    ) -> Vec<(String, String)> {
        let first = u32::from(address);
        let end = first + words.len() as u32;
        let mut out = Vec::new();
        for e in self.entries.iter().filter(|e| e.at.table == table) {
            let (a, b) = (
                u32::from(e.at.address),
                u32::from(e.at.address) + u32::from(e.registers),
            );
            if b <= first || a >= end {
                continue;
            }
            let place = format!("{} {}", table_name(table), range(e.at.address, e.registers));
            let text = if a >= first && b <= end {
                let regs = &words[(a - first) as usize..(b - first) as usize];
                e.meaning.describe(regs)
            } else {
                format!("only partly covered: ask for {place}")
            };
            out.push((e.name.to_string(), format!("{text}  ({place})")));
        }
        out
    }

    /// Names the command-sequence steps a write of `values` from `address` matches.
    pub(crate) fn steps(&self, address: u16, values: &[u16]) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for (i, v) in values.iter().enumerate() {
            let register = address.wrapping_add(i as u16);
            let seqs: Vec<&str> = self
                .steps
                .iter()
                .filter(|(r, value, _)| *r == register && value == v)
                .map(|(_, _, s)| *s)
                .collect();
            if !seqs.is_empty() {
                out.push((
                    "step".to_string(),
                    format!(
                        "{v:#06x} to holding {register:#06x} is a step of {}",
                        seqs.join(", ")
                    ),
                ));
            }
        }
        out
    }
}

impl Meaning {
    /// The value of `regs` (exactly the entry's registers) in words and units.
    fn describe(&self, regs: &[u16]) -> String {
        match self {
            Self::Counts {
                quantity,
                counts_per_rev,
                direction,
            } => match quantity.decode_raw(regs) {
                Err(e) => e.to_string(),
                Ok(raw) => {
                    let cpr = f64::from(*counts_per_rev);
                    let along = match direction {
                        Direction::Forward => raw,
                        Direction::Reverse => (cpr - raw).rem_euclid(cpr),
                    };
                    let within = if (0.0..cpr).contains(&raw) {
                        String::new()
                    } else {
                        format!(", outside [0, {}) counts", counts_per_rev)
                    };
                    format!("{raw} counts = {:.6} deg{within}", along / cpr * 360.0)
                }
            },
            Self::Physical { quantity, unit } => match quantity.decode(regs) {
                Ok(v) => format!("{v} {unit}"),
                Err(e) => e.to_string(),
            },
            Self::Flags(flags) => {
                let word = regs[0];
                let set: Vec<String> = flags
                    .iter()
                    .map(|(name, bit)| {
                        format!("{name} {}", if bit.get(word) { "yes" } else { "no" })
                    })
                    .collect();
                format!("{word:#06x}: {}", set.join(", "))
            }
            Self::Code => format!("{:#06x} ({})", regs[0], regs[0]),
            Self::Firmware => format!("{}.{:02}", regs[0] >> 8, regs[0] & 0xFF),
            Self::Count32(order) => format!("{}", order.join([regs[0], regs[1]])),
        }
    }
}

/// The table's name as the raw command takes it.
pub(crate) fn table_name(table: Table) -> &'static str {
    match table {
        Table::Input => "input",
        Table::Holding => "holding",
    }
}

fn range(address: u16, registers: u16) -> String {
    if registers <= 1 {
        format!("{address:#06x}")
    } else {
        format!(
            "{address:#06x}..={:#06x}",
            u32::from(address) + u32::from(registers) - 1
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_protocol::motor::MotorProfile;

    #[test]
    fn an_encoder_read_decodes_position_and_status_and_names_a_cut_entry() {
        let p = EncoderProfile::default();
        let map = RegisterMap::encoder(&p);
        // 0x0040_0000 = a quarter of 2^24 counts; status valid.
        let lines = map.decode(Table::Input, 0, &[0x0040, 0x0000, 0x0001, 0x0100]);
        let find = |n: &str| {
            lines
                .iter()
                .find(|(k, _)| k == n)
                .map(|(_, v)| v.clone())
                .unwrap_or_else(|| panic!("{n} in {lines:?}"))
        };
        assert_eq!(
            find("position"),
            "4194304 counts = 90.000000 deg  (input 0x0000..=0x0001)"
        );
        assert_eq!(
            find("status"),
            "0x0001: valid yes, error no  (input 0x0002)"
        );
        assert_eq!(
            find("counts_per_rev"),
            "only partly covered: ask for input 0x0003..=0x0004  (input 0x0003..=0x0004)"
        );
        // Holding registers are another table: nothing of the encoder there.
        assert!(map.decode(Table::Holding, 0, &[1, 2, 3]).is_empty());
    }

    #[test]
    fn a_drive_write_names_the_quantity_and_the_step() {
        let d = MotorProfile::default().description();
        let map = RegisterMap::drive(&d);
        // 1 152 000 counts = 90° of 4 608 000.
        let lines = map.decode(Table::Holding, 0, &[0x0011, 0x9400]);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert_eq!(lines[0].0, "target");
        assert!(
            lines[0].1.starts_with("1152000 counts = 90.000000 deg"),
            "{lines:?}"
        );
        assert_eq!(
            map.steps(4, &[2]),
            [(
                "step".to_string(),
                "0x0002 to holding 0x0004 is a step of stop".to_string()
            )]
        );
        assert!(map.steps(4, &[9]).is_empty());
        let speed = map.decode(Table::Holding, 2, &[1000]);
        assert_eq!(speed[0].1, "10 deg/s  (holding 0x0002)");
    }
}
