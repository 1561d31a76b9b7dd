//! Typed errors: transport failures ([`LinkError`]) and device failures ([`DeviceError`]),
//! the latter always naming the configured device.

use std::time::Duration;

use diflux_protocol::{ExceptionCode, ProtocolError};

/// A failure of one transport request, before it is attributed to a device.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    /// No complete reply arrived within the request's timeout.
    #[error("no reply within {} ms", .0.as_millis())]
    Timeout(Duration),
    /// The port or connection could not be opened (or is in its reconnect backoff).
    #[error("{endpoint} unavailable: {reason}")]
    Unavailable {
        /// Serial device path or TCP address.
        endpoint: String,
        /// What the operating system or the backoff said.
        reason: String,
    },
    /// The port or connection failed during the request and will be reopened.
    #[error("{endpoint} lost: {reason}")]
    Lost {
        /// Serial device path or TCP address.
        endpoint: String,
        /// What the operating system said.
        reason: String,
    },
    /// The device answered with a Modbus exception response.
    #[error("Modbus exception {code} in reply to the {request}")]
    Exception {
        /// The exception code.
        code: ExceptionCode,
        /// The request in words, with its register range.
        request: String,
    },
    /// A Modbus RTU reply arrived whose CRC does not match its content.
    #[error(
        "reply with a bad CRC (frame carries {got:#06x}, its content gives {computed:#06x}): \
         line noise, a wrong baud rate or parity, or two devices answering at once"
    )]
    BadCrc {
        /// The CRC the frame carries.
        got: u16,
        /// The CRC computed over the frame's content.
        computed: u16,
    },
    /// A well-formed reply came from another unit than the one asked.
    #[error(
        "reply from unit {got} to a request for unit {expected}: two devices share a unit \
         id, or a late reply of unit {got} is still on the line"
    )]
    WrongUnit {
        /// The unit the request went to.
        expected: u8,
        /// The unit the reply names.
        got: u8,
    },
    /// A Modbus TCP reply carries another transaction id than the request.
    #[error(
        "reply with transaction id {got} to request {expected}: a late reply to an earlier \
         request, or a gateway that does not echo transaction ids"
    )]
    WrongTransaction {
        /// The request's transaction id.
        expected: u16,
        /// The reply's transaction id.
        got: u16,
    },
    /// A well-formed reply that does not answer the request (function, length, echo).
    #[error("reply does not answer the {request}: {detail}")]
    Mismatch {
        /// The request in words.
        request: String,
        /// What in the reply does not fit.
        detail: String,
    },
    /// The reply was not a well-formed answer to the request (framing, CRC, header, length).
    #[error("malformed reply: {0}")]
    Malformed(String),
    /// The task owning the bus or line has stopped.
    #[error("{0} is shut down")]
    Closed(String),
}

impl LinkError {
    /// Whether the request may succeed if simply repeated.
    pub fn is_transient(&self) -> bool {
        !matches!(self, LinkError::Closed(_))
    }

    /// Whether the link repeats the request at once: the reply was lost, garbled or late on
    /// the line, the device was busy, or a gateway's target did not answer. A refused request
    /// (illegal function, address or value; a device failure) would be refused again, and a
    /// port that is gone waits for its reopen backoff.
    pub fn is_worth_repeating(&self) -> bool {
        match self {
            LinkError::Timeout(_)
            | LinkError::BadCrc { .. }
            | LinkError::WrongUnit { .. }
            | LinkError::WrongTransaction { .. }
            | LinkError::Mismatch { .. }
            | LinkError::Malformed(_) => true,
            LinkError::Exception { code, .. } => matches!(
                code,
                ExceptionCode::Acknowledge
                    | ExceptionCode::ServerDeviceBusy
                    | ExceptionCode::GatewayTargetFailed
            ),
            LinkError::Unavailable { .. } | LinkError::Lost { .. } | LinkError::Closed(_) => false,
        }
    }
}

/// What went wrong with a device.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceErrorKind {
    /// The transport failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A reply could not be decoded with the device's profile (framing, checksum, fields).
    #[error("bad reply: {0}")]
    BadReply(ProtocolError),
    /// The device answered with its error reply.
    #[error("device error {code} ({})", diflux_protocol::ascii::device_error_text(*.code))]
    DeviceReported {
        /// The device's error code.
        code: u8,
    },
    /// A decoded value is physically implausible (out of range, a jump, a frozen value).
    #[error("implausible reply: {0}")]
    Implausible(String),
    /// The motor controller reports a stall.
    #[error("motor stalled at {position_deg:.4} deg")]
    MotorStall {
        /// Actual position when the stall was reported, degrees.
        position_deg: f64,
    },
    /// The motor controller reports a fault.
    #[error("motor fault: status word {status_word:#06x}, fault code {fault_code:#06x}")]
    MotorFault {
        /// The raw status word.
        status_word: u16,
        /// The controller's fault code register (0 when it has none).
        fault_code: u16,
    },
    /// A move did not reach its target in time.
    #[error("move not finished within {} ms", .0.as_millis())]
    MoveTimeout(Duration),
    /// The encoder value did not change while the axis was moving.
    #[error("encoder stuck at {counts} counts while the axis moved")]
    EncoderStuck {
        /// The frozen raw count.
        counts: u32,
    },
    /// The fluxgate electronics report saturation: the field is outside its linear range.
    #[error("fluxgate saturated")]
    Saturated,
    /// The inclinometer reports a tilt outside its measuring range.
    #[error("inclinometer out of range")]
    OutOfRange,
    /// The scalar magnetometer reports an invalid (low signal or bad gradient) reading.
    #[error("scalar reading flagged invalid: {0}")]
    InvalidReading(String),
    /// A SCPI instrument's error queue holds an error after a command.
    #[error("instrument error {code} \"{message}\" after `{command}`")]
    InstrumentError {
        /// The command after which the error queue was read.
        command: String,
        /// The SCPI error code (negative for the standard's errors).
        code: i32,
        /// The instrument's message.
        message: String,
    },
    /// The device refused a parameter before anything was sent.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// A device failure, naming the configured device.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{device}: {kind}")]
pub struct DeviceError {
    /// Configured device name (its key in the `[devices]` table).
    pub device: String,
    /// What happened.
    pub kind: DeviceErrorKind,
}

impl DeviceError {
    /// Builds an error for the named device.
    pub fn new(device: impl Into<String>, kind: impl Into<DeviceErrorKind>) -> Self {
        Self {
            device: device.into(),
            kind: kind.into(),
        }
    }
}

/// Result of a device operation.
pub type DeviceResult<T> = Result<T, DeviceError>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_error_names_the_device() {
        let e = DeviceError::new(
            "encoder_azimuth",
            LinkError::Timeout(Duration::from_millis(200)),
        );
        assert_eq!(e.to_string(), "encoder_azimuth: no reply within 200 ms");
        let e = DeviceError::new(
            "motor_azimuth",
            LinkError::Exception {
                code: ExceptionCode::IllegalDataAddress,
                request: "read of input registers 0x0010..=0x0018".into(),
            },
        );
        assert_eq!(
            e.to_string(),
            "motor_azimuth: Modbus exception 0x02 (illegal data address) in reply to the \
             read of input registers 0x0010..=0x0018"
        );
        let e = DeviceError::new(
            "motor_azimuth",
            DeviceErrorKind::MotorFault {
                status_word: 0x0004,
                fault_code: 2,
            },
        );
        assert_eq!(
            e.to_string(),
            "motor_azimuth: motor fault: status word 0x0004, fault code 0x0002"
        );
    }
}
