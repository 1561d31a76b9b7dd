//! Serves an ASCII request/reply device (inclinometer, fluxgate electronics, mark detector)
//! on its own pseudo-terminal.

use std::path::PathBuf;

use diflux_protocol::ascii::{self, MAX_LINE};
use tokio::sync::watch;
use tokio::time::Instant;

use super::pty::{Pty, linked};
use crate::Ctx;
use crate::faults::{DeviceId, LinkFault};
use crate::world::AsciiAction;

enum Pending {
    Line(String),
    Average { n: u16, t_req: f64 },
}

/// Serves `dev` behind the symlink `link` while its port is present.
pub(crate) async fn serve(
    ctx: Ctx,
    dev: DeviceId,
    link: PathBuf,
    mut present: watch::Receiver<bool>,
    first: Pty,
) {
    let mut pty = Some(first);
    loop {
        let what = format!("the simulated device at {}", link.display());
        let Some(mut p) = linked(pty.take(), &link, &what) else {
            return;
        };
        run(&ctx, dev, &mut p, &mut present).await;
        let _ = std::fs::remove_file(&link);
        drop(p);
        if present.wait_for(|v| *v).await.is_err() {
            return;
        }
    }
}

async fn run(ctx: &Ctx, dev: DeviceId, pty: &mut Pty, present: &mut watch::Receiver<bool>) {
    let mut line: Vec<u8> = Vec::new();
    let mut rd = [0u8; 256];
    let mut pending: Option<(Instant, Pending)> = None;
    loop {
        let deadline = pending.as_ref().map(|p| p.0);
        tokio::select! {
            r = pty.read(&mut rd) => {
                let Ok(n) = r else { return };
                for &b in &rd[..n] {
                    line.push(b);
                    if b == b'\n' {
                        let l = std::mem::take(&mut line);
                        if pending.is_some() {
                            let _ = pty.write_all(ascii::encode_error(ascii::ERR_BUSY).as_bytes()).await;
                            continue;
                        }
                        let now = ctx.clock.now_s();
                        let action = ctx.world().ascii(dev, &l, now);
                        pending = match action {
                            AsciiAction::Reply { line, delay_s } => Some((Instant::now() + ctx.clock.real(delay_s), Pending::Line(line))),
                            AsciiAction::Average { n, t_req } => {
                                let d = ctx.desc.fluxgate.acquisition_s(n);
                                Some((Instant::now() + ctx.clock.real(d), Pending::Average { n, t_req }))
                            }
                            AsciiAction::Nothing => None,
                        };
                    } else if line.len() > MAX_LINE {
                        line.clear();
                        let _ = pty.write_all(ascii::encode_error(ascii::ERR_UNKNOWN_COMMAND).as_bytes()).await;
                    }
                }
            }
            _ = sleep_until(deadline), if deadline.is_some() => {
                let Some((_, p)) = pending.take() else { continue };
                let (text, fault) = {
                    let mut w = ctx.world();
                    let text = match p {
                        Pending::Line(l) => Some(l),
                        Pending::Average { n, t_req } => {
                            let reading = w.fluxgate_average(n, t_req);
                            w.fluxgate_reply(&reading)
                        }
                    };
                    (text, w.take_link_fault(dev))
                };
                let Some(text) = text else { continue };
                if let Some(bytes) = faulted(ctx, text, fault).await {
                    let _ = pty.write_all(&bytes).await;
                }
            }
            r = present.changed() => {
                if r.is_err() || !*present.borrow() { return; }
            }
        }
    }
}

async fn sleep_until(d: Option<Instant>) {
    match d {
        Some(d) => crate::SimClock::sleep_real(d.saturating_duration_since(Instant::now())).await,
        None => std::future::pending().await,
    }
}

/// Returns the bytes of a reply line with a link fault applied, or `None` when the fault
/// is that no reply comes.
async fn faulted(ctx: &Ctx, text: String, fault: Option<LinkFault>) -> Option<Vec<u8>> {
    match fault {
        None => Some(text.into_bytes()),
        Some(LinkFault::NoReply) => None,
        Some(LinkFault::LateReply(d)) => {
            tokio::time::sleep(d).await;
            Some(text.into_bytes())
        }
        Some(LinkFault::Garbage) => {
            let mut w = ctx.world();
            let n = 5 + (w.rng.next_u64() % 20) as usize;
            let mut b: Vec<u8> = (0..n).map(|_| w.rng.next_u64() as u8).collect();
            b.extend_from_slice(b"\r\n");
            Some(b)
        }
        Some(LinkFault::BadChecksum) => Some(corrupt_checksum(&text).into_bytes()),
        Some(LinkFault::Exception(_)) => {
            Some(ascii::encode_error(ascii::ERR_HARDWARE).into_bytes())
        }
    }
}

/// Returns the same line with its checksum digits changed.
pub(crate) fn corrupt_checksum(line: &str) -> String {
    match line.rfind('*') {
        Some(i) if line.len() >= i + 3 => {
            let cs = u8::from_str_radix(&line[i + 1..i + 3], 16).unwrap_or(0) ^ 0x21;
            format!("{}*{cs:02X}\r\n", &line[..i])
        }
        _ => line.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_protocol::ProtocolError;

    #[test]
    fn corrupted_checksum_is_rejected() {
        let l = ascii::frame("TLT,+0001.00,+0002.00,+20.0,00");
        let bad = corrupt_checksum(&l);
        assert_ne!(bad, l);
        assert!(matches!(
            ascii::unframe(bad.as_bytes()),
            Err(ProtocolError::BadChecksum { .. })
        ));
    }
}
