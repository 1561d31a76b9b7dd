//! Typed register maps: a quantity of a Modbus device described by table, address, type,
//! word and byte order, scale and offset; status as named bits with a polarity or multi-bit
//! fields with a table of values; and the layout checks a map must pass (no overlaps,
//! nothing past 0xFFFF, every field inside its register).
//!
//! Pure data and arithmetic: the drivers decode with it and the simulator encodes with it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;
use crate::modbus::{RegRef, Table, WordOrder};

/// How the raw bits of a quantity's registers are read as a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueType {
    /// One register, unsigned.
    U16,
    /// One register, two's complement.
    I16,
    /// Two registers, unsigned.
    #[default]
    U32,
    /// Two registers, two's complement.
    I32,
    /// Two registers, IEEE 754 single precision.
    F32,
    /// One register of four binary-coded decimal digits (0..=9999).
    Bcd16,
    /// Two registers of eight binary-coded decimal digits (0..=99 999 999).
    Bcd32,
    /// One register of reflected binary (Gray) code.
    Gray16,
    /// Two registers of reflected binary (Gray) code.
    Gray32,
}

impl ValueType {
    /// Returns how many registers a value of this type occupies.
    pub fn registers(self) -> u16 {
        match self {
            Self::U16 | Self::I16 | Self::Bcd16 | Self::Gray16 => 1,
            Self::U32 | Self::I32 | Self::F32 | Self::Bcd32 | Self::Gray32 => 2,
        }
    }

    /// Returns the smallest and largest raw value the type can carry.
    pub fn raw_range(self) -> (f64, f64) {
        match self {
            Self::U16 | Self::Gray16 => (0.0, 65_535.0),
            Self::I16 => (-32_768.0, 32_767.0),
            Self::U32 | Self::Gray32 => (0.0, 4_294_967_295.0),
            Self::I32 => (-2_147_483_648.0, 2_147_483_647.0),
            Self::F32 => (f64::from(f32::MIN), f64::from(f32::MAX)),
            Self::Bcd16 => (0.0, 9_999.0),
            Self::Bcd32 => (0.0, 99_999_999.0),
        }
    }
}

/// Order of the two bytes within each register on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ByteOrder {
    /// The high byte first, as Modbus specifies ("AB").
    #[default]
    HighFirst,
    /// The low byte first ("BA"), as some devices store it.
    LowFirst,
}

impl ByteOrder {
    /// Turns a register as it came off the wire into its value in this order (and back: the
    /// swap is its own inverse).
    pub fn apply(self, register: u16) -> u16 {
        match self {
            Self::HighFirst => register,
            Self::LowFirst => register.swap_bytes(),
        }
    }
}

/// Which way a raw count runs against the project's angle convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Counts increase with the angle.
    #[default]
    Forward,
    /// Counts decrease as the angle increases (an encoder mounted the other way round).
    Reverse,
}

/// One quantity of a device: where its registers are and how their bits become a physical
/// value, physical = raw × scale + offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quantity {
    /// The register table.
    pub table: Table,
    /// The first (lowest) register's zero-based address.
    pub address: u16,
    /// How the registers are read as a number.
    #[serde(rename = "type")]
    pub value_type: ValueType,
    /// Which of the two registers of a 32-bit type holds the high word.
    #[serde(default)]
    pub word_order: WordOrder,
    /// Order of the bytes within each register.
    #[serde(default)]
    pub byte_order: ByteOrder,
    /// Physical units per raw unit.
    #[serde(default = "one")]
    pub scale: f64,
    /// Physical value of raw zero.
    #[serde(default)]
    pub offset: f64,
}

fn one() -> f64 {
    1.0
}

impl Quantity {
    /// Describes a quantity of `value_type` at `at`, default orders, scale 1 and offset 0.
    pub fn new(at: RegRef, value_type: ValueType) -> Self {
        Self {
            table: at.table,
            address: at.address,
            value_type,
            word_order: WordOrder::HighFirst,
            byte_order: ByteOrder::HighFirst,
            scale: 1.0,
            offset: 0.0,
        }
    }

    /// Returns the quantity's first register.
    pub fn at(&self) -> RegRef {
        RegRef {
            table: self.table,
            address: self.address,
        }
    }

    /// Returns how many registers the quantity occupies.
    pub fn registers(&self) -> u16 {
        self.value_type.registers()
    }

    /// Returns the read request for the quantity's registers.
    pub fn read(&self) -> crate::modbus::Request {
        self.at().read(self.registers())
    }

    /// Decodes the registers (lowest address first) into the raw number.
    pub fn decode_raw(&self, regs: &[u16]) -> Result<f64, ProtocolError> {
        let n = usize::from(self.registers());
        if regs.len() != n {
            return Err(ProtocolError::Mismatch(format!(
                "{} registers for a {:?} value, expected {n}",
                regs.len(),
                self.value_type
            )));
        }
        let word = |i: usize| self.byte_order.apply(regs[i]);
        let wide = || self.word_order.join([word(0), word(1)]);
        Ok(match self.value_type {
            ValueType::U16 => f64::from(word(0)),
            ValueType::I16 => f64::from(word(0) as i16),
            ValueType::U32 => f64::from(wide()),
            ValueType::I32 => f64::from(wide() as i32),
            ValueType::F32 => {
                let v = f32::from_bits(wide());
                if !v.is_finite() {
                    return Err(ProtocolError::Garbled {
                        what: "float32 register value",
                        detail: format!("{v} is not a number"),
                    });
                }
                f64::from(v)
            }
            ValueType::Bcd16 => f64::from(from_bcd(u32::from(word(0)))?),
            ValueType::Bcd32 => f64::from(from_bcd(wide())?),
            ValueType::Gray16 => f64::from(from_gray(u32::from(word(0)))),
            ValueType::Gray32 => f64::from(from_gray(wide())),
        })
    }

    /// Decodes the registers into the physical value.
    pub fn decode(&self, regs: &[u16]) -> Result<f64, ProtocolError> {
        Ok(self.decode_raw(regs)? * self.scale + self.offset)
    }

    /// Encodes a raw number (rounded to the type's integer) into registers, lowest address
    /// first; a number the type cannot carry is out of range.
    pub fn encode_raw(&self, raw: f64) -> Result<Vec<u16>, ProtocolError> {
        let (min, max) = self.value_type.raw_range();
        let r = if self.value_type == ValueType::F32 {
            raw
        } else {
            raw.round()
        };
        if !r.is_finite() || r < min || r > max {
            return Err(ProtocolError::OutOfRange {
                quantity: "raw register value",
                value: raw,
                min,
                max,
            });
        }
        let word = |w: u16| self.byte_order.apply(w);
        let wide = |v: u32| self.word_order.split(v).map(word).to_vec();
        Ok(match self.value_type {
            ValueType::U16 => vec![word(r as u16)],
            ValueType::I16 => vec![word(r as i16 as u16)],
            ValueType::U32 => wide(r as u32),
            ValueType::I32 => wide(r as i32 as u32),
            ValueType::F32 => wide((r as f32).to_bits()),
            ValueType::Bcd16 => vec![word(to_bcd(r as u32) as u16)],
            ValueType::Bcd32 => wide(to_bcd(r as u32)),
            ValueType::Gray16 => vec![word(to_gray(r as u32) as u16)],
            ValueType::Gray32 => wide(to_gray(r as u32)),
        })
    }

    /// Encodes a physical value: raw = (physical − offset) / scale.
    pub fn encode(&self, physical: f64) -> Result<Vec<u16>, ProtocolError> {
        self.encode_raw((physical - self.offset) / self.scale)
    }
}

fn from_bcd(v: u32) -> Result<u32, ProtocolError> {
    let mut out = 0u32;
    for shift in (0..32).step_by(4).rev() {
        let digit = (v >> shift) & 0xF;
        if digit > 9 {
            return Err(ProtocolError::Garbled {
                what: "BCD register value",
                detail: format!("{v:#x} has a nibble {digit:#x} above 9"),
            });
        }
        out = out * 10 + digit;
    }
    Ok(out)
}

fn to_bcd(mut v: u32) -> u32 {
    let mut out = 0u32;
    for shift in (0..32).step_by(4) {
        out |= (v % 10) << shift;
        v /= 10;
    }
    out
}

fn from_gray(mut g: u32) -> u32 {
    let mut shift = 1;
    while shift < 32 {
        g ^= g >> shift;
        shift <<= 1;
    }
    g
}

fn to_gray(v: u32) -> u32 {
    v ^ (v >> 1)
}

/// One status flag: a bit of a status register and the level that means "true".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusBit {
    /// Bit number, 0..=15.
    pub bit: u8,
    /// The flag is true when the bit is clear (an inverted "not ready" style bit).
    #[serde(default)]
    pub active_low: bool,
}

impl StatusBit {
    /// Describes a flag that is true when bit `bit` is set.
    pub const fn high(bit: u8) -> Self {
        Self {
            bit,
            active_low: false,
        }
    }

    /// Reads the flag from a status word.
    pub fn get(&self, word: u16) -> bool {
        let set = self.bit < 16 && word & (1 << self.bit) != 0;
        set != self.active_low
    }

    /// Sets the flag in a status word being built.
    pub fn put(&self, word: u16, on: bool) -> u16 {
        if self.bit > 15 {
            return word;
        }
        if on != self.active_low {
            word | (1 << self.bit)
        } else {
            word & !(1 << self.bit)
        }
    }
}

/// A multi-bit field of a status register (such as a drive's state) and the names of its
/// values.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusField {
    /// Lowest bit of the field, 0..=15.
    pub shift: u8,
    /// Number of bits, 1..=16 − shift.
    pub width: u8,
    /// Meaning of each value, by name.
    pub values: BTreeMap<String, u16>,
}

impl StatusField {
    /// Returns the field's raw value in a status word.
    pub fn raw(&self, word: u16) -> u16 {
        let mask = ((1u32 << self.width.min(16)) - 1) as u16;
        (word >> self.shift.min(15)) & mask
    }

    /// Returns the name of the field's value in a status word, if the table names it.
    pub fn name(&self, word: u16) -> Option<&str> {
        let raw = self.raw(word);
        self.values
            .iter()
            .find(|(_, v)| **v == raw)
            .map(|(k, _)| k.as_str())
    }

    /// Lists what is wrong with the field: bits past 15, values that do not fit its width.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.width == 0 || u16::from(self.shift) + u16::from(self.width) > 16 {
            out.push(format!(
                "bits {}..{} do not fit a 16-bit register",
                self.shift,
                u16::from(self.shift) + u16::from(self.width)
            ));
            return out;
        }
        let max = (1u32 << self.width) - 1;
        for (name, v) in &self.values {
            if u32::from(*v) > max {
                out.push(format!(
                    "value {name} = {v} does not fit {} bits (at most {max})",
                    self.width
                ));
            }
        }
        out
    }
}

/// Serde form of a register a device may not have: a `{ table, address }` table, or the
/// string `"none"` when the device lacks it (written out the same way, so that a profile
/// survives being merged as TOML).
pub mod optional_register {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::modbus::RegRef;

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Form {
        At(RegRef),
        Absent(String),
    }

    /// Writes `None` as `"none"`.
    pub fn serialize<S: Serializer>(v: &Option<RegRef>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(r) => Form::At(*r).serialize(s),
            None => Form::Absent("none".into()).serialize(s),
        }
    }

    /// Reads a register table, or `"none"` for a register the device does not have.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<RegRef>, D::Error> {
        match Form::deserialize(d) {
            Ok(Form::At(r)) => Ok(Some(r)),
            Ok(Form::Absent(s)) if s == "none" => Ok(None),
            _ => Err(serde::de::Error::custom(
                "expected { table = \"input\"|\"holding\", address = N } or \"none\"",
            )),
        }
    }
}

/// One entry of a device's register map, for the layout check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapEntry {
    /// The entry's key (as the configuration names it).
    pub key: String,
    /// Its first register.
    pub at: RegRef,
    /// How many registers it occupies.
    pub registers: u16,
}

/// Lists the layout problems of a register map, each with the key it concerns: entries that
/// run past register 0xFFFF and entries whose registers overlap another's.
pub fn layout_problems(entries: &[MapEntry]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let end = |e: &MapEntry| u32::from(e.at.address) + u32::from(e.registers);
    for (i, e) in entries.iter().enumerate() {
        if end(e) > 0x1_0000 {
            out.push((
                e.key.clone(),
                format!(
                    "{} registers from {:#06x} run past 0xFFFF",
                    e.registers, e.at.address
                ),
            ));
        }
        for other in &entries[..i] {
            let overlaps = other.at.table == e.at.table
                && u32::from(e.at.address) < end(other)
                && u32::from(other.at.address) < end(e);
            if overlaps {
                out.push((
                    e.key.clone(),
                    format!(
                        "registers {:#06x}..={:#06x} overlap {} ({:#06x}..={:#06x})",
                        e.at.address,
                        end(e) - 1,
                        other.key,
                        other.at.address,
                        end(other) - 1
                    ),
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn q(value_type: ValueType) -> Quantity {
        Quantity::new(RegRef::input(0x10), value_type)
    }

    #[test]
    fn integer_types_and_orders() {
        assert_eq!(q(ValueType::U16).decode_raw(&[0xFFFF]).unwrap(), 65535.0);
        assert_eq!(q(ValueType::I16).decode_raw(&[0xFFFF]).unwrap(), -1.0);
        assert_eq!(
            q(ValueType::U32).decode_raw(&[0x0012, 0xD687]).unwrap(),
            1_234_567.0
        );
        let low = Quantity {
            word_order: WordOrder::LowFirst,
            ..q(ValueType::I32)
        };
        assert_eq!(low.encode_raw(-2.0).unwrap(), [0xFFFE, 0xFFFF]);
        assert_eq!(low.decode_raw(&[0xFFFE, 0xFFFF]).unwrap(), -2.0);
        let swapped = Quantity {
            byte_order: ByteOrder::LowFirst,
            ..q(ValueType::U16)
        };
        assert_eq!(swapped.decode_raw(&[0x3412]).unwrap(), f64::from(0x1234));
        assert!(matches!(
            q(ValueType::U32).decode_raw(&[1]),
            Err(ProtocolError::Mismatch(_))
        ));
    }

    #[test]
    fn float_bcd_and_gray() {
        // 1.5f32 = 0x3FC0_0000.
        assert_eq!(q(ValueType::F32).decode_raw(&[0x3FC0, 0]).unwrap(), 1.5);
        assert_eq!(q(ValueType::F32).encode_raw(1.5).unwrap(), [0x3FC0, 0]);
        assert!(q(ValueType::F32).decode_raw(&[0x7FC0, 0]).is_err());
        assert_eq!(q(ValueType::Bcd16).decode_raw(&[0x1234]).unwrap(), 1234.0);
        assert_eq!(q(ValueType::Bcd16).encode_raw(9876.0).unwrap(), [0x9876]);
        assert!(q(ValueType::Bcd16).decode_raw(&[0x12A4]).is_err());
        assert_eq!(
            q(ValueType::Bcd32).decode_raw(&[0x0012, 0x3456]).unwrap(),
            123_456.0
        );
        // Gray code of 2 is 3, of 3 is 2.
        assert_eq!(q(ValueType::Gray16).decode_raw(&[3]).unwrap(), 2.0);
        assert_eq!(q(ValueType::Gray16).encode_raw(3.0).unwrap(), [2]);
    }

    #[test]
    fn scale_offset_and_range() {
        let speed = Quantity {
            scale: 0.01,
            ..q(ValueType::U16)
        };
        assert_eq!(speed.encode(10.0).unwrap(), [1000]);
        assert!((speed.decode(&[1000]).unwrap() - 10.0).abs() < 1e-12);
        let temp = Quantity {
            scale: 0.1,
            offset: -40.0,
            ..q(ValueType::I16)
        };
        assert!((temp.decode(&[650]).unwrap() - 25.0).abs() < 1e-9);
        assert!(matches!(
            speed.encode(1000.0),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(q(ValueType::Bcd16).encode_raw(10_000.0).is_err());
        assert!(q(ValueType::U32).encode_raw(-1.0).is_err());
    }

    proptest! {
        #[test]
        fn every_integer_type_round_trips(v in any::<u32>(), t in 0usize..8, lo in any::<bool>(), bo in any::<bool>()) {
            let types = [
                ValueType::U16, ValueType::I16, ValueType::U32, ValueType::I32,
                ValueType::Bcd16, ValueType::Bcd32, ValueType::Gray16, ValueType::Gray32,
            ];
            let value_type = types[t];
            let (min, max) = value_type.raw_range();
            let raw = min + (f64::from(v) % (max - min + 1.0)).floor();
            let quantity = Quantity {
                word_order: if lo { WordOrder::LowFirst } else { WordOrder::HighFirst },
                byte_order: if bo { ByteOrder::LowFirst } else { ByteOrder::HighFirst },
                ..q(value_type)
            };
            let regs = quantity.encode_raw(raw).unwrap();
            prop_assert_eq!(regs.len(), usize::from(value_type.registers()));
            prop_assert_eq!(quantity.decode_raw(&regs).unwrap(), raw);
        }
    }

    #[test]
    fn status_bits_with_polarity_and_fields() {
        let ready = StatusBit {
            bit: 3,
            active_low: true,
        };
        assert!(ready.get(0));
        assert!(!ready.get(0b1000));
        assert_eq!(ready.put(0xFFFF, true), 0xFFF7);
        assert_eq!(StatusBit::high(0).put(0, true), 1);
        let state = StatusField {
            shift: 4,
            width: 3,
            values: BTreeMap::from([("idle".into(), 0), ("moving".into(), 2)]),
        };
        assert_eq!(state.raw(0b0010_0000), 2);
        assert_eq!(state.name(0b0010_0000), Some("moving"));
        assert_eq!(state.name(0b0111_0000), None);
        assert!(state.problems().is_empty());
        let bad = StatusField {
            shift: 14,
            width: 3,
            values: BTreeMap::new(),
        };
        assert_eq!(bad.problems(), ["bits 14..17 do not fit a 16-bit register"]);
        let bad = StatusField {
            shift: 0,
            width: 2,
            values: BTreeMap::from([("fault".into(), 4)]),
        };
        assert_eq!(
            bad.problems(),
            ["value fault = 4 does not fit 2 bits (at most 3)"]
        );
    }

    #[test]
    fn layout_rejects_overlaps_and_values_past_0xffff() {
        let entry = |key: &str, at: RegRef, registers| MapEntry {
            key: key.into(),
            at,
            registers,
        };
        let ok = [
            entry("position", RegRef::input(0x10), 2),
            entry("status", RegRef::input(0x18), 1),
            entry("target", RegRef::holding(0x10), 2),
        ];
        assert!(layout_problems(&ok).is_empty());
        let bad = [
            entry("position", RegRef::input(0x10), 2),
            entry("status", RegRef::input(0x11), 1),
            entry("counts", RegRef::input(0xFFFF), 2),
        ];
        assert_eq!(
            layout_problems(&bad),
            [
                (
                    "status".to_string(),
                    "registers 0x0011..=0x0011 overlap position (0x0010..=0x0011)".to_string()
                ),
                (
                    "counts".to_string(),
                    "2 registers from 0xffff run past 0xFFFF".to_string()
                ),
            ]
        );
    }

    #[test]
    fn toml_form() {
        let q: Quantity = toml::from_str(
            "table = \"input\"\naddress = 0x10\ntype = \"i32\"\nword_order = \"low_first\"\n\
             scale = 0.5\n",
        )
        .unwrap();
        assert_eq!(q.value_type, ValueType::I32);
        assert_eq!(q.word_order, WordOrder::LowFirst);
        assert_eq!(q.byte_order, ByteOrder::HighFirst);
        assert_eq!(q.scale, 0.5);
        let e = toml::from_str::<Quantity>("table = \"input\"\naddress = 1\ntype = \"u64\"\n")
            .unwrap_err();
        assert!(e.to_string().contains("u64"), "{e}");
    }
}
