//! Test clients for the simulator's endpoints: a raw serial client on a pseudo-terminal and
//! a Modbus TCP client, both speaking through `diflux_protocol`'s frames.
#![allow(dead_code)]

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::Path;
use std::time::Duration;

use diflux_protocol::modbus::{self, Mbap, Request, Response};
use diflux_sim::{SimConfig, SimHandle, Simulator};
use tempfile::TempDir;
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::{Instant, timeout};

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

/// A serial client on a pseudo-terminal path, in raw mode as a serial driver would set it.
pub struct Serial {
    fd: AsyncFd<OwnedFd>,
}

impl Serial {
    /// Opens `path` (a symlink to a pseudo-terminal).
    pub fn open(path: &Path) -> io::Result<Self> {
        let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: opening a NUL-terminated path.
        let fd =
            unsafe { libc::open(c.as_ptr(), libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: fd was just opened and is owned here.
        let fd = unsafe { OwnedFd::from_raw_fd(fd) };
        // SAFETY: termios is plain data filled by tcgetattr.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            libc::tcgetattr(fd.as_raw_fd(), &mut t);
            libc::cfmakeraw(&mut t);
            libc::tcsetattr(fd.as_raw_fd(), libc::TCSANOW, &t);
            libc::tcflush(fd.as_raw_fd(), libc::TCIFLUSH);
        }
        // SAFETY: fd stays open for the AsyncFd's lifetime.
        let fd = unsafe { AsyncFd::register(fd) }.map_err(io::Error::from)?;
        Ok(Self { fd })
    }

    /// Writes all bytes.
    pub async fn write_all(&self, mut buf: &[u8]) -> io::Result<()> {
        while !buf.is_empty() {
            let mut g = self.fd.writable().await?;
            match g.try_io(|fd| {
                // SAFETY: valid buffer.
                let n = unsafe { libc::write(fd.as_raw_fd(), buf.as_ptr().cast(), buf.len()) };
                if n < 0 {
                    Err(io::Error::last_os_error())
                } else {
                    Ok(n as usize)
                }
            }) {
                Ok(r) => buf = &buf[r?..],
                Err(_) => continue,
            }
        }
        Ok(())
    }

    /// Reads what is available (waits for at least one byte).
    pub async fn read_some(&self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            let mut g = self.fd.readable().await?;
            match g.try_io(|fd| {
                // SAFETY: valid buffer.
                let n = unsafe { libc::read(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
                if n < 0 {
                    Err(io::Error::last_os_error())
                } else {
                    Ok(n as usize)
                }
            }) {
                Ok(r) => return r,
                Err(_) => continue,
            }
        }
    }

    /// Everything received within `d`.
    pub async fn read_for(&self, d: Duration) -> Vec<u8> {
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
    pub async fn read_line(&self, d: Duration) -> Option<Vec<u8>> {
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
    pub async fn query(&self, line: &str, d: Duration) -> Option<Vec<u8>> {
        self.write_all(line.as_bytes()).await.ok()?;
        self.read_line(d).await
    }

    /// Sends an RTU request and returns the raw reply frame (None = nothing within `d`).
    pub async fn rtu_raw(&self, unit: u8, req: &Request, d: Duration) -> Option<Vec<u8>> {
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
    pub async fn rtu(&self, unit: u8, req: &Request) -> Result<Response, String> {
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
    pub async fn regs(&self, unit: u8, req: &Request) -> Vec<u16> {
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
