//! Serves the scalar magnetometer, which streams one line per sample on its pseudo-terminal.

use std::path::PathBuf;

use diflux_protocol::scalar::ScalarSample;
use tokio::sync::watch;

use super::pty::{Pty, linked};
use crate::Ctx;
use crate::faults::{DeviceId, LinkFault};

/// Streams the samples behind the symlink `link` while the port is present.
pub(crate) async fn serve(ctx: Ctx, link: PathBuf, mut present: watch::Receiver<bool>, first: Pty) {
    let mut pty = Some(first);
    loop {
        let Some(mut p) = linked(pty.take(), &link, "the simulated scalar magnetometer") else {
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
    let interval = ctx.cfg.profiles.scalar.interval_s;
    let mut next = (ctx.clock.now_s() / interval).ceil() * interval;
    let mut rd = [0u8; 256];
    loop {
        tokio::select! {
            _ = ctx.clock.sleep_until(next) => {
                let now = ctx.clock.now_s();
                // A client that cannot keep up at a high clock speed loses samples, as a slow
                // reader of a real serial stream would.
                if now - next > 10.0 * interval {
                    next = (now / interval).floor() * interval;
                }
                let (line, fault) = {
                    let mut w = ctx.world();
                    let f = w.scalar_sample(next);
                    let q = w.cfg.scalar.quality;
                    let s = ScalarSample { unix_ms: (next * 1000.0).round() as i64, field_nt: f, quality: q };
                    (s.encode(), w.take_link_fault(DeviceId::Scalar))
                };
                next += interval;
                let bytes = match fault {
                    None => line.into_bytes(),
                    Some(LinkFault::NoReply) => continue,
                    Some(LinkFault::LateReply(d)) => {
                        tokio::time::sleep(d).await;
                        line.into_bytes()
                    }
                    Some(LinkFault::Garbage | LinkFault::Exception(_)) => {
                        let mut w = ctx.world();
                        let mut b: Vec<u8> = (0..20).map(|_| w.rng.next_u64() as u8).collect();
                        b.extend_from_slice(b"\r\n");
                        b
                    }
                    Some(LinkFault::BadChecksum) => {
                        // The stream has no checksum: a corrupted digit makes the line garbled.
                        let mut b = line.into_bytes();
                        b[20] = b'?';
                        b
                    }
                };
                let _ = pty.write_or_drop(&bytes);
            }
            r = pty.read(&mut rd) => {
                // The magnetometer takes no commands: input is read and dropped.
                if r.is_err() { return; }
            }
            r = present.changed() => {
                if r.is_err() || !*present.borrow() { return; }
            }
        }
    }
}
