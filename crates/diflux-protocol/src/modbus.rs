//! Modbus application PDUs (functions 0x03, 0x04, 0x06, 0x10), RTU framing with CRC-16 and TCP
//! framing with the MBAP header, plus 32-bit values split over two registers.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::error::{ExceptionCode, ProtocolError, garbled};

/// Function code: read holding registers.
pub const FC_READ_HOLDING: u8 = 0x03;
/// Function code: read input registers.
pub const FC_READ_INPUT: u8 = 0x04;
/// Function code: write single register.
pub const FC_WRITE_SINGLE: u8 = 0x06;
/// Function code: write multiple registers.
pub const FC_WRITE_MULTIPLE: u8 = 0x10;
/// Most registers one read may ask for (Modbus application protocol limit).
pub const MAX_READ: u16 = 125;
/// Most registers one write-multiple may carry.
pub const MAX_WRITE: u16 = 123;

/// Which register table a value lives in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Table {
    /// Read/write holding registers (read with 0x03).
    Holding,
    /// Read-only input registers (read with 0x04).
    Input,
}

/// A register address in a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegRef {
    /// The table.
    pub table: Table,
    /// Zero-based register address (the address on the wire).
    pub address: u16,
}

impl RegRef {
    /// An input register.
    pub const fn input(address: u16) -> Self {
        Self {
            table: Table::Input,
            address,
        }
    }

    /// A holding register.
    pub const fn holding(address: u16) -> Self {
        Self {
            table: Table::Holding,
            address,
        }
    }

    /// The read request for `count` registers starting here.
    pub fn read(&self, count: u16) -> Request {
        match self.table {
            Table::Holding => Request::ReadHolding {
                address: self.address,
                count,
            },
            Table::Input => Request::ReadInput {
                address: self.address,
                count,
            },
        }
    }
}

/// The reads that fetch `ranges` (each a first register and a count): one read per run of
/// adjacent or overlapping ranges in one table, never across an unmapped hole, at most
/// [`MAX_READ`] registers each. Runs come in the order of their first listed range, so a
/// caller that lists status before position reads it first.
pub fn covering_reads(ranges: &[(RegRef, u16)]) -> Vec<(RegRef, u16)> {
    let mut order: Vec<usize> = (0..ranges.len()).collect();
    order.sort_by_key(|&i| (ranges[i].0.table == Table::Input, ranges[i].0.address));
    // (first listed index, table, start, end exclusive)
    let mut runs: Vec<(usize, Table, u32, u32)> = Vec::new();
    for i in order {
        let (r, n) = ranges[i];
        let (start, end) = (u32::from(r.address), u32::from(r.address) + u32::from(n));
        match runs.last_mut() {
            Some((first, table, s, e))
                if *table == r.table && start <= *e && end.max(*e) - *s <= u32::from(MAX_READ) =>
            {
                *e = end.max(*e);
                *first = (*first).min(i);
            }
            _ => runs.push((i, r.table, start, end)),
        }
    }
    runs.sort_by_key(|run| run.0);
    runs.into_iter()
        .map(|(_, table, s, e)| {
            let at = RegRef {
                table,
                address: s as u16,
            };
            (at, (e - s) as u16)
        })
        .collect()
}

/// Order of the two 16-bit registers that carry a 32-bit value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WordOrder {
    /// The register at the lower address holds the high 16 bits (big-endian words, "ABCD").
    #[default]
    HighFirst,
    /// The register at the lower address holds the low 16 bits ("CDAB").
    LowFirst,
}

impl WordOrder {
    /// Splits a 32-bit value into two registers in this order.
    pub fn split(self, v: u32) -> [u16; 2] {
        let hi = (v >> 16) as u16;
        let lo = v as u16;
        match self {
            Self::HighFirst => [hi, lo],
            Self::LowFirst => [lo, hi],
        }
    }

    /// Joins two registers (lower address first) into a 32-bit value.
    pub fn join(self, regs: [u16; 2]) -> u32 {
        let (hi, lo) = match self {
            Self::HighFirst => (regs[0], regs[1]),
            Self::LowFirst => (regs[1], regs[0]),
        };
        (u32::from(hi) << 16) | u32::from(lo)
    }

    /// Splits a signed 32-bit value (two's complement).
    pub fn split_i32(self, v: i32) -> [u16; 2] {
        self.split(v as u32)
    }

    /// Joins two registers into a signed 32-bit value (two's complement).
    pub fn join_i32(self, regs: [u16; 2]) -> i32 {
        self.join(regs) as i32
    }
}

/// A Modbus request PDU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// 0x03: read `count` holding registers from `address`.
    ReadHolding {
        /// First register.
        address: u16,
        /// Number of registers (1..=125).
        count: u16,
    },
    /// 0x04: read `count` input registers from `address`.
    ReadInput {
        /// First register.
        address: u16,
        /// Number of registers (1..=125).
        count: u16,
    },
    /// 0x06: write one holding register.
    WriteSingle {
        /// Register.
        address: u16,
        /// Value.
        value: u16,
    },
    /// 0x10: write consecutive holding registers.
    WriteMultiple {
        /// First register.
        address: u16,
        /// Values (1..=123).
        values: Vec<u16>,
    },
}

impl Request {
    /// The function code.
    pub fn function(&self) -> u8 {
        match self {
            Self::ReadHolding { .. } => FC_READ_HOLDING,
            Self::ReadInput { .. } => FC_READ_INPUT,
            Self::WriteSingle { .. } => FC_WRITE_SINGLE,
            Self::WriteMultiple { .. } => FC_WRITE_MULTIPLE,
        }
    }

    /// The PDU bytes (function code and data).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = vec![self.function()];
        match self {
            Self::ReadHolding { address, count } | Self::ReadInput { address, count } => {
                out.extend_from_slice(&address.to_be_bytes());
                out.extend_from_slice(&count.to_be_bytes());
            }
            Self::WriteSingle { address, value } => {
                out.extend_from_slice(&address.to_be_bytes());
                out.extend_from_slice(&value.to_be_bytes());
            }
            Self::WriteMultiple { address, values } => {
                out.extend_from_slice(&address.to_be_bytes());
                out.extend_from_slice(&(values.len() as u16).to_be_bytes());
                out.push((values.len() * 2) as u8);
                for v in values {
                    out.extend_from_slice(&v.to_be_bytes());
                }
            }
        }
        out
    }

    /// Parses a request PDU (device side). Limits on counts are checked here; a request that
    /// breaks them is `IllegalDataValue` in Modbus terms, reported as `OutOfRange`.
    pub fn decode(pdu: &[u8]) -> Result<Self, ProtocolError> {
        let Some(&function) = pdu.first() else {
            return Err(truncated("Modbus request", 1, 0));
        };
        let word = |i: usize| u16::from_be_bytes([pdu[i], pdu[i + 1]]);
        match function {
            FC_READ_HOLDING | FC_READ_INPUT | FC_WRITE_SINGLE => {
                exact_len("Modbus request", pdu, 5)?;
                let (a, b) = (word(1), word(3));
                Ok(match function {
                    FC_READ_HOLDING => Self::ReadHolding {
                        address: a,
                        count: check_count(b, MAX_READ)?,
                    },
                    FC_READ_INPUT => Self::ReadInput {
                        address: a,
                        count: check_count(b, MAX_READ)?,
                    },
                    _ => Self::WriteSingle {
                        address: a,
                        value: b,
                    },
                })
            }
            FC_WRITE_MULTIPLE => {
                if pdu.len() < 6 {
                    return Err(truncated("Modbus request", 6, pdu.len()));
                }
                let address = word(1);
                let count = check_count(word(3), MAX_WRITE)?;
                let bytes = pdu[5] as usize;
                if bytes != 2 * count as usize {
                    return Err(garbled(
                        "Modbus request",
                        format!("byte count {bytes} for {count} registers"),
                    ));
                }
                exact_len("Modbus request", pdu, 6 + bytes)?;
                let values = (0..count as usize).map(|i| word(6 + 2 * i)).collect();
                Ok(Self::WriteMultiple { address, values })
            }
            f => Err(ProtocolError::UnsupportedFunction(f)),
        }
    }

    /// Length of the whole RTU frame (unit, PDU, CRC) of the request starting at `buf`, or
    /// `None` while too few bytes are there to tell.
    pub fn rtu_frame_len(buf: &[u8]) -> Option<Result<usize, ProtocolError>> {
        let function = *buf.get(1)?;
        Some(match function {
            FC_READ_HOLDING | FC_READ_INPUT | FC_WRITE_SINGLE => Ok(8),
            FC_WRITE_MULTIPLE => return buf.get(6).map(|&n| Ok(9 + n as usize)),
            f => Err(ProtocolError::UnsupportedFunction(f)),
        })
    }
}

/// Describes the request in words with its register range, as error messages name it: "read
/// of input registers 0x0010..=0x0018", "write of holding register 0x0004 = 0x0001".
impl fmt::Display for Request {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let range = |f: &mut fmt::Formatter<'_>, what: &str, address: u16, count: usize| {
            let last = u32::from(address) + count.max(1) as u32 - 1;
            if count == 1 {
                write!(f, "{what} register {address:#06x}")
            } else {
                write!(f, "{what} registers {address:#06x}..={last:#06x}")
            }
        };
        match self {
            Self::ReadHolding { address, count } => {
                f.write_str("read of ")?;
                range(f, "holding", *address, usize::from(*count))
            }
            Self::ReadInput { address, count } => {
                f.write_str("read of ")?;
                range(f, "input", *address, usize::from(*count))
            }
            Self::WriteSingle { address, value } => {
                f.write_str("write of ")?;
                range(f, "holding", *address, 1)?;
                write!(f, " = {value:#06x}")
            }
            Self::WriteMultiple { address, values } => {
                f.write_str("write of ")?;
                range(f, "holding", *address, values.len())
            }
        }
    }
}

/// A Modbus response PDU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Response {
    /// Registers read by 0x03 or 0x04.
    Registers {
        /// The function code (0x03 or 0x04).
        function: u8,
        /// The register values.
        values: Vec<u16>,
    },
    /// Echo of 0x06.
    WriteSingle {
        /// Register.
        address: u16,
        /// Value.
        value: u16,
    },
    /// Echo of 0x10.
    WriteMultiple {
        /// First register.
        address: u16,
        /// Number of registers written.
        count: u16,
    },
    /// An exception for `function`.
    Exception {
        /// The request's function code (without the high bit).
        function: u8,
        /// The exception code.
        code: ExceptionCode,
    },
}

impl Response {
    /// The PDU bytes.
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Self::Registers { function, values } => {
                let mut out = vec![*function, (values.len() * 2) as u8];
                for v in values {
                    out.extend_from_slice(&v.to_be_bytes());
                }
                out
            }
            Self::WriteSingle { address, value } => {
                let mut out = vec![FC_WRITE_SINGLE];
                out.extend_from_slice(&address.to_be_bytes());
                out.extend_from_slice(&value.to_be_bytes());
                out
            }
            Self::WriteMultiple { address, count } => {
                let mut out = vec![FC_WRITE_MULTIPLE];
                out.extend_from_slice(&address.to_be_bytes());
                out.extend_from_slice(&count.to_be_bytes());
                out
            }
            Self::Exception { function, code } => vec![function | 0x80, code.code()],
        }
    }

    /// Parses the response PDU to `request` (client side) and checks that it answers it:
    /// function code, byte count, echoed address and value. An exception response becomes
    /// `Err(ProtocolError::Exception)`.
    pub fn decode(request: &Request, pdu: &[u8]) -> Result<Self, ProtocolError> {
        let Some(&function) = pdu.first() else {
            return Err(truncated("Modbus response", 1, 0));
        };
        let expected = request.function();
        if function == expected | 0x80 {
            exact_len("Modbus exception", pdu, 2)?;
            return Err(ProtocolError::Exception {
                function: expected,
                code: ExceptionCode::from_code(pdu[1]),
            });
        }
        if function != expected {
            return Err(ProtocolError::Mismatch(format!(
                "function {function:#04x} in reply to {expected:#04x}"
            )));
        }
        let word = |i: usize| u16::from_be_bytes([pdu[i], pdu[i + 1]]);
        match request {
            Request::ReadHolding { count, .. } | Request::ReadInput { count, .. } => {
                if pdu.len() < 2 {
                    return Err(truncated("Modbus response", 2, pdu.len()));
                }
                let bytes = pdu[1] as usize;
                if bytes != 2 * *count as usize {
                    let registers = if *count == 1 {
                        "1 register".to_string()
                    } else {
                        format!("{count} registers")
                    };
                    return Err(ProtocolError::Mismatch(format!(
                        "{bytes} data bytes for a read of {registers} (needs {})",
                        2 * count
                    )));
                }
                exact_len("Modbus response", pdu, 2 + bytes)?;
                let values = (0..*count as usize).map(|i| word(2 + 2 * i)).collect();
                Ok(Self::Registers { function, values })
            }
            Request::WriteSingle { address, value } => {
                exact_len("Modbus response", pdu, 5)?;
                let (a, v) = (word(1), word(3));
                if (a, v) != (*address, *value) {
                    return Err(ProtocolError::Mismatch(format!(
                        "write echo {a}={v}, requested {address}={value}"
                    )));
                }
                Ok(Self::WriteSingle {
                    address: a,
                    value: v,
                })
            }
            Request::WriteMultiple { address, values } => {
                exact_len("Modbus response", pdu, 5)?;
                let (a, n) = (word(1), word(3));
                if (a, n as usize) != (*address, values.len()) {
                    return Err(ProtocolError::Mismatch(format!(
                        "write echo {n} registers at {a}, requested {} at {address}",
                        values.len()
                    )));
                }
                Ok(Self::WriteMultiple {
                    address: a,
                    count: n,
                })
            }
        }
    }

    /// The register values of a read response, or a mismatch error.
    pub fn into_registers(self) -> Result<Vec<u16>, ProtocolError> {
        match self {
            Self::Registers { values, .. } => Ok(values),
            other => Err(ProtocolError::Mismatch(format!(
                "expected registers, got {other:?}"
            ))),
        }
    }

    /// Length of the whole RTU frame of the response starting at `buf`, or `None` while too
    /// few bytes are there to tell.
    pub fn rtu_frame_len(buf: &[u8]) -> Option<Result<usize, ProtocolError>> {
        let function = *buf.get(1)?;
        if function & 0x80 != 0 {
            return Some(Ok(5));
        }
        Some(match function {
            FC_READ_HOLDING | FC_READ_INPUT => return buf.get(2).map(|&n| Ok(5 + n as usize)),
            FC_WRITE_SINGLE | FC_WRITE_MULTIPLE => Ok(8),
            f => Err(ProtocolError::UnsupportedFunction(f)),
        })
    }
}

/// The Modbus CRC-16 (polynomial 0xA001 reflected, initial 0xFFFF); sent low byte first.
pub fn crc16(data: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in data {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

/// An RTU frame: unit ID, PDU, CRC (low byte first).
pub fn rtu_encode(unit: u8, pdu: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(pdu.len() + 3);
    out.push(unit);
    out.extend_from_slice(pdu);
    let crc = crc16(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Checks an RTU frame's CRC and returns its unit ID and PDU.
pub fn rtu_decode(frame: &[u8]) -> Result<(u8, &[u8]), ProtocolError> {
    if frame.len() < 4 {
        return Err(truncated("Modbus RTU frame", 4, frame.len()));
    }
    let (body, tail) = frame.split_at(frame.len() - 2);
    let got = u16::from_le_bytes([tail[0], tail[1]]);
    let computed = crc16(body);
    if got != computed {
        return Err(ProtocolError::BadCrc { got, computed });
    }
    Ok((body[0], &body[1..]))
}

/// The MBAP header of a Modbus TCP frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mbap {
    /// Transaction identifier, echoed by the server.
    pub transaction: u16,
    /// Unit identifier.
    pub unit: u8,
}

/// A Modbus TCP frame: MBAP header (transaction, protocol 0, length, unit) and PDU.
pub fn tcp_encode(header: Mbap, pdu: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(pdu.len() + 7);
    out.extend_from_slice(&header.transaction.to_be_bytes());
    out.extend_from_slice(&0u16.to_be_bytes());
    out.extend_from_slice(&((pdu.len() + 1) as u16).to_be_bytes());
    out.push(header.unit);
    out.extend_from_slice(pdu);
    out
}

/// Length of the whole TCP frame starting at `buf`, or `None` while the header is incomplete.
pub fn tcp_frame_len(buf: &[u8]) -> Option<Result<usize, ProtocolError>> {
    if buf.len() < 6 {
        return None;
    }
    let protocol = u16::from_be_bytes([buf[2], buf[3]]);
    let length = u16::from_be_bytes([buf[4], buf[5]]) as usize;
    if protocol != 0 {
        return Some(Err(garbled(
            "Modbus TCP header",
            format!("protocol identifier {protocol}, expected 0"),
        )));
    }
    if !(2..=254).contains(&length) {
        return Some(Err(garbled(
            "Modbus TCP header",
            format!("length field {length}"),
        )));
    }
    Some(Ok(6 + length))
}

/// Splits a complete TCP frame into its header and PDU.
pub fn tcp_decode(frame: &[u8]) -> Result<(Mbap, &[u8]), ProtocolError> {
    let len = match tcp_frame_len(frame) {
        None => return Err(truncated("Modbus TCP frame", 8, frame.len())),
        Some(r) => r?,
    };
    exact_len("Modbus TCP frame", frame, len)?;
    let header = Mbap {
        transaction: u16::from_be_bytes([frame[0], frame[1]]),
        unit: frame[6],
    };
    Ok((header, &frame[7..]))
}

fn truncated(what: &'static str, needed: usize, got: usize) -> ProtocolError {
    ProtocolError::Truncated { what, needed, got }
}

fn exact_len(what: &'static str, bytes: &[u8], len: usize) -> Result<(), ProtocolError> {
    if bytes.len() < len {
        Err(truncated(what, len, bytes.len()))
    } else if bytes.len() > len {
        Err(garbled(
            what,
            format!("{} bytes, expected {len}", bytes.len()),
        ))
    } else {
        Ok(())
    }
}

fn check_count(count: u16, max: u16) -> Result<u16, ProtocolError> {
    if count == 0 || count > max {
        Err(ProtocolError::OutOfRange {
            quantity: "register count",
            value: f64::from(count),
            min: 1.0,
            max: f64::from(max),
        })
    } else {
        Ok(count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_specification_example() {
        // Modbus over serial line spec: 01 03 00 00 00 0A -> CRC C5 CD on the wire.
        let frame = rtu_encode(1, &[0x03, 0x00, 0x00, 0x00, 0x0A]);
        assert_eq!(frame, [0x01, 0x03, 0x00, 0x00, 0x00, 0x0A, 0xC5, 0xCD]);
        // Another published example: 11 03 00 6B 00 03 -> 76 87.
        let frame = rtu_encode(0x11, &[0x03, 0x00, 0x6B, 0x00, 0x03]);
        assert_eq!(&frame[6..], &[0x76, 0x87]);
    }

    #[test]
    fn requests_round_trip() {
        let reqs = [
            Request::ReadHolding {
                address: 0x10,
                count: 2,
            },
            Request::ReadInput {
                address: 0,
                count: 125,
            },
            Request::WriteSingle {
                address: 4,
                value: 0xBEEF,
            },
            Request::WriteMultiple {
                address: 0,
                values: vec![1, 2, 3],
            },
        ];
        for r in reqs {
            let pdu = r.encode();
            assert_eq!(Request::decode(&pdu).unwrap(), r);
            let frame = rtu_encode(7, &pdu);
            assert_eq!(
                Request::rtu_frame_len(&frame).unwrap().unwrap(),
                frame.len()
            );
            let (unit, back) = rtu_decode(&frame).unwrap();
            assert_eq!(unit, 7);
            assert_eq!(Request::decode(back).unwrap(), r);
        }
    }

    #[test]
    fn write_multiple_wire_bytes() {
        let r = Request::WriteMultiple {
            address: 0,
            values: vec![0x0004, 0x6540],
        };
        assert_eq!(
            r.encode(),
            [0x10, 0x00, 0x00, 0x00, 0x02, 0x04, 0x00, 0x04, 0x65, 0x40]
        );
    }

    #[test]
    fn request_rejections() {
        assert!(matches!(
            Request::decode(&[]),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            Request::decode(&[0x03, 0, 0, 0]),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(matches!(
            Request::decode(&[0x03, 0, 0, 0, 1, 9]),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            Request::decode(&[0x03, 0, 0, 0, 126]),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert!(matches!(
            Request::decode(&[0x04, 0, 0, 0, 0]),
            Err(ProtocolError::OutOfRange { .. })
        ));
        assert_eq!(
            Request::decode(&[0x2B, 0x0E]),
            Err(ProtocolError::UnsupportedFunction(0x2B))
        );
        assert!(matches!(
            Request::decode(&[0x10, 0, 0, 0, 2, 3, 0, 1, 0, 2]),
            Err(ProtocolError::Garbled { .. })
        ));
        assert!(matches!(
            Request::decode(&[0x10, 0, 0, 0, 2, 4, 0, 1, 0]),
            Err(ProtocolError::Truncated { .. })
        ));
        assert_eq!(Request::rtu_frame_len(&[1]), None);
        assert_eq!(Request::rtu_frame_len(&[1, 0x10, 0, 0, 0, 2]), None);
        assert_eq!(
            Request::rtu_frame_len(&[1, 0x10, 0, 0, 0, 2, 4]),
            Some(Ok(13))
        );
        assert!(matches!(
            Request::rtu_frame_len(&[1, 0x05]),
            Some(Err(ProtocolError::UnsupportedFunction(5)))
        ));
    }

    #[test]
    fn responses_round_trip_and_check_the_request() {
        let read = Request::ReadInput {
            address: 0,
            count: 3,
        };
        let resp = Response::Registers {
            function: FC_READ_INPUT,
            values: vec![1, 0xFFFF, 7],
        };
        let pdu = resp.encode();
        assert_eq!(pdu, [0x04, 6, 0, 1, 0xFF, 0xFF, 0, 7]);
        assert_eq!(Response::decode(&read, &pdu).unwrap(), resp);
        let frame = rtu_encode(3, &pdu);
        assert_eq!(Response::rtu_frame_len(&frame), Some(Ok(frame.len())));

        let ws = Request::WriteSingle {
            address: 4,
            value: 1,
        };
        let echo = Response::WriteSingle {
            address: 4,
            value: 1,
        };
        assert_eq!(Response::decode(&ws, &echo.encode()).unwrap(), echo);
        assert_eq!(
            Response::rtu_frame_len(&rtu_encode(1, &echo.encode())),
            Some(Ok(8))
        );

        let wm = Request::WriteMultiple {
            address: 0,
            values: vec![1, 2],
        };
        let echo = Response::WriteMultiple {
            address: 0,
            count: 2,
        };
        assert_eq!(Response::decode(&wm, &echo.encode()).unwrap(), echo);
    }

    #[test]
    fn response_rejections() {
        let read = Request::ReadHolding {
            address: 0,
            count: 2,
        };
        // Exception.
        assert_eq!(
            Response::decode(&read, &[0x83, 0x02]),
            Err(ProtocolError::Exception {
                function: 3,
                code: ExceptionCode::IllegalDataAddress
            })
        );
        assert_eq!(Response::rtu_frame_len(&[1, 0x83]), Some(Ok(5)));
        // Wrong function.
        assert!(matches!(
            Response::decode(&read, &[0x04, 4, 0, 0, 0, 0]),
            Err(ProtocolError::Mismatch(_))
        ));
        // Wrong byte count (a late reply to another request).
        assert!(matches!(
            Response::decode(&read, &[0x03, 2, 0, 0]),
            Err(ProtocolError::Mismatch(_))
        ));
        // Truncated data.
        assert!(matches!(
            Response::decode(&read, &[0x03, 4, 0, 0, 0]),
            Err(ProtocolError::Truncated { .. })
        ));
        // Wrong echo.
        let ws = Request::WriteSingle {
            address: 4,
            value: 1,
        };
        assert!(matches!(
            Response::decode(&ws, &[0x06, 0, 4, 0, 2]),
            Err(ProtocolError::Mismatch(_))
        ));
        let wm = Request::WriteMultiple {
            address: 0,
            values: vec![1, 2],
        };
        assert!(matches!(
            Response::decode(&wm, &[0x10, 0, 0, 0, 1]),
            Err(ProtocolError::Mismatch(_))
        ));
        assert!(matches!(
            Response::decode(&read, &[]),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(
            Response::WriteSingle {
                address: 0,
                value: 0
            }
            .into_registers()
            .is_err()
        );
    }

    #[test]
    fn rtu_rejects_bad_crc_and_short_frames() {
        let mut frame = rtu_encode(1, &[0x03, 0, 0, 0, 2]);
        frame[3] ^= 0x01;
        assert!(matches!(
            rtu_decode(&frame),
            Err(ProtocolError::BadCrc { .. })
        ));
        assert!(matches!(
            rtu_decode(&[1, 3, 0]),
            Err(ProtocolError::Truncated { .. })
        ));
    }

    #[test]
    fn tcp_round_trip_and_rejections() {
        let pdu = Request::ReadInput {
            address: 0,
            count: 2,
        }
        .encode();
        let h = Mbap {
            transaction: 0x1234,
            unit: 11,
        };
        let frame = tcp_encode(h, &pdu);
        assert_eq!(frame, [0x12, 0x34, 0, 0, 0, 6, 11, 0x04, 0, 0, 0, 2]);
        assert_eq!(tcp_frame_len(&frame), Some(Ok(12)));
        let (back, p) = tcp_decode(&frame).unwrap();
        assert_eq!(back, h);
        assert_eq!(p, &pdu[..]);
        assert_eq!(tcp_frame_len(&frame[..5]), None);
        let mut bad = frame.clone();
        bad[2] = 1;
        assert!(matches!(
            tcp_decode(&bad),
            Err(ProtocolError::Garbled { .. })
        ));
        let mut bad = frame.clone();
        bad[5] = 0;
        assert!(matches!(tcp_frame_len(&bad), Some(Err(_))));
        assert!(matches!(
            tcp_decode(&frame[..10]),
            Err(ProtocolError::Truncated { .. })
        ));
    }

    #[test]
    fn word_orders() {
        let v = 0x0012_D687u32;
        assert_eq!(WordOrder::HighFirst.split(v), [0x0012, 0xD687]);
        assert_eq!(WordOrder::LowFirst.split(v), [0xD687, 0x0012]);
        for o in [WordOrder::HighFirst, WordOrder::LowFirst] {
            assert_eq!(o.join(o.split(v)), v);
            assert_eq!(o.join_i32(o.split_i32(-5)), -5);
        }
        assert_eq!(WordOrder::HighFirst.split_i32(-1), [0xFFFF, 0xFFFF]);
    }

    #[test]
    fn requests_describe_their_register_range() {
        let r = RegRef::input(0x10).read(9);
        assert_eq!(r.to_string(), "read of input registers 0x0010..=0x0018");
        let r = RegRef::holding(0x100).read(1);
        assert_eq!(r.to_string(), "read of holding register 0x0100");
        let w = Request::WriteSingle {
            address: 4,
            value: 1,
        };
        assert_eq!(w.to_string(), "write of holding register 0x0004 = 0x0001");
        let w = Request::WriteMultiple {
            address: 0,
            values: vec![1, 2],
        };
        assert_eq!(w.to_string(), "write of holding registers 0x0000..=0x0001");
    }

    #[test]
    fn reads_are_gathered_only_across_mapped_registers() {
        let r = [
            (RegRef::input(0), 2),
            (RegRef::input(2), 1),
            (RegRef::input(3), 1),
        ];
        assert_eq!(covering_reads(&r), [(RegRef::input(0), 4)]);
        // A hole (0x0003..=0x0017 unmapped) splits the read; status listed first is read
        // first.
        let r = [(RegRef::input(0x18), 1), (RegRef::input(0x10), 2)];
        assert_eq!(
            covering_reads(&r),
            [(RegRef::input(0x18), 1), (RegRef::input(0x10), 2)]
        );
        let r = [(RegRef::input(0), 2), (RegRef::holding(2), 1)];
        assert_eq!(
            covering_reads(&r),
            [(RegRef::input(0), 2), (RegRef::holding(2), 1)]
        );
        // Overlapping ranges share one read.
        let r = [(RegRef::holding(5), 2), (RegRef::holding(6), 2)];
        assert_eq!(covering_reads(&r), [(RegRef::holding(5), 3)]);
        // Never more than one request may carry.
        let r = [(RegRef::input(0), 100), (RegRef::input(100), 100)];
        assert_eq!(
            covering_reads(&r),
            [(RegRef::input(0), 100), (RegRef::input(100), 100)]
        );
    }

    #[test]
    fn regref_builds_reads() {
        assert_eq!(
            RegRef::input(2).read(1),
            Request::ReadInput {
                address: 2,
                count: 1
            }
        );
        assert_eq!(
            RegRef::holding(5).read(2),
            Request::ReadHolding {
                address: 5,
                count: 2
            }
        );
    }
}
