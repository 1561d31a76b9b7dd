//! A Modbus device's register map as the raw exchange reads it: every register its profile
//! names, and how the words of a read (or the values of a write) that cover it decode into
//! the device's quantities.

use std::fmt;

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
    /// one quantity per map entry they cover wholly, and one per entry they cut.
    pub(crate) fn decode(&self, table: Table, address: u16, words: &[u16]) -> Vec<MapQuantity> {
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
            let reading = if a >= first && b <= end {
                let regs = &words[(a - first) as usize..(b - first) as usize];
                e.meaning.read(regs)
            } else {
                Reading::Partial
            };
            out.push(MapQuantity {
                name: e.name,
                table,
                address: e.at.address,
                registers: e.registers,
                reading,
            });
        }
        out
    }

    /// The command-sequence steps a write of `values` from `address` matches.
    pub(crate) fn steps(&self, address: u16, values: &[u16]) -> Vec<StepMatch> {
        let mut out = Vec::new();
        for (i, v) in values.iter().enumerate() {
            let register = address.wrapping_add(i as u16);
            let sequences: Vec<&'static str> = self
                .steps
                .iter()
                .filter(|(r, value, _)| *r == register && value == v)
                .map(|(_, _, s)| *s)
                .collect();
            if !sequences.is_empty() {
                out.push(StepMatch {
                    register,
                    value: *v,
                    sequences,
                });
            }
        }
        out
    }
}

/// A value written to a holding register that is a step of a drive's command sequences.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StepMatch {
    /// The holding register.
    pub register: u16,
    /// The value written.
    pub value: u16,
    /// The sequences (`enable`, `move_to`, `stop`, `reset`) that write it there.
    pub sequences: Vec<&'static str>,
}

impl fmt::Display for StepMatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:#06x} to holding {:#06x} is a step of {}",
            self.value,
            self.register,
            self.sequences.join(", ")
        )
    }
}

/// One quantity of a device's register map, as the registers of an exchange give it.
#[derive(Debug, Clone, PartialEq)]
pub struct MapQuantity {
    /// The map entry's name (`position`, `status`, `speed`, ...).
    pub name: &'static str,
    /// The table its registers are in.
    pub table: Table,
    /// Its first register.
    pub address: u16,
    /// How many registers it takes.
    pub registers: u16,
    /// What the registers say.
    pub reading: Reading,
}

impl MapQuantity {
    /// Where the quantity is, as the raw command's requests name registers
    /// (`input 0x0000..=0x0001`).
    pub fn place(&self) -> String {
        format!(
            "{} {}",
            table_name(self.table),
            range(self.address, self.registers)
        )
    }
}

impl fmt::Display for MapQuantity {
    /// The value in words and units, then where it is.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.reading {
            Reading::Partial => write!(f, "only partly covered: ask for {}", self.place())?,
            r => write!(f, "{r}")?,
        }
        write!(f, "  ({})", self.place())
    }
}

/// The value of a map entry's registers.
#[derive(Debug, Clone, PartialEq)]
pub enum Reading {
    /// A position: raw counts, and degrees along the axis (`within` whether the counts lie
    /// in one revolution, `[0, counts_per_rev)`).
    Counts {
        /// The counts as the registers hold them.
        counts: f64,
        /// Degrees along the axis's direction.
        degrees: f64,
        /// The counts per revolution.
        counts_per_rev: u32,
    },
    /// A physical value in `unit`.
    Physical {
        /// The value, scaled.
        value: f64,
        /// Its unit.
        unit: &'static str,
    },
    /// A status word and each named flag of it.
    Flags {
        /// The word.
        word: u16,
        /// Each flag's name and whether it is set (after its polarity).
        flags: Vec<(&'static str, bool)>,
    },
    /// A 16-bit code (fault code, model number).
    Code(u16),
    /// A firmware version.
    Firmware {
        /// The high byte.
        major: u8,
        /// The low byte.
        minor: u8,
    },
    /// A 32-bit count.
    Count(u32),
    /// The registers do not decode as the entry's type.
    Invalid(String),
    /// The exchange covers only some of the entry's registers.
    Partial,
}

impl fmt::Display for Reading {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Counts {
                counts,
                degrees,
                counts_per_rev,
            } => {
                write!(f, "{counts} counts = {degrees:.6} deg")?;
                if !(0.0..f64::from(*counts_per_rev)).contains(counts) {
                    write!(f, ", outside [0, {counts_per_rev}) counts")?;
                }
                Ok(())
            }
            Self::Physical { value, unit } => write!(f, "{value} {unit}"),
            Self::Flags { word, flags } => {
                let set: Vec<String> = flags
                    .iter()
                    .map(|(name, on)| format!("{name} {}", if *on { "yes" } else { "no" }))
                    .collect();
                write!(f, "{word:#06x}: {}", set.join(", "))
            }
            Self::Code(c) => write!(f, "{c:#06x} ({c})"),
            Self::Firmware { major, minor } => write!(f, "{major}.{minor:02}"),
            Self::Count(n) => write!(f, "{n}"),
            Self::Invalid(e) => f.write_str(e),
            Self::Partial => f.write_str("only partly covered"),
        }
    }
}

impl Meaning {
    /// The value of `regs` (exactly the entry's registers).
    fn read(&self, regs: &[u16]) -> Reading {
        match self {
            Self::Counts {
                quantity,
                counts_per_rev,
                direction,
            } => match quantity.decode_raw(regs) {
                Err(e) => Reading::Invalid(e.to_string()),
                Ok(raw) => {
                    let cpr = f64::from(*counts_per_rev);
                    let along = match direction {
                        Direction::Forward => raw,
                        Direction::Reverse => (cpr - raw).rem_euclid(cpr),
                    };
                    Reading::Counts {
                        counts: raw,
                        degrees: along / cpr * 360.0,
                        counts_per_rev: *counts_per_rev,
                    }
                }
            },
            Self::Physical { quantity, unit } => match quantity.decode(regs) {
                Ok(value) => Reading::Physical { value, unit },
                Err(e) => Reading::Invalid(e.to_string()),
            },
            Self::Flags(flags) => Reading::Flags {
                word: regs[0],
                flags: flags
                    .iter()
                    .map(|(n, bit)| (*n, bit.get(regs[0])))
                    .collect(),
            },
            Self::Code => Reading::Code(regs[0]),
            Self::Firmware => Reading::Firmware {
                major: (regs[0] >> 8) as u8,
                minor: (regs[0] & 0xFF) as u8,
            },
            Self::Count32(order) => Reading::Count(order.join([regs[0], regs[1]])),
        }
    }
}

/// The table's name as the raw command takes it (`input`, `holding`).
pub fn table_name(table: Table) -> &'static str {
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
                .find(|q| q.name == n)
                .unwrap_or_else(|| panic!("{n} in {lines:?}"))
        };
        assert_eq!(
            find("position").to_string(),
            "4194304 counts = 90.000000 deg  (input 0x0000..=0x0001)"
        );
        assert_eq!(
            find("position").reading,
            Reading::Counts {
                counts: 4_194_304.0,
                degrees: 90.0,
                counts_per_rev: 1 << 24
            }
        );
        assert_eq!(
            find("status").to_string(),
            "0x0001: valid yes, error no  (input 0x0002)"
        );
        assert_eq!(
            find("status").reading,
            Reading::Flags {
                word: 1,
                flags: vec![("valid", true), ("error", false)]
            }
        );
        assert_eq!(
            find("counts_per_rev").to_string(),
            "only partly covered: ask for input 0x0003..=0x0004  (input 0x0003..=0x0004)"
        );
        assert_eq!(find("counts_per_rev").reading, Reading::Partial);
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
        assert_eq!(lines[0].name, "target");
        assert!(
            lines[0]
                .to_string()
                .starts_with("1152000 counts = 90.000000 deg"),
            "{lines:?}"
        );
        let step = map.steps(4, &[2]);
        assert_eq!(
            step,
            [StepMatch {
                register: 4,
                value: 2,
                sequences: vec!["stop"]
            }]
        );
        assert_eq!(
            step[0].to_string(),
            "0x0002 to holding 0x0004 is a step of stop"
        );
        assert!(map.steps(4, &[9]).is_empty());
        let speed = map.decode(Table::Holding, 2, &[1000]);
        assert_eq!(speed[0].to_string(), "10 deg/s  (holding 0x0002)");
        assert_eq!(
            speed[0].reading,
            Reading::Physical {
                value: 10.0,
                unit: "deg/s"
            }
        );
    }
}
