//! Serves the scalar magnetometer, which streams one line per sample on its pseudo-terminal,
//! written as the station's description of the stream says (`ScalarProfile::line`).

use std::path::PathBuf;

use diflux_protocol::scalar::{ScalarProfile, ScalarSample, ScalarStream};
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

/// The stream as the station describes it; a description that does not compile was refused
/// when the station's configuration was checked, and the built-in stream is served instead.
fn described_stream(ctx: &Ctx) -> ScalarStream {
    let profile = ctx.world().desc.scalar.clone();
    profile.stream().unwrap_or_else(|_| {
        ScalarProfile {
            line: diflux_protocol::scalar::default_line(),
            ..profile
        }
        .stream()
        .expect("the built-in stream compiles")
    })
}

/// The line of a sample with a digit corrupted, as a line garbled on the way: the field's
/// third character when the line writes it as `%8.2f` (the built-in stream), else the first
/// digit past the middle of the line. A stream without a checksum shows it as a field that is
/// not a number, one with a checksum as a checksum that does not match.
fn corrupted(stream: &ScalarStream, sample: &ScalarSample) -> Option<Vec<u8>> {
    let mut line = stream.encode(sample).ok()?;
    let field = format!("{:8.2}", sample.field_nt);
    let at = match line
        .windows(field.len())
        .position(|w| w == field.as_bytes())
    {
        Some(at) => at + 2,
        None => (line.len() / 2..line.len()).find(|&i| line[i].is_ascii_digit())?,
    };
    line[at] = b'?';
    Some(line)
}

async fn run(ctx: &Ctx, pty: &mut Pty, present: &mut watch::Receiver<bool>) {
    let stream = described_stream(ctx);
    let interval = stream.profile().interval_s;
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
                let (sample, fault) = {
                    let mut w = ctx.world();
                    let f = w.scalar_sample(next);
                    let q = w.cfg.scalar.quality;
                    let s = ScalarSample { unix_ms: (next * 1000.0).round() as i64, field_nt: f, quality: Some(q) };
                    (s, w.take_link_fault(DeviceId::Scalar))
                };
                next += interval;
                // A sample the description cannot write (a field beyond its digits) is not sent.
                let Ok(line) = stream.encode(&sample) else { continue };
                let bytes = match fault {
                    None => line,
                    Some(LinkFault::NoReply) => continue,
                    Some(LinkFault::LateReply(d)) => {
                        tokio::time::sleep(d).await;
                        line
                    }
                    Some(LinkFault::Garbage | LinkFault::Exception(_)) => {
                        let mut w = ctx.world();
                        let mut b: Vec<u8> = (0..20).map(|_| w.rng.next_u64() as u8).collect();
                        b.extend_from_slice(b"\r\n");
                        b
                    }
                    Some(LinkFault::BadChecksum) => corrupted(&stream, &sample).unwrap_or(line),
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
