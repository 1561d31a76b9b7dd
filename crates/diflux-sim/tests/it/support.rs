//! Test clients for the simulator's endpoints: a raw serial client on a pseudo-terminal and
//! a Modbus TCP client, both speaking through `diflux_protocol`'s frames.
// The round-trip benchmark includes this file too and uses only part of it.
#![allow(dead_code)]

use std::io;
use std::path::Path;
use std::time::Duration;

use diflux_protocol::modbus::{self, Mbap, Request, Response};
use diflux_sim::{SimConfig, SimHandle, Simulator};
use tempfile::TempDir;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::{Instant, timeout};
use tokio_serial::{ClearBuffer, SerialPort, SerialPortBuilderExt, SerialStream};

/// The default station without noise, at 50× real time, on a free TCP port.
pub fn fast_config() -> SimConfig {
    let mut c = SimConfig::default().noiseless();
    c.clock.speed = 50.0;
    c.clock.start = Some("2026-12-12T08:00:00Z".into());
    c.endpoints.tcp_port = 0;
    c
}

/// Starts a simulator in a fresh directory under the system temp dir, which is removed when
/// dropped: it comes first, so that a `let (dir, sim)` drops the simulator (which writes its
/// truth file as it stops) before it.
pub async fn start(name: &str, cfg: SimConfig) -> (TempDir, SimHandle) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("diflux-sim-test-{name}-"))
        .tempdir()
        .expect("temporary directory");
    let h = Simulator::start(cfg, dir.path())
        .await
        .expect("simulator starts");
    (dir, h)
}

/// The lines of the variometer file at `path` (header included), once it holds at least
/// `lines` of them. A simulator that is up has its file from the instrument's midnight up to
/// its clock (eight hours of seconds for a start at 08:00) and writes a line a second after;
/// the wait ends with a panic after a minute, which no working simulator needs.
pub async fn variometer_lines(path: &Path, lines: usize) -> Vec<String> {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        // Only whole lines: the writer may be in the middle of one.
        let whole: Vec<String> = text
            .split_inclusive("\r\n")
            .filter(|l| l.ends_with("\r\n"))
            .map(str::to_string)
            .collect();
        if whole.len() >= lines {
            return whole;
        }
        assert!(
            Instant::now() < end,
            "{} holds {} of {lines} lines after a minute",
            path.display(),
            whole.len()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A serial client on a pseudo-terminal path, in raw mode as a serial driver would set it.
pub struct Serial {
    port: SerialStream,
}

impl Serial {
    /// Opens `path` (a symlink to a pseudo-terminal), discarding input that arrived before.
    pub fn open(path: &Path) -> io::Result<Self> {
        // Not exclusive: the tests reopen ports and run beside the simulator's own handle.
        let port = tokio_serial::new(path.to_string_lossy(), 9600)
            .exclusive(false)
            .open_native_async()?;
        port.clear(ClearBuffer::Input)?;
        Ok(Self { port })
    }

    /// Writes all bytes.
    pub async fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.port.write_all(buf).await
    }

    /// Reads what is available (waits for at least one byte).
    pub async fn read_some(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.port.read(buf).await
    }

    /// Everything received within `d`.
    pub async fn read_for(&mut self, d: Duration) -> Vec<u8> {
        let end = Instant::now() + d;
        let mut out = Vec::new();
        let mut buf = [0u8; 512];
        while let Ok(Ok(n)) = timeout(
            end.saturating_duration_since(Instant::now()),
            self.read_some(&mut buf),
        )
        .await
        {
            if n == 0 {
                break;
            }
            out.extend_from_slice(&buf[..n]);
        }
        out
    }

    /// One line up to LF, or None after `d`.
    pub async fn read_line(&mut self, d: Duration) -> Option<Vec<u8>> {
        let end = Instant::now() + d;
        let mut out = Vec::new();
        let mut b = [0u8; 1];
        loop {
            let n = timeout(
                end.saturating_duration_since(Instant::now()),
                self.read_some(&mut b),
            )
            .await
            .ok()?
            .ok()?;
            if n == 1 {
                out.push(b[0]);
                if b[0] == b'\n' {
                    return Some(out);
                }
            }
        }
    }

    /// Sends a line and returns the reply line.
    pub async fn query(&mut self, line: &str, d: Duration) -> Option<Vec<u8>> {
        self.write_all(line.as_bytes()).await.ok()?;
        self.read_line(d).await
    }

    /// Sends an RTU request and returns the raw reply frame (None = nothing within `d`).
    pub async fn rtu_raw(&mut self, unit: u8, req: &Request, d: Duration) -> Option<Vec<u8>> {
        self.write_all(&modbus::rtu_encode(unit, &req.encode()))
            .await
            .ok()?;
        let end = Instant::now() + d;
        let mut out = Vec::new();
        let mut buf = [0u8; 512];
        loop {
            if let Some(Ok(len)) = Response::rtu_frame_len(&out)
                && out.len() >= len
            {
                return Some(out);
            }
            match timeout(
                end.saturating_duration_since(Instant::now()),
                self.read_some(&mut buf),
            )
            .await
            {
                Ok(Ok(n)) => out.extend_from_slice(&buf[..n]),
                _ => return if out.is_empty() { None } else { Some(out) },
            }
        }
    }

    /// An RTU request decoded and checked against the request.
    pub async fn rtu(&mut self, unit: u8, req: &Request) -> Result<Response, String> {
        let raw = self
            .rtu_raw(unit, req, Duration::from_secs(2))
            .await
            .ok_or("no reply")?;
        let (u, pdu) = modbus::rtu_decode(&raw).map_err(|e| e.to_string())?;
        if u != unit {
            return Err(format!("reply from unit {u}"));
        }
        Response::decode(req, pdu).map_err(|e| e.to_string())
    }

    /// Registers read over RTU.
    pub async fn regs(&mut self, unit: u8, req: &Request) -> Vec<u16> {
        self.rtu(unit, req).await.unwrap().into_registers().unwrap()
    }
}

/// A Modbus TCP client.
pub struct Tcp {
    s: TcpStream,
    tid: u16,
}

impl Tcp {
    /// Connects.
    pub async fn connect(addr: std::net::SocketAddr) -> io::Result<Self> {
        Ok(Self {
            s: TcpStream::connect(addr).await?,
            tid: 0,
        })
    }

    /// One request; the raw reply frame (None = nothing within `d` or closed).
    pub async fn raw(&mut self, unit: u8, req: &Request, d: Duration) -> Option<Vec<u8>> {
        self.tid = self.tid.wrapping_add(1);
        let f = modbus::tcp_encode(
            Mbap {
                transaction: self.tid,
                unit,
            },
            &req.encode(),
        );
        self.s.write_all(&f).await.ok()?;
        let end = Instant::now() + d;
        let mut out = Vec::new();
        let mut buf = [0u8; 512];
        loop {
            if let Some(Ok(len)) = modbus::tcp_frame_len(&out)
                && out.len() >= len
            {
                return Some(out);
            }
            match timeout(
                end.saturating_duration_since(Instant::now()),
                self.s.read(&mut buf),
            )
            .await
            {
                Ok(Ok(0)) | Ok(Err(_)) | Err(_) => {
                    return if out.is_empty() { None } else { Some(out) };
                }
                Ok(Ok(n)) => out.extend_from_slice(&buf[..n]),
            }
        }
    }

    /// One request decoded and checked.
    pub async fn req(&mut self, unit: u8, req: &Request) -> Result<Response, String> {
        let raw = self
            .raw(unit, req, Duration::from_secs(2))
            .await
            .ok_or("no reply")?;
        let (h, pdu) = modbus::tcp_decode(&raw).map_err(|e| e.to_string())?;
        if h.transaction != self.tid || h.unit != unit {
            return Err(format!("reply header {h:?}"));
        }
        Response::decode(req, pdu).map_err(|e| e.to_string())
    }
}
