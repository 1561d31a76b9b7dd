//! Serving the devices: pseudo-terminals (RS-485 bus, ASCII devices, scalar stream) and
//! Modbus TCP on 127.0.0.1.

pub mod ascii_port;
pub mod pty;
pub mod rtu;
pub mod scalar;
pub mod scpi;
pub mod tcp;

use diflux_protocol::modbus::{self, Mbap, Request, Response};

use crate::faults::LinkFault;
use crate::rng::Rng;

/// A device's answer to one Modbus PDU, with faults applied, ready to be framed.
pub(crate) enum Outcome {
    /// Send nothing.
    Silent,
    /// Send this PDU after an extra real-time delay.
    Pdu(Vec<u8>, std::time::Duration),
    /// Send these raw bytes (garbage) instead of a frame.
    Raw(Vec<u8>),
    /// Send this PDU with a corrupted CRC.
    BadCrc(Vec<u8>),
}

/// Applies a link fault to a response.
pub(crate) fn apply_fault(
    resp: Response,
    fault: Option<LinkFault>,
    function: u8,
    rng: &mut Rng,
) -> Outcome {
    use std::time::Duration;
    match fault {
        None => Outcome::Pdu(resp.encode(), Duration::ZERO),
        Some(LinkFault::NoReply) => Outcome::Silent,
        Some(LinkFault::LateReply(d)) => Outcome::Pdu(resp.encode(), d),
        Some(LinkFault::Garbage) => {
            let n = 3 + (rng.next_u64() % 10) as usize;
            Outcome::Raw((0..n).map(|_| rng.next_u64() as u8).collect())
        }
        Some(LinkFault::BadChecksum) => Outcome::BadCrc(resp.encode()),
        Some(LinkFault::Exception(code)) => Outcome::Pdu(
            Response::Exception { function, code }.encode(),
            Duration::ZERO,
        ),
    }
}

/// The RTU bytes of an outcome (None = silent) and its extra delay.
pub(crate) fn rtu_bytes(unit: u8, o: Outcome) -> Option<(Vec<u8>, std::time::Duration)> {
    use std::time::Duration;
    match o {
        Outcome::Silent => None,
        Outcome::Pdu(p, d) => Some((modbus::rtu_encode(unit, &p), d)),
        Outcome::Raw(b) => Some((b, Duration::ZERO)),
        Outcome::BadCrc(p) => {
            let mut f = modbus::rtu_encode(unit, &p);
            let n = f.len();
            f[n - 1] ^= 0x5A;
            f[n - 2] ^= 0xA5;
            Some((f, Duration::ZERO))
        }
    }
}

/// The TCP bytes of an outcome (a bad CRC becomes garbage: TCP frames carry none).
pub(crate) fn tcp_bytes(
    header: Mbap,
    o: Outcome,
    rng: &mut Rng,
) -> Option<(Vec<u8>, std::time::Duration)> {
    use std::time::Duration;
    match o {
        Outcome::Silent => None,
        Outcome::Pdu(p, d) => Some((modbus::tcp_encode(header, &p), d)),
        Outcome::Raw(b) => Some((b, Duration::ZERO)),
        Outcome::BadCrc(_) => Some((
            (0..9).map(|_| rng.next_u64() as u8).collect(),
            Duration::ZERO,
        )),
    }
}

/// The exception answer to a request PDU that does not decode, if any is due.
pub(crate) fn undecodable(pdu: &[u8], err: &diflux_protocol::ProtocolError) -> Option<Response> {
    use diflux_protocol::{ExceptionCode, ProtocolError};
    let function = *pdu.first()?;
    let code = match err {
        ProtocolError::UnsupportedFunction(_) => ExceptionCode::IllegalFunction,
        _ => ExceptionCode::IllegalDataValue,
    };
    Some(Response::Exception {
        function: function & 0x7F,
        code,
    })
}

/// Decodes a request PDU, or the exception to answer instead.
pub(crate) fn decode(pdu: &[u8]) -> Result<Request, Option<Response>> {
    Request::decode(pdu).map_err(|e| undecodable(pdu, &e))
}
