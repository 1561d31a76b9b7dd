//! Serves the RS-485 bus: every Modbus unit of the instrument answers RTU frames on one
//! pseudo-terminal, one request at a time, as on a real half-duplex bus.

use std::path::PathBuf;
use std::time::Duration;

use diflux_protocol::modbus::{self, Request, Response};
use tokio::sync::watch;

use super::pty::{Pty, linked};
use super::{Outcome, apply_fault, decode, rtu_bytes};
use crate::Ctx;

/// The silence (real time) after which buffered bytes are taken as a complete, possibly
/// broken, frame. It is longer than 3.5 characters at any baud rate a pseudo-terminal client
/// sets.
const FRAME_GAP: Duration = Duration::from_millis(15);

/// Serves the bus behind the symlink `link` while the port is present, recreating the
/// pseudo-terminal whenever it comes back.
pub(crate) async fn serve(ctx: Ctx, link: PathBuf, mut present: watch::Receiver<bool>, first: Pty) {
    let mut pty = Some(first);
    loop {
        let Some(mut p) = linked(pty.take(), &link, "the simulated RS-485 bus") else {
            return;
        };
        run(&ctx, &mut p, &mut present).await;
        let _ = std::fs::remove_file(&link);
        drop(p);
        if present.wait_for(|v| *v).await.is_err() {
            return;
        }
    }
}

async fn run(ctx: &Ctx, pty: &mut Pty, present: &mut watch::Receiver<bool>) {
    let mut buf: Vec<u8> = Vec::new();
    let mut rd = [0u8; 512];
    loop {
        tokio::select! {
            r = pty.read(&mut rd) => {
                let Ok(n) = r else { return };
                buf.extend_from_slice(&rd[..n]);
                while let Some(Ok(len)) = Request::rtu_frame_len(&buf) {
                    if buf.len() < len {
                        break;
                    }
                    let frame: Vec<u8> = buf.drain(..len).collect();
                    if !handle(ctx, pty, &frame).await {
                        // A broken frame: resynchronise on the next silence.
                        buf.clear();
                    }
                }
                if buf.len() > 260 {
                    buf.clear();
                }
            }
            _ = tokio::time::sleep(FRAME_GAP), if !buf.is_empty() => {
                let frame = std::mem::take(&mut buf);
                handle(ctx, pty, &frame).await;
            }
            r = present.changed() => {
                if r.is_err() || !*present.borrow() {
                    return;
                }
            }
        }
    }
}

/// Answers one frame and returns false if it was not a valid frame (a bad CRC gets no
/// answer, as Modbus requires). A valid frame with an unknown function gets exception 0x01.
async fn handle(ctx: &Ctx, pty: &mut Pty, frame: &[u8]) -> bool {
    let Ok((unit, pdu)) = modbus::rtu_decode(frame) else {
        return false;
    };
    let now = ctx.clock.now_s();
    let reply = {
        let mut w = ctx.world();
        if unit == 0 {
            // Broadcast: every unit executes a write, none answers.
            if let Ok(req @ (Request::WriteSingle { .. } | Request::WriteMultiple { .. })) =
                Request::decode(pdu)
            {
                for u in w.all_units() {
                    let _ = w.modbus(u, &req, now);
                }
            }
            return true;
        }
        let Some(dev) = w.unit_device(unit) else {
            return true;
        };
        let function = pdu.first().copied().unwrap_or(0) & 0x7F;
        let resp: Option<Response> = match decode(pdu) {
            Ok(req) => w.modbus(unit, &req, now),
            Err(exc) => exc,
        };
        let Some(resp) = resp else { return true };
        let fault = w.take_link_fault(dev);
        let outcome: Outcome = apply_fault(resp, fault, function, &mut w.rng);
        rtu_bytes(unit, outcome)
    };
    if let Some((bytes, extra)) = reply {
        let char_s = ctx.desc.rtu_bus.settings().char_time_s();
        let latency = ctx.cfg.endpoints.modbus_latency_ms / 1000.0 + char_s * bytes.len() as f64;
        crate::SimClock::sleep_real(ctx.clock.real(latency) + extra).await;
        let _ = pty.write_all(&bytes).await;
    }
    true
}
