//! Serves Modbus TCP on 127.0.0.1, as a gateway to the instrument's unit IDs.

use std::net::SocketAddr;

use diflux_protocol::ExceptionCode;
use diflux_protocol::modbus::{self, Response};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpSocket, TcpStream};
use tokio::sync::watch;

use super::{apply_fault, decode, tcp_bytes};
use crate::Ctx;

/// Binds the listener with address reuse on, so that it can come back on the same port.
pub(crate) fn bind(addr: SocketAddr) -> std::io::Result<TcpListener> {
    let s = TcpSocket::new_v4()?;
    s.set_reuseaddr(true)?;
    s.bind(addr)?;
    s.listen(16)
}

/// Serves Modbus TCP connections while the port is present; rebinds the same address when it
/// returns.
pub(crate) async fn serve(ctx: Ctx, first: TcpListener, present: watch::Receiver<bool>) {
    serve_listener(
        "the simulated Modbus TCP server",
        first,
        present,
        |stream, present| {
            tokio::spawn(connection(ctx.clone(), stream, present));
        },
    )
    .await;
}

/// Accepts connections on `first` while the port is present and hands each to `accepted`
/// with its own view of the port's presence; when the port goes the listener closes, and when
/// it returns the same address is bound again. `what` names the simulated device in the
/// error that stops it.
pub(crate) async fn serve_listener(
    what: &str,
    first: TcpListener,
    mut present: watch::Receiver<bool>,
    mut accepted: impl FnMut(TcpStream, watch::Receiver<bool>),
) {
    let Ok(addr) = first.local_addr() else {
        return;
    };
    let mut listener = Some(first);
    loop {
        let l = match listener.take() {
            Some(l) => l,
            None => match bind(addr) {
                Ok(l) => l,
                Err(e) => {
                    tracing::error!("{what} stops: cannot bind {addr} again: {e}");
                    return;
                }
            },
        };
        loop {
            tokio::select! {
                r = l.accept() => {
                    if let Ok((stream, _)) = r {
                        let _ = stream.set_nodelay(true);
                        accepted(stream, present.clone());
                    }
                }
                r = present.changed() => {
                    if r.is_err() { return; }
                    if !*present.borrow() { break; }
                }
            }
        }
        drop(l);
        if present.wait_for(|v| *v).await.is_err() {
            return;
        }
    }
}

async fn connection(ctx: Ctx, mut stream: TcpStream, mut present: watch::Receiver<bool>) {
    let mut buf: Vec<u8> = Vec::new();
    let mut rd = [0u8; 512];
    loop {
        tokio::select! {
            r = stream.read(&mut rd) => {
                match r {
                    Ok(0) | Err(_) => return,
                    Ok(n) => buf.extend_from_slice(&rd[..n]),
                }
                loop {
                    match modbus::tcp_frame_len(&buf) {
                        None => break,
                        Some(Err(_)) => return, // not Modbus TCP: drop the connection
                        Some(Ok(len)) if buf.len() < len => break,
                        Some(Ok(len)) => {
                            let frame: Vec<u8> = buf.drain(..len).collect();
                            if let Some((bytes, extra)) = answer(&ctx, &frame) {
                                let latency = ctx.cfg.endpoints.modbus_latency_ms / 1000.0;
                                crate::SimClock::sleep_real(ctx.clock.real(latency) + extra).await;
                                if stream.write_all(&bytes).await.is_err() {
                                    return;
                                }
                            }
                        }
                    }
                }
            }
            r = present.changed() => {
                if r.is_err() || !*present.borrow() { return; }
            }
        }
    }
}

fn answer(ctx: &Ctx, frame: &[u8]) -> Option<(Vec<u8>, std::time::Duration)> {
    let (header, pdu) = modbus::tcp_decode(frame).ok()?;
    let function = pdu.first().copied().unwrap_or(0) & 0x7F;
    let now = ctx.clock.now_s();
    let mut w = ctx.world();
    let Some(dev) = w.unit_device(header.unit) else {
        // Gateway: target device failed to respond.
        let r = Response::Exception {
            function,
            code: ExceptionCode::Other(0x0B),
        };
        return Some((
            modbus::tcp_encode(header, &r.encode()),
            std::time::Duration::ZERO,
        ));
    };
    let resp = match decode(pdu) {
        Ok(req) => w.modbus(header.unit, &req, now)?,
        Err(exc) => exc?,
    };
    let fault = w.take_link_fault(dev);
    let outcome = apply_fault(resp, fault, function, &mut w.rng);
    tcp_bytes(header, outcome, &mut w.rng)
}
