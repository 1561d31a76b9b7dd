//! Typed errors of every decoder in this crate.

use std::fmt;

/// A Modbus exception code (the byte after a function code with its high bit set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExceptionCode {
    /// 0x01: the function code is not supported.
    IllegalFunction,
    /// 0x02: the register range is not mapped.
    IllegalDataAddress,
    /// 0x03: a value in the request is not acceptable.
    IllegalDataValue,
    /// 0x04: the device failed while performing the request.
    ServerDeviceFailure,
    /// 0x05: accepted, processing takes long.
    Acknowledge,
    /// 0x06: busy, retry later.
    ServerDeviceBusy,
    /// 0x0A: a gateway has no path to the addressed unit.
    GatewayPathUnavailable,
    /// 0x0B: a gateway forwarded the request but the addressed unit did not answer.
    GatewayTargetFailed,
    /// Any other code.
    Other(u8),
}

impl ExceptionCode {
    /// The code byte on the wire.
    pub fn code(self) -> u8 {
        match self {
            Self::IllegalFunction => 1,
            Self::IllegalDataAddress => 2,
            Self::IllegalDataValue => 3,
            Self::ServerDeviceFailure => 4,
            Self::Acknowledge => 5,
            Self::ServerDeviceBusy => 6,
            Self::GatewayPathUnavailable => 0x0A,
            Self::GatewayTargetFailed => 0x0B,
            Self::Other(c) => c,
        }
    }

    /// The exception for a code byte.
    pub fn from_code(c: u8) -> Self {
        match c {
            1 => Self::IllegalFunction,
            2 => Self::IllegalDataAddress,
            3 => Self::IllegalDataValue,
            4 => Self::ServerDeviceFailure,
            5 => Self::Acknowledge,
            6 => Self::ServerDeviceBusy,
            0x0A => Self::GatewayPathUnavailable,
            0x0B => Self::GatewayTargetFailed,
            c => Self::Other(c),
        }
    }
}

impl fmt::Display for ExceptionCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Self::IllegalFunction => "illegal function",
            Self::IllegalDataAddress => "illegal data address",
            Self::IllegalDataValue => "illegal data value",
            Self::ServerDeviceFailure => "server device failure",
            Self::Acknowledge => "acknowledge",
            Self::ServerDeviceBusy => "server device busy",
            Self::GatewayPathUnavailable => {
                "gateway path unavailable: the gateway has no route to this unit id \
                 (check the gateway's routing table and the unit id)"
            }
            Self::GatewayTargetFailed => {
                "gateway target device failed to respond: usually a wrong unit id behind \
                 the gateway, or the device is unpowered or unwired"
            }
            Self::Other(_) => "unknown exception",
        };
        write!(f, "{:#04x} ({name})", self.code())
    }
}

/// Why a frame, a line or a value was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// The frame or line ended before it was complete.
    #[error("truncated {what}: need {needed} bytes, got {got}")]
    Truncated {
        /// What was being decoded.
        what: &'static str,
        /// Bytes needed.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// A Modbus RTU frame whose CRC does not match its content.
    #[error("bad Modbus CRC: frame carries {got:#06x}, content gives {computed:#06x}")]
    BadCrc {
        /// CRC carried by the frame.
        got: u16,
        /// CRC computed over the frame.
        computed: u16,
    },
    /// An ASCII line whose checksum does not match its body.
    #[error("bad line checksum: line carries {got:02X}, body gives {computed:02X}")]
    BadChecksum {
        /// Checksum carried by the line.
        got: u16,
        /// Checksum computed over the body.
        computed: u16,
    },
    /// Bytes that do not have the documented shape.
    #[error("garbled {what}: {detail}")]
    Garbled {
        /// What was being decoded.
        what: &'static str,
        /// What is wrong with it.
        detail: String,
    },
    /// A well-formed value outside its documented range.
    #[error("{quantity} out of range: {value} not in [{min}, {max}]")]
    OutOfRange {
        /// The quantity.
        quantity: &'static str,
        /// The value received.
        value: f64,
        /// Lowest acceptable value.
        min: f64,
        /// Highest acceptable value.
        max: f64,
    },
    /// The Modbus slave answered with an exception.
    #[error("Modbus exception {code} for function {function:#04x}")]
    Exception {
        /// The request's function code.
        function: u8,
        /// The exception code.
        code: ExceptionCode,
    },
    /// A well-formed reply that does not answer the request (wrong function, unit, echo, length).
    #[error("reply does not match request: {0}")]
    Mismatch(String),
    /// A Modbus function code this crate does not implement.
    #[error("unsupported Modbus function {0:#04x}")]
    UnsupportedFunction(u8),
    /// An ASCII device answered with its error line `$ERR,<code>`.
    #[error("device reports error {code} ({})", crate::ascii::device_error_text(*.code))]
    DeviceError {
        /// The device's error code.
        code: u8,
    },
}

/// Shorthand for a garbled-input error.
pub(crate) fn garbled(what: &'static str, detail: impl Into<String>) -> ProtocolError {
    ProtocolError::Garbled {
        what,
        detail: detail.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gateway_exceptions_are_named_and_round_trip() {
        for c in 0..=255u8 {
            assert_eq!(ExceptionCode::from_code(c).code(), c);
        }
        let e = ExceptionCode::from_code(0x0B).to_string();
        assert!(e.starts_with("0x0b (gateway target device failed"), "{e}");
        assert!(e.contains("wrong unit id"), "{e}");
        let e = ExceptionCode::from_code(0x0A).to_string();
        assert!(e.starts_with("0x0a (gateway path unavailable"), "{e}");
        assert_eq!(
            ExceptionCode::from_code(0x11).to_string(),
            "0x11 (unknown exception)"
        );
    }
}
