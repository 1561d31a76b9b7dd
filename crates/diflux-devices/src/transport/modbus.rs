//! Modbus links: one task per RS-485 bus (RTU) or per TCP endpoint, serialising the requests
//! of every unit on it.
//!
//! The task owns the port. Every request has a timeout. After an RTU timeout or error the
//! tokio-modbus context is rebuilt and the line drained, because the RTU client has no
//! transaction ids and would otherwise take a late reply for the answer to the next request:
//! after a timeout the bus stays silent for the late-reply window (the request's timeout
//! again) and everything arriving in it is discarded; before every request the OS input
//! buffer is cleared.
//! Reply lengths and echoes are checked here, so a driver only sees well-formed replies.
//! A lost port or connection is reopened on the next request, with exponential backoff
//! between failed attempts.

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;
use tokio_modbus::client::{Client, Context};
use tokio_modbus::prelude::SlaveContext;
use tokio_modbus::{Request, Response, Slave};

use super::serial::{self, SharedPort};
use super::{Backoff, BackoffConfig, SerialSettings};
use crate::error::LinkError;
use diflux_protocol::ExceptionCode;
pub use diflux_protocol::modbus::Request as ModbusRequest;

/// Adapter from the protocol crate's request to tokio-modbus's.
fn to_tokio(request: &ModbusRequest) -> Request<'_> {
    match request {
        ModbusRequest::ReadHolding { address, count } => {
            Request::ReadHoldingRegisters(*address, *count)
        }
        ModbusRequest::ReadInput { address, count } => {
            Request::ReadInputRegisters(*address, *count)
        }
        ModbusRequest::WriteSingle { address, value } => {
            Request::WriteSingleRegister(*address, *value)
        }
        ModbusRequest::WriteMultiple { address, values } => {
            Request::WriteMultipleRegisters(*address, values.as_slice().into())
        }
    }
}

/// Checks that a tokio-modbus response is the complete answer to `request`: register count,
/// echoed address and value of writes.
fn check(request: &ModbusRequest, response: Response) -> Result<ModbusReply, LinkError> {
    let bad = |what: String| Err(LinkError::Malformed(what));
    match (request, response) {
        (ModbusRequest::ReadHolding { count, .. }, Response::ReadHoldingRegisters(words))
        | (ModbusRequest::ReadInput { count, .. }, Response::ReadInputRegisters(words)) => {
            if words.len() == usize::from(*count) {
                Ok(ModbusReply::Words(words))
            } else {
                bad(format!(
                    "{} registers in reply, {} requested",
                    words.len(),
                    count
                ))
            }
        }
        (ModbusRequest::WriteSingle { address, value }, Response::WriteSingleRegister(a, v)) => {
            if (a, v) == (*address, *value) {
                Ok(ModbusReply::Written)
            } else {
                bad(format!(
                    "write echo {a}={v:#06x}, sent {address}={value:#06x}"
                ))
            }
        }
        (
            ModbusRequest::WriteMultiple { address, values },
            Response::WriteMultipleRegisters(a, n),
        ) => {
            if a == *address && usize::from(n) == values.len() {
                Ok(ModbusReply::Written)
            } else {
                bad(format!(
                    "write echo {n} registers at {a}, sent {} at {address}",
                    values.len()
                ))
            }
        }
        (req, resp) => bad(format!("reply {resp:?} does not answer {req:?}")),
    }
}

/// A checked Modbus reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModbusReply {
    /// Register values of a read, exactly as many as requested.
    Words(Vec<u16>),
    /// A write was acknowledged with the correct echo.
    Written,
}

/// Where a Modbus link goes.
#[derive(Debug, Clone, PartialEq)]
pub enum ModbusEndpoint {
    /// An RS-485 bus on a serial port (Modbus RTU).
    Rtu {
        /// Serial device path.
        port: PathBuf,
        /// Line settings.
        settings: SerialSettings,
    },
    /// A Modbus TCP server.
    Tcp {
        /// Server address.
        addr: SocketAddr,
    },
}

impl fmt::Display for ModbusEndpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Rtu { port, .. } => write!(f, "{}", port.display()),
            Self::Tcp { addr } => write!(f, "tcp://{addr}"),
        }
    }
}

/// Counters of a link, for diagnostics and tests.
#[derive(Debug, Default)]
pub struct LinkStats {
    /// Requests sent.
    pub requests: AtomicU64,
    /// Requests that timed out.
    pub timeouts: AtomicU64,
    /// Times the Modbus context was rebuilt on an open port.
    pub rebuilds: AtomicU64,
    /// Times the port or connection was opened (the first open included).
    pub opens: AtomicU64,
    /// Bytes discarded while draining the line after a failure.
    pub drained_bytes: AtomicU64,
}

impl LinkStats {
    /// Current value of a counter.
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}

/// Tuning of a Modbus link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModbusLinkOptions {
    /// Reopen policy.
    pub backoff: BackoffConfig,
    /// After a garbled reply the line must be quiet this long before the next request
    /// (RTU only), so that the rest of the reply is not taken for the next one.
    pub drain_quiet: Duration,
    /// Upper bound of a drain beyond its minimum (a device that never stops talking).
    pub drain_max: Duration,
}

impl Default for ModbusLinkOptions {
    fn default() -> Self {
        Self {
            backoff: BackoffConfig::default(),
            drain_quiet: Duration::from_millis(20),
            drain_max: Duration::from_millis(500),
        }
    }
}

struct Job {
    unit: u8,
    request: ModbusRequest,
    timeout: Duration,
    reply: oneshot::Sender<Result<ModbusReply, LinkError>>,
}

/// Handle to the task owning one Modbus bus or connection; cheap to clone.
#[derive(Clone)]
pub struct ModbusLink {
    endpoint: Arc<str>,
    tx: mpsc::Sender<Job>,
    stats: Arc<LinkStats>,
}

impl fmt::Debug for ModbusLink {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ModbusLink")
            .field("endpoint", &self.endpoint)
            .finish_non_exhaustive()
    }
}

impl ModbusLink {
    /// Starts the task owning `endpoint` on the current tokio runtime. It opens the port on
    /// the first request and stops when the last handle is dropped.
    pub fn spawn(endpoint: ModbusEndpoint, options: ModbusLinkOptions) -> Self {
        let (tx, rx) = mpsc::channel(64);
        let stats = Arc::new(LinkStats::default());
        let name: Arc<str> = endpoint.to_string().into();
        let actor = Actor {
            name: name.clone(),
            endpoint,
            options,
            backoff: Backoff::new(options.backoff),
            session: None,
            last_error: None,
            stats: stats.clone(),
            last_frame_end: None,
        };
        tokio::spawn(actor.run(rx));
        Self {
            endpoint: name,
            tx,
            stats,
        }
    }

    /// The port path or TCP address, for messages.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The link's counters.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Sends one request to `unit` and waits for its checked reply. `timeout` bounds the
    /// transport call itself; queueing behind other units' requests is not counted.
    pub async fn call(
        &self,
        unit: u8,
        request: ModbusRequest,
        timeout: Duration,
    ) -> Result<ModbusReply, LinkError> {
        let (reply, rx) = oneshot::channel();
        let job = Job {
            unit,
            request,
            timeout,
            reply,
        };
        let closed = || LinkError::Closed(self.endpoint.to_string());
        self.tx.send(job).await.map_err(|_| closed())?;
        rx.await.map_err(|_| closed())?
    }

    /// Sends a read request and returns exactly the registers asked for.
    pub async fn read(
        &self,
        unit: u8,
        request: ModbusRequest,
        timeout: Duration,
    ) -> Result<Vec<u16>, LinkError> {
        match self.call(unit, request, timeout).await? {
            ModbusReply::Words(w) => Ok(w),
            ModbusReply::Written => Err(LinkError::Malformed("write reply to a read".into())),
        }
    }

    /// Sends a write request and checks its echo.
    pub async fn write(
        &self,
        unit: u8,
        request: ModbusRequest,
        timeout: Duration,
    ) -> Result<(), LinkError> {
        match self.call(unit, request, timeout).await? {
            ModbusReply::Written => Ok(()),
            ModbusReply::Words(_) => Err(LinkError::Malformed("read reply to a write".into())),
        }
    }
}

enum Session {
    Rtu { port: SharedPort, ctx: Context },
    Tcp { ctx: Context },
}

impl Session {
    fn ctx(&mut self) -> &mut Context {
        match self {
            Session::Rtu { ctx, .. } | Session::Tcp { ctx } => ctx,
        }
    }
}

/// How a failed request leaves the link.
#[derive(Clone, Copy)]
enum Recovery {
    /// The reply was a complete frame (an exception): start afresh without draining.
    Rebuild,
    /// The line may still carry the rest of a garbled reply: drain until quiet, rebuild.
    Resync,
    /// No reply in time: one may still come. Discard everything for the late-reply window
    /// (the request's timeout again), then rebuild.
    AwaitLate(Duration),
}

struct Actor {
    name: Arc<str>,
    endpoint: ModbusEndpoint,
    options: ModbusLinkOptions,
    backoff: Backoff,
    session: Option<Session>,
    last_error: Option<String>,
    stats: Arc<LinkStats>,
    last_frame_end: Option<Instant>,
}

impl Actor {
    async fn run(mut self, mut rx: mpsc::Receiver<Job>) {
        while let Some(job) = rx.recv().await {
            // A caller that gave up before its turn came must not have its write executed
            // later, out of context.
            if job.reply.is_closed() {
                continue;
            }
            let result = self.handle(job.unit, &job.request, job.timeout).await;
            // The caller may have given up waiting; nothing to do then.
            let _ = job.reply.send(result);
        }
        if let Some(mut s) = self.session.take() {
            let _ = s.ctx().disconnect().await;
        }
    }

    async fn handle(
        &mut self,
        unit: u8,
        request: &ModbusRequest,
        timeout: Duration,
    ) -> Result<ModbusReply, LinkError> {
        self.ensure_open(timeout).await?;
        self.inter_frame_gap().await;
        let session = self.session.as_mut().expect("opened above");
        // Stale bytes (the tail of a late reply) must not become part of this reply.
        let cleared = match session {
            Session::Rtu { port, .. } => port.clear_input(),
            Session::Tcp { .. } => Ok(()),
        };
        if let Err(e) = cleared {
            return Err(self.lost(e));
        }
        let ctx = self.session.as_mut().expect("opened above").ctx();
        ctx.set_slave(Slave(unit));
        self.stats.requests.fetch_add(1, Ordering::Relaxed);
        let outcome = tokio::time::timeout(timeout, ctx.call(to_tokio(request))).await;
        self.last_frame_end = Some(Instant::now());
        let (err, recovery) = match outcome {
            Err(_) => {
                self.stats.timeouts.fetch_add(1, Ordering::Relaxed);
                (LinkError::Timeout(timeout), Recovery::AwaitLate(timeout))
            }
            Ok(Ok(Ok(response))) => match check(request, response) {
                Ok(reply) => return Ok(reply),
                Err(e) => (e, Recovery::Resync),
            },
            Ok(Ok(Err(code))) => (
                LinkError::Exception(ExceptionCode::from_code(u8::from(code))),
                Recovery::Rebuild,
            ),
            Ok(Err(tokio_modbus::Error::Protocol(e))) => {
                (LinkError::Malformed(e.to_string()), Recovery::Resync)
            }
            Ok(Err(tokio_modbus::Error::Transport(e))) => {
                if e.kind() == io::ErrorKind::InvalidData {
                    (LinkError::Malformed(e.to_string()), Recovery::Resync)
                } else {
                    let err = self.lost(e);
                    return Err(err);
                }
            }
        };
        tracing::debug!(link = %self.name, unit, error = %err, "Modbus request failed");
        self.recover(recovery).await;
        Err(err)
    }

    /// Keeps the RTU silent interval of 3.5 characters between frames.
    async fn inter_frame_gap(&mut self) {
        let wake = match (&self.endpoint, self.last_frame_end) {
            (ModbusEndpoint::Rtu { settings, .. }, Some(end)) => {
                Some(end + Duration::from_secs_f64(settings.rtu_frame_gap_s()))
            }
            _ => None,
        };
        if let Some(wake) = wake {
            tokio::time::sleep_until(wake).await;
        }
    }

    async fn recover(&mut self, recovery: Recovery) {
        match (recovery, self.session.take()) {
            (_, None) => {}
            (Recovery::Rebuild, Some(session @ Session::Tcp { .. })) => {
                self.session = Some(session);
            }
            (_, Some(Session::Tcp { mut ctx })) => {
                // A TCP stream cut mid-frame cannot be resynchronised: reconnect. Transaction
                // ids already keep late replies from being taken for later answers.
                let _ = ctx.disconnect().await;
            }
            (recovery, Some(Session::Rtu { port, ctx })) => {
                drop(ctx);
                let min = match recovery {
                    Recovery::Rebuild => None,
                    Recovery::Resync => Some(Duration::ZERO),
                    Recovery::AwaitLate(window) => Some(window),
                };
                if let Some(min) = min {
                    match port
                        .drain(min, self.options.drain_quiet, min + self.options.drain_max)
                        .await
                    {
                        Ok(n) => {
                            self.stats
                                .drained_bytes
                                .fetch_add(n as u64, Ordering::Relaxed);
                        }
                        Err(e) => {
                            self.lost(e);
                            return;
                        }
                    }
                }
                let ctx = tokio_modbus::client::rtu::attach(port.clone());
                self.stats.rebuilds.fetch_add(1, Ordering::Relaxed);
                self.session = Some(Session::Rtu { port, ctx });
            }
        }
    }

    /// Closes the session after an I/O error and returns the error to report.
    fn lost(&mut self, e: io::Error) -> LinkError {
        tracing::warn!(link = %self.name, error = %e, "Modbus link lost; reopening on the next request");
        self.session = None;
        self.last_error = Some(e.to_string());
        LinkError::Lost {
            endpoint: self.name.to_string(),
            reason: e.to_string(),
        }
    }

    async fn ensure_open(&mut self, timeout: Duration) -> Result<(), LinkError> {
        if self.session.is_some() {
            return Ok(());
        }
        let now = Instant::now();
        if let Some(left) = self.backoff.wait_left(now) {
            return Err(LinkError::Unavailable {
                endpoint: self.name.to_string(),
                reason: format!(
                    "{}; next attempt in {} ms",
                    self.last_error.as_deref().unwrap_or("closed"),
                    left.as_millis()
                ),
            });
        }
        let opened = match &self.endpoint {
            ModbusEndpoint::Rtu { port, settings } => serial::open(port, settings).map(|p| {
                let port = SharedPort::new(p);
                let ctx = tokio_modbus::client::rtu::attach(port.clone());
                Session::Rtu { port, ctx }
            }),
            ModbusEndpoint::Tcp { addr } => {
                match tokio::time::timeout(timeout, tokio::net::TcpStream::connect(addr)).await {
                    Err(_) => Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!("connect timed out after {} ms", timeout.as_millis()),
                    )),
                    Ok(Err(e)) => Err(e),
                    Ok(Ok(stream)) => {
                        // Requests are small and latency-bound.
                        let _ = stream.set_nodelay(true);
                        Ok(Session::Tcp {
                            ctx: tokio_modbus::client::tcp::attach(stream),
                        })
                    }
                }
            }
        };
        match opened {
            Ok(session) => {
                self.stats.opens.fetch_add(1, Ordering::Relaxed);
                self.backoff.succeeded();
                self.last_error = None;
                self.last_frame_end = None;
                self.session = Some(session);
                if self.stats.opens.load(Ordering::Relaxed) > 1 {
                    tracing::info!(link = %self.name, "Modbus link reopened");
                    crate::health::record_reconnect(&self.name);
                }
                Ok(())
            }
            Err(e) => {
                self.backoff.failed(Instant::now());
                tracing::debug!(link = %self.name, error = %e, "cannot open");
                self.last_error = Some(e.to_string());
                Err(LinkError::Unavailable {
                    endpoint: self.name.to_string(),
                    reason: e.to_string(),
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_protocol::modbus::{Response as Pdu, rtu_decode, rtu_encode};
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio_serial::SerialPort;

    /// A slave on the master side of a pseudo-terminal pair: answers every read with two
    /// registers holding the request's sequence number, the first reply `late` late.
    /// Returns the slave side's path and the slave end (kept open for the test's duration).
    fn scripted_slave(late: Duration) -> (PathBuf, tokio_serial::SerialStream) {
        let (mut master, slave) = tokio_serial::SerialStream::pair().expect("pty pair");
        let path = PathBuf::from(slave.name().expect("pty name"));
        tokio::spawn(async move {
            let mut buf = Vec::new();
            let mut chunk = [0u8; 64];
            let mut seq = 0u16;
            loop {
                let Ok(n) = master.read(&mut chunk).await else {
                    return;
                };
                buf.extend_from_slice(&chunk[..n]);
                while let Some(Ok(len)) = ModbusRequest::rtu_frame_len(&buf) {
                    if buf.len() < len {
                        break;
                    }
                    let frame: Vec<u8> = buf.drain(..len).collect();
                    let (unit, pdu) = rtu_decode(&frame).expect("valid frame");
                    let req = ModbusRequest::decode(pdu).expect("valid request");
                    seq += 1;
                    if seq == 1 {
                        tokio::time::sleep(late).await;
                    }
                    let reply = Pdu::Registers {
                        function: req.function(),
                        values: vec![seq, seq],
                    };
                    let _ = master.write_all(&rtu_encode(unit, &reply.encode())).await;
                }
            }
        });
        (path, slave)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_late_rtu_reply_within_the_window_never_answers_the_next_request() {
        let timeout = Duration::from_millis(100);
        let (path, _slave) = scripted_slave(Duration::from_millis(160));
        let link = ModbusLink::spawn(
            ModbusEndpoint::Rtu {
                port: path,
                settings: SerialSettings::modbus_rtu(),
            },
            ModbusLinkOptions::default(),
        );
        let read = ModbusRequest::ReadInput {
            address: 0,
            count: 2,
        };
        assert_eq!(
            link.read(11, read.clone(), timeout).await,
            Err(LinkError::Timeout(timeout))
        );
        // Same unit, same registers: only the sequence number tells the replies apart.
        assert_eq!(link.read(11, read.clone(), timeout).await, Ok(vec![2, 2]));
        assert_eq!(link.read(11, read, timeout).await, Ok(vec![3, 3]));
        let st = link.stats();
        assert_eq!(LinkStats::get(&st.timeouts), 1);
        assert_eq!(LinkStats::get(&st.rebuilds), 1);
        assert!(
            LinkStats::get(&st.drained_bytes) >= 9,
            "the late reply was drained"
        );
    }

    #[test]
    fn reply_length_is_checked() {
        let req = ModbusRequest::ReadInput {
            address: 0,
            count: 2,
        };
        assert_eq!(
            check(&req, Response::ReadInputRegisters(vec![1, 2])),
            Ok(ModbusReply::Words(vec![1, 2]))
        );
        assert!(matches!(
            check(&req, Response::ReadInputRegisters(vec![1])),
            Err(LinkError::Malformed(_))
        ));
        assert!(matches!(
            check(&req, Response::ReadHoldingRegisters(vec![1, 2])),
            Err(LinkError::Malformed(_))
        ));
    }

    #[test]
    fn write_echo_is_checked() {
        let req = ModbusRequest::WriteSingle {
            address: 5,
            value: 7,
        };
        assert_eq!(
            check(&req, Response::WriteSingleRegister(5, 7)),
            Ok(ModbusReply::Written)
        );
        assert!(check(&req, Response::WriteSingleRegister(5, 8)).is_err());
        let req = ModbusRequest::WriteMultiple {
            address: 10,
            values: vec![1, 2, 3],
        };
        assert_eq!(
            check(&req, Response::WriteMultipleRegisters(10, 3)),
            Ok(ModbusReply::Written)
        );
        assert!(check(&req, Response::WriteMultipleRegisters(10, 2)).is_err());
    }
}
