//! One Modbus request and its reply on the wire: RTU frames on a serial line, MBAP frames on
//! a TCP stream. Framing and checks come from `diflux_protocol::modbus`, so every way a reply
//! can be wrong (CRC, unit, transaction, function, length, echo) is told apart and named.

use std::io;
use std::time::Duration;

use diflux_protocol::ProtocolError;
use diflux_protocol::modbus::{
    Mbap, Request, Response, rtu_decode, rtu_encode, tcp_decode, tcp_encode, tcp_frame_len,
};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::time::Instant;

use crate::error::LinkError;

/// A checked Modbus reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModbusReply {
    /// Register values of a read, exactly as many as requested.
    Words(Vec<u16>),
    /// A write was acknowledged with the correct echo.
    Written,
}

/// Why an exchange produced no answer.
#[derive(Debug)]
pub(super) enum Failed {
    /// The port or connection failed.
    Io(io::Error),
    /// No complete reply arrived in time; it may still come.
    Timeout,
    /// A complete reply arrived but is wrong. `resync` is set when more bytes may follow it
    /// on the line (anything but a well-formed exception).
    Reply { error: LinkError, resync: bool },
}

impl Failed {
    fn resync(error: LinkError) -> Self {
        Self::Reply {
            error,
            resync: true,
        }
    }
}

/// Sends `request` to `unit` as an RTU frame and reads one reply frame within `timeout`.
pub(super) async fn rtu<P>(
    port: &mut P,
    unit: u8,
    request: &Request,
    timeout: Duration,
) -> Result<ModbusReply, Failed>
where
    P: AsyncRead + AsyncWrite + Unpin,
{
    let deadline = Instant::now() + timeout;
    send(port, &rtu_encode(unit, &request.encode())).await?;
    let (buf, len) = receive_frame(port, deadline, Response::rtu_frame_len).await?;
    let (from, pdu) = match rtu_decode(&buf[..len]) {
        Ok(decoded) => decoded,
        Err(ProtocolError::BadCrc { got, computed }) => {
            return Err(Failed::resync(LinkError::BadCrc { got, computed }));
        }
        Err(e) => return Err(Failed::resync(LinkError::Malformed(e.to_string()))),
    };
    if from != unit {
        return Err(Failed::resync(LinkError::WrongUnit {
            expected: unit,
            got: from,
        }));
    }
    let reply = answer(request, pdu)?;
    nothing_after(&buf, len)?;
    Ok(reply)
}

/// Sends `request` to `unit` with transaction id `transaction` in an MBAP frame and reads one
/// reply frame within `timeout`.
pub(super) async fn tcp<S>(
    stream: &mut S,
    transaction: u16,
    unit: u8,
    request: &Request,
    timeout: Duration,
) -> Result<ModbusReply, Failed>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let deadline = Instant::now() + timeout;
    let header = Mbap { transaction, unit };
    send(stream, &tcp_encode(header, &request.encode())).await?;
    let (buf, len) = receive_frame(stream, deadline, tcp_frame_len).await?;
    let (got, pdu) = tcp_decode(&buf[..len]).map_err(|e| Failed::resync(e_malformed(e)))?;
    if got.transaction != transaction {
        return Err(Failed::resync(LinkError::WrongTransaction {
            expected: transaction,
            got: got.transaction,
        }));
    }
    if got.unit != unit {
        return Err(Failed::resync(LinkError::WrongUnit {
            expected: unit,
            got: got.unit,
        }));
    }
    let reply = answer(request, pdu)?;
    nothing_after(&buf, len)?;
    Ok(reply)
}

/// Refuses a reply that more bytes follow: with a frame already behind it, the first one
/// may be a late answer to an earlier request.
fn nothing_after(buf: &[u8], len: usize) -> Result<(), Failed> {
    if buf.len() > len {
        return Err(Failed::resync(LinkError::Malformed(format!(
            "{} more bytes after a {len}-byte reply frame",
            buf.len() - len
        ))));
    }
    Ok(())
}

fn e_malformed(e: ProtocolError) -> LinkError {
    LinkError::Malformed(e.to_string())
}

async fn send<W: AsyncWrite + Unpin>(w: &mut W, frame: &[u8]) -> Result<(), Failed> {
    w.write_all(frame).await.map_err(Failed::Io)?;
    w.flush().await.map_err(Failed::Io)
}

/// Reads until `frame_len` says a whole frame is there; returns what was read and the
/// frame's length (more bytes may follow it).
async fn receive_frame<R: AsyncRead + Unpin>(
    r: &mut R,
    deadline: Instant,
    frame_len: fn(&[u8]) -> Option<Result<usize, ProtocolError>>,
) -> Result<(Vec<u8>, usize), Failed> {
    let mut buf = Vec::with_capacity(64);
    loop {
        match frame_len(&buf) {
            Some(Ok(len)) if buf.len() >= len => return Ok((buf, len)),
            Some(Err(e)) => return Err(Failed::resync(e_malformed(e))),
            _ => receive(r, &mut buf, deadline).await?,
        }
    }
}

/// Appends what arrives before `deadline` to `buf`.
async fn receive<R: AsyncRead + Unpin>(
    r: &mut R,
    buf: &mut Vec<u8>,
    deadline: Instant,
) -> Result<(), Failed> {
    let mut chunk = [0u8; 256];
    match tokio::time::timeout_at(deadline, r.read(&mut chunk)).await {
        Err(_) => Err(Failed::Timeout),
        Ok(Ok(0)) => Err(Failed::Io(io::ErrorKind::UnexpectedEof.into())),
        Ok(Ok(n)) => {
            buf.extend_from_slice(&chunk[..n]);
            Ok(())
        }
        Ok(Err(e)) => Err(Failed::Io(e)),
    }
}

/// Checks that `pdu` answers `request`: function, byte count, echo; an exception response
/// becomes an error naming the request's register range.
fn answer(request: &Request, pdu: &[u8]) -> Result<ModbusReply, Failed> {
    match Response::decode(request, pdu) {
        Ok(Response::Registers { values, .. }) => Ok(ModbusReply::Words(values)),
        Ok(Response::WriteSingle { .. } | Response::WriteMultiple { .. }) => {
            Ok(ModbusReply::Written)
        }
        Ok(Response::Exception { code, .. }) | Err(ProtocolError::Exception { code, .. }) => {
            Err(Failed::Reply {
                error: LinkError::Exception {
                    code,
                    request: request.to_string(),
                },
                resync: false,
            })
        }
        Err(ProtocolError::Mismatch(detail)) => Err(Failed::resync(LinkError::Mismatch {
            request: request.to_string(),
            detail,
        })),
        Err(e) => Err(Failed::resync(e_malformed(e))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_protocol::ExceptionCode;
    use tokio::io::{AsyncWriteExt, duplex};

    const READ: Request = Request::ReadInput {
        address: 0x10,
        count: 2,
    };

    /// Runs one RTU exchange against a peer that answers the request with `reply` bytes.
    async fn rtu_with(reply: Vec<u8>) -> Result<ModbusReply, Failed> {
        let (mut ours, mut theirs) = duplex(256);
        let peer = tokio::spawn(async move {
            let mut req = [0u8; 8];
            theirs.read_exact(&mut req).await.unwrap();
            theirs.write_all(&reply).await.unwrap();
            theirs
        });
        let r = rtu(&mut ours, 11, &READ, Duration::from_millis(200)).await;
        drop(peer.await.unwrap());
        r
    }

    fn words(unit: u8, values: &[u16]) -> Vec<u8> {
        let pdu = Response::Registers {
            function: 0x04,
            values: values.to_vec(),
        }
        .encode();
        rtu_encode(unit, &pdu)
    }

    #[tokio::test]
    async fn a_good_rtu_reply_is_its_registers() {
        let r = rtu_with(words(11, &[7, 8])).await.unwrap();
        assert_eq!(r, ModbusReply::Words(vec![7, 8]));
    }

    #[tokio::test]
    async fn a_bad_crc_is_reported_as_such() {
        let mut frame = words(11, &[7, 8]);
        frame[4] ^= 0x40;
        match rtu_with(frame).await {
            Err(Failed::Reply {
                error: e @ LinkError::BadCrc { .. },
                resync: true,
            }) => assert!(e.to_string().starts_with("reply with a bad CRC"), "{e}"),
            other => panic!("{other:?}"),
        }
    }

    #[tokio::test]
    async fn another_unit_and_another_length_are_named() {
        match rtu_with(words(12, &[7, 8])).await {
            Err(Failed::Reply {
                error: e @ LinkError::WrongUnit { .. },
                ..
            }) => assert_eq!(
                e.to_string(),
                "reply from unit 12 to a request for unit 11: two devices share a unit id, \
                 or a late reply of unit 12 is still on the line"
            ),
            other => panic!("{other:?}"),
        }
        match rtu_with(words(11, &[7])).await {
            Err(Failed::Reply {
                error: e @ LinkError::Mismatch { .. },
                ..
            }) => assert_eq!(
                e.to_string(),
                "reply does not answer the read of input registers 0x0010..=0x0011: \
                 2 data bytes for a read of 2 registers (needs 4)"
            ),
            other => panic!("{other:?}"),
        }
    }

    #[tokio::test]
    async fn an_exception_names_the_register_range() {
        let pdu = Response::Exception {
            function: 0x04,
            code: ExceptionCode::GatewayTargetFailed,
        }
        .encode();
        match rtu_with(rtu_encode(11, &pdu)).await {
            Err(Failed::Reply {
                error: e @ LinkError::Exception { .. },
                resync: false,
            }) => {
                let text = e.to_string();
                assert!(
                    text.starts_with("Modbus exception 0x0b (gateway target"),
                    "{text}"
                );
                assert!(
                    text.ends_with("in reply to the read of input registers 0x0010..=0x0011"),
                    "{text}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[tokio::test]
    async fn silence_is_a_timeout() {
        let (mut ours, _theirs) = duplex(256);
        let r = rtu(&mut ours, 11, &READ, Duration::from_millis(30)).await;
        assert!(matches!(r, Err(Failed::Timeout)), "{r:?}");
    }

    #[tokio::test]
    async fn tcp_checks_the_transaction_id_and_unit() {
        for (tid, unit, want) in [(5u16, 11u8, "ok"), (4, 11, "transaction"), (5, 12, "unit")] {
            let (mut ours, mut theirs) = duplex(256);
            let peer = tokio::spawn(async move {
                let mut req = [0u8; 12];
                theirs.read_exact(&mut req).await.unwrap();
                let pdu = Response::Registers {
                    function: 0x04,
                    values: vec![1, 2],
                }
                .encode();
                let frame = tcp_encode(
                    Mbap {
                        transaction: tid,
                        unit,
                    },
                    &pdu,
                );
                theirs.write_all(&frame).await.unwrap();
                theirs
            });
            let r = tcp(&mut ours, 5, 11, &READ, Duration::from_millis(200)).await;
            drop(peer.await.unwrap());
            match (want, r) {
                ("ok", Ok(ModbusReply::Words(w))) => assert_eq!(w, [1, 2]),
                (
                    "transaction",
                    Err(Failed::Reply {
                        error: e @ LinkError::WrongTransaction { .. },
                        ..
                    }),
                ) => assert!(
                    e.to_string()
                        .starts_with("reply with transaction id 4 to request 5")
                ),
                (
                    "unit",
                    Err(Failed::Reply {
                        error:
                            LinkError::WrongUnit {
                                expected: 11,
                                got: 12,
                            },
                        ..
                    }),
                ) => {}
                (want, r) => panic!("{want}: {r:?}"),
            }
        }
    }
}
