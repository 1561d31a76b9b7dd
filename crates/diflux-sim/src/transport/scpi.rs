//! Serves the SCPI voltmeter on the fluxgate's pseudo-terminal and on a raw TCP socket, one
//! command line at a time: a measurement holds the line for its acquisition time, as an
//! instrument that answers in order does.

use std::path::PathBuf;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

use super::pty::{Pty, linked};
use crate::Ctx;
use crate::faults::{DeviceId, LinkFault};
use crate::scpi::ScpiStep;
use crate::world::World;

/// Longest command line the voltmeter takes.
const MAX_COMMAND: usize = 256;

/// A voltmeter's answer latency (instrument s).
const LATENCY_S: f64 = 0.002;

/// The link a voltmeter session runs on.
enum Io<'a> {
    Pty(&'a mut Pty),
    Tcp(&'a mut TcpStream),
}

impl Io<'_> {
    async fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Io::Pty(p) => p.read(buf).await,
            Io::Tcp(s) => match s.read(buf).await {
                Ok(0) => Err(std::io::ErrorKind::UnexpectedEof.into()),
                r => r,
            },
        }
    }

    async fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match self {
            Io::Pty(p) => p.write_all(buf).await,
            Io::Tcp(s) => s.write_all(buf).await,
        }
    }
}

/// Serves the voltmeter behind the symlink `link` while its port is present.
pub(crate) async fn serve_pty(
    ctx: Ctx,
    link: PathBuf,
    mut present: watch::Receiver<bool>,
    first: Pty,
) {
    let mut pty = Some(first);
    loop {
        let Some(mut p) = linked(pty.take(), &link, "the simulated voltmeter") else {
            return;
        };
        session(&ctx, Io::Pty(&mut p), &mut present).await;
        let _ = std::fs::remove_file(&link);
        drop(p);
        if present.wait_for(|v| *v).await.is_err() {
            return;
        }
    }
}

/// Serves the voltmeter's raw socket while its port is present; rebinds the same address
/// when it returns.
pub(crate) async fn serve_tcp(ctx: Ctx, first: TcpListener, present: watch::Receiver<bool>) {
    super::tcp::serve_listener(
        "the simulated voltmeter",
        first,
        present,
        |mut stream, mut present| {
            let ctx = ctx.clone();
            tokio::spawn(async move {
                session(&ctx, Io::Tcp(&mut stream), &mut present).await;
            });
        },
    )
    .await;
}

/// Answers command lines until the link closes or the port goes.
async fn session(ctx: &Ctx, mut io: Io<'_>, present: &mut watch::Receiver<bool>) {
    let terminator = ctx
        .desc
        .voltmeter
        .as_ref()
        .map_or_else(|| "\n".to_string(), |v| v.terminator.clone());
    let mut line: Vec<u8> = Vec::new();
    let mut rd = [0u8; 256];
    loop {
        let n = tokio::select! {
            r = io.read(&mut rd) => match r {
                Ok(n) => n,
                Err(_) => return,
            },
            r = present.changed() => {
                if r.is_err() || !*present.borrow() { return; }
                continue;
            }
        };
        for &b in &rd[..n] {
            if b != b'\n' {
                line.push(b);
                if line.len() > MAX_COMMAND {
                    line.clear();
                }
                continue;
            }
            let text = String::from_utf8_lossy(&line).trim().to_string();
            line.clear();
            let Some(reply) = answer(ctx, &text).await else {
                continue;
            };
            let fault = ctx.world().take_link_fault(DeviceId::Fluxgate);
            if let Some(bytes) = faulted(ctx, format!("{reply}{terminator}"), fault).await
                && io.write_all(&bytes).await.is_err()
            {
                return;
            }
        }
    }
}

/// Carries out one command, waiting out its latency or acquisition; the reply, if any.
async fn answer(ctx: &Ctx, text: &str) -> Option<String> {
    let step = ctx.world().scpi(text, ctx.clock.now_s());
    match step {
        ScpiStep::Silent => None,
        ScpiStep::Reply(r) => {
            crate::SimClock::sleep_real(ctx.clock.real(LATENCY_S)).await;
            Some(r)
        }
        ScpiStep::Measure {
            count,
            t_req,
            duration_s,
            reply,
        } => {
            crate::SimClock::sleep_real(ctx.clock.real(duration_s + LATENCY_S)).await;
            let volts = ctx.world().scpi_measure(count, t_req);
            reply.then(|| World::scpi_values(&volts))
        }
    }
}

/// The bytes of a reply with a link fault applied, or `None` when no reply comes.
async fn faulted(ctx: &Ctx, text: String, fault: Option<LinkFault>) -> Option<Vec<u8>> {
    match fault {
        None => Some(text.into_bytes()),
        Some(LinkFault::NoReply | LinkFault::Exception(_)) => None,
        Some(LinkFault::LateReply(d)) => {
            tokio::time::sleep(d).await;
            Some(text.into_bytes())
        }
        Some(LinkFault::Garbage | LinkFault::BadChecksum) => {
            let mut w = ctx.world();
            let n = 5 + (w.rng.next_u64() % 20) as usize;
            let mut b: Vec<u8> = (0..n)
                .map(|_| b'0' + (w.rng.next_u64() % 43) as u8)
                .collect();
            b.push(b'\n');
            Some(b)
        }
    }
}
