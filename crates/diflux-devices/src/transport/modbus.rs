//! Modbus links: one task per RS-485 bus (RTU) or per TCP endpoint, serialising the requests
//! of every unit on it.
//!
//! The task owns the port and frames requests itself ([`modbus_wire`](super::modbus_wire)),
//! so every reply is checked against its request: unit, function, length, echo, and on TCP the
//! transaction id. Every request has a timeout.
//!
//! The late-reply guard (RTU, which has no transaction ids): after a timeout the bus stays
//! silent until the line has been quiet for the late-reply window
//! ([`ModbusLinkOptions::late_reply_quiet`]), and everything arriving meanwhile is discarded;
//! after a garbled reply the line must be quiet for `drain_quiet`; before every request the
//! OS input buffer is cleared; a newly opened port is drained the same way, for a reply still
//! on its way to a program that had the port before. A reply that slips past all of these
//! (later than the window) is still refused when its unit, function or length does not fit
//! the request it seems to answer.
//! A lost port or connection is reopened on the next request, with exponential backoff
//! between failed attempts. A caller may ask for the bytes its exchange put on the wire and
//! took off it ([`ModbusLink::call_traced`]), as the commissioning commands show them.

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tokio::net::TcpStream;
use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;

pub use super::modbus_wire::ModbusReply;
use super::modbus_wire::{self, Failed};
use super::serial::{self, SharedPort};
use super::wire_trace::{Recording, WireTrace};
use super::{Backoff, BackoffConfig, SerialSettings};
use crate::error::LinkError;
pub use diflux_protocol::modbus::Request as ModbusRequest;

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
    /// Times the line was resynchronised (drained, or the connection remade) after a failed
    /// request.
    pub resyncs: AtomicU64,
    /// Times the port or connection was opened (the first open included).
    pub opens: AtomicU64,
    /// Bytes discarded while draining the line after a failure.
    pub drained_bytes: AtomicU64,
    /// Requests repeated after a failure worth repeating.
    pub repeats: AtomicU64,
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
    /// Upper bound of a drain beyond its quiet time (a device that never stops talking).
    pub drain_max: Duration,
    /// After a timeout the line must be quiet this long before the next request (RTU only);
    /// `None`: twice the timeout of the request that timed out.
    pub late_reply_quiet: Option<Duration>,
    /// How many times a request whose reply was lost, garbled or late, or whose device was
    /// busy, is repeated before its error goes to the caller.
    pub repeats: u32,
}

impl Default for ModbusLinkOptions {
    fn default() -> Self {
        Self {
            backoff: BackoffConfig::default(),
            drain_quiet: Duration::from_millis(20),
            drain_max: Duration::from_millis(500),
            late_reply_quiet: None,
            repeats: DEFAULT_REPEATS,
        }
    }
}

/// How many times a link repeats a failed request unless configured otherwise: one garbled
/// or lost reply now and then is normal on an RS-485 bus, two in a row are rare, three mean
/// the device or the line is in trouble.
pub const DEFAULT_REPEATS: u32 = 2;

/// The pause before a request a busy device refused is repeated.
const BUSY_PAUSE: Duration = Duration::from_millis(100);

struct Job {
    unit: u8,
    request: ModbusRequest,
    timeout: Duration,
    reply: oneshot::Sender<Result<ModbusReply, LinkError>>,
    /// Where the bytes of the exchange go, when the caller asked for them.
    trace: Option<oneshot::Sender<WireTrace>>,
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
            opened: serial::LastOpened::default(),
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
            trace: None,
        };
        let closed = || LinkError::Closed(self.endpoint.to_string());
        self.tx.send(job).await.map_err(|_| closed())?;
        rx.await.map_err(|_| closed())?
    }

    /// Sends one request as [`ModbusLink::call`] does, and returns with its outcome the bytes
    /// the exchange put on the wire and took off it (empty when it never reached the wire).
    pub async fn call_traced(
        &self,
        unit: u8,
        request: ModbusRequest,
        timeout: Duration,
    ) -> (Result<ModbusReply, LinkError>, WireTrace) {
        let (reply, rx) = oneshot::channel();
        let (trace, trace_rx) = oneshot::channel();
        let job = Job {
            unit,
            request,
            timeout,
            reply,
            trace: Some(trace),
        };
        let closed = || LinkError::Closed(self.endpoint.to_string());
        if self.tx.send(job).await.is_err() {
            return (Err(closed()), WireTrace::default());
        }
        let outcome = rx.await.unwrap_or_else(|_| Err(closed()));
        (outcome, trace_rx.await.unwrap_or_default())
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
    Rtu { port: SharedPort },
    Tcp { stream: TcpStream, transaction: u16 },
}

/// How a failed request leaves the link.
#[derive(Clone, Copy)]
enum Recovery {
    /// The reply was a complete frame (an exception): carry on.
    None,
    /// The line may still carry the rest of a wrong reply: drain until quiet (RTU), or
    /// reconnect (TCP).
    Resync,
    /// No reply in time: one may still come. Discard everything until the line has been
    /// quiet for this long (RTU), or reconnect (TCP).
    AwaitLate(Duration),
}

struct Actor {
    name: Arc<str>,
    endpoint: ModbusEndpoint,
    options: ModbusLinkOptions,
    backoff: Backoff,
    session: Option<Session>,
    /// What the serial port led to when it was last opened: a reopening must find it again.
    opened: serial::LastOpened,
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
            let mut wire = WireTrace::default();
            // A traced exchange (`device raw`) is sent once: the engineer sees what the wire
            // did, not what a repeat made of it.
            let result = if job.trace.is_some() {
                self.handle(job.unit, &job.request, job.timeout, Some(&mut wire))
                    .await
            } else {
                self.handle_repeating(&job).await
            };
            // The caller may have given up waiting; nothing to do then.
            let _ = job.reply.send(result);
            if let Some(to) = job.trace {
                let _ = to.send(wire);
            }
        }
    }

    /// Sends the job's request, and again after a failure worth repeating, up to the link's
    /// `repeats`, while its caller still waits. The line is already resynchronised by then.
    async fn handle_repeating(&mut self, job: &Job) -> Result<ModbusReply, LinkError> {
        let mut result = self.handle(job.unit, &job.request, job.timeout, None).await;
        let mut repeated = 0;
        while let Err(e) = &result
            && repeated < self.options.repeats
            && e.is_worth_repeating()
            && !job.reply.is_closed()
        {
            repeated += 1;
            self.stats.repeats.fetch_add(1, Ordering::Relaxed);
            tracing::debug!(
                link = %self.name, unit = job.unit, error = %e,
                "repeating the request ({repeated} of {})", self.options.repeats
            );
            if matches!(e, LinkError::Exception { .. }) {
                tokio::time::sleep(BUSY_PAUSE).await;
            }
            result = self.handle(job.unit, &job.request, job.timeout, None).await;
        }
        result
    }

    async fn handle(
        &mut self,
        unit: u8,
        request: &ModbusRequest,
        timeout: Duration,
        trace: Option<&mut WireTrace>,
    ) -> Result<ModbusReply, LinkError> {
        self.ensure_open(timeout).await?;
        self.inter_frame_gap().await;
        self.stats.requests.fetch_add(1, Ordering::Relaxed);
        let outcome = match self.session.as_mut().expect("opened above") {
            Session::Rtu { port } => {
                // Stale bytes (the tail of a late reply) must not become part of this reply.
                if let Err(e) = port.clear_input() {
                    return Err(self.lost(e));
                }
                modbus_wire::rtu(&mut Recording::new(port, trace), unit, request, timeout).await
            }
            Session::Tcp {
                stream,
                transaction,
            } => {
                *transaction = transaction.wrapping_add(1);
                let mut stream = Recording::new(stream, trace);
                modbus_wire::tcp(&mut stream, *transaction, unit, request, timeout).await
            }
        };
        self.last_frame_end = Some(Instant::now());
        let (err, recovery) = match outcome {
            Ok(reply) => return Ok(reply),
            Err(Failed::Io(e)) => return Err(self.lost(e)),
            Err(Failed::Timeout) => {
                self.stats.timeouts.fetch_add(1, Ordering::Relaxed);
                let quiet = self.options.late_reply_quiet.unwrap_or(timeout * 2);
                (LinkError::Timeout(timeout), Recovery::AwaitLate(quiet))
            }
            Err(Failed::Reply { error, resync }) => {
                let recovery = if resync {
                    Recovery::Resync
                } else {
                    Recovery::None
                };
                (error, recovery)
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
        let quiet = match recovery {
            Recovery::None => return,
            Recovery::Resync => self.options.drain_quiet,
            Recovery::AwaitLate(quiet) => quiet,
        };
        self.stats.resyncs.fetch_add(1, Ordering::Relaxed);
        // A TCP stream cut mid-frame cannot be resynchronised: it is dropped (closed) and
        // reconnected, so a late reply goes to the closed connection.
        if let Some(Session::Rtu { port }) = self.session.take()
            && self.drain(&port, quiet).await
        {
            self.session = Some(Session::Rtu { port });
        }
    }

    /// Discards what arrives until the line has been quiet for `quiet`; false when the port
    /// failed meanwhile.
    async fn drain(&mut self, port: &SharedPort, quiet: Duration) -> bool {
        match port
            .drain(Duration::ZERO, quiet, 2 * quiet + self.options.drain_max)
            .await
        {
            Ok(n) => {
                self.stats
                    .drained_bytes
                    .fetch_add(n as u64, Ordering::Relaxed);
                true
            }
            Err(e) => {
                self.lost(e);
                false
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
            ModbusEndpoint::Rtu { port, settings } => {
                serial::open(port, settings, &mut self.opened).map(|p| Session::Rtu {
                    port: SharedPort::new(p),
                })
            }
            ModbusEndpoint::Tcp { addr } => {
                match tokio::time::timeout(timeout, TcpStream::connect(addr)).await {
                    Err(_) => Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!("connect timed out after {} ms", timeout.as_millis()),
                    )),
                    Ok(Err(e)) => Err(e),
                    Ok(Ok(stream)) => {
                        // Requests are small and latency-bound.
                        let _ = stream.set_nodelay(true);
                        Ok(Session::Tcp {
                            stream,
                            transaction: 0,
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
                if let Session::Rtu { port } = &session {
                    // A reply on its way to a program that had the port before is not ours.
                    if !self.drain(port, self.options.drain_quiet).await {
                        return Err(LinkError::Lost {
                            endpoint: self.name.to_string(),
                            reason: self.last_error.clone().unwrap_or_default(),
                        });
                    }
                }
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

    const TIMEOUT: Duration = Duration::from_millis(100);

    /// A slave on the master side of a pseudo-terminal pair: answers every read, for the unit
    /// it names, with its count of registers all holding the request's sequence number; reply
    /// `n` (from 1) is held back `late[n - 1]` first. `stale` is written before anything is
    /// asked, as a reply left on the line for a program that had the port before.
    /// Returns the slave side's path and the slave end (kept open for the test's duration).
    fn scripted_slave(late: Vec<Duration>, stale: &[u8]) -> (PathBuf, tokio_serial::SerialStream) {
        let (mut master, slave) = tokio_serial::SerialStream::pair().expect("pty pair");
        let path = PathBuf::from(slave.name().expect("pty name"));
        let stale = stale.to_vec();
        tokio::spawn(async move {
            let _ = master.write_all(&stale).await;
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
                    let count = match req {
                        ModbusRequest::ReadInput { count, .. }
                        | ModbusRequest::ReadHolding { count, .. } => count,
                        _ => panic!("reads only"),
                    };
                    seq += 1;
                    if let Some(d) = late.get(usize::from(seq) - 1) {
                        tokio::time::sleep(*d).await;
                    }
                    let reply = Pdu::Registers {
                        function: req.function(),
                        values: vec![seq; usize::from(count)],
                    };
                    let _ = master.write_all(&rtu_encode(unit, &reply.encode())).await;
                }
            }
        });
        (path, slave)
    }

    fn link_to(path: PathBuf, options: ModbusLinkOptions) -> ModbusLink {
        ModbusLink::spawn(
            ModbusEndpoint::Rtu {
                port: path,
                settings: SerialSettings::modbus_rtu(),
            },
            options,
        )
    }

    /// Options of a link that gives every failure to its caller, for tests of the guard.
    fn once() -> ModbusLinkOptions {
        ModbusLinkOptions {
            repeats: 0,
            ..ModbusLinkOptions::default()
        }
    }

    fn read2() -> ModbusRequest {
        ModbusRequest::ReadInput {
            address: 0,
            count: 2,
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_reply_2_5_timeouts_late_is_drained_by_the_default_window() {
        let (path, _slave) = scripted_slave(vec![TIMEOUT * 5 / 2], &[]);
        let link = link_to(path, once());
        assert_eq!(
            link.read(11, read2(), TIMEOUT).await,
            Err(LinkError::Timeout(TIMEOUT))
        );
        // Same unit, same registers: only the sequence number tells the replies apart.
        assert_eq!(link.read(11, read2(), TIMEOUT).await, Ok(vec![2, 2]));
        assert_eq!(link.read(11, read2(), TIMEOUT).await, Ok(vec![3, 3]));
        let st = link.stats();
        assert_eq!(LinkStats::get(&st.timeouts), 1);
        assert_eq!(LinkStats::get(&st.resyncs), 1);
        assert!(
            LinkStats::get(&st.drained_bytes) >= 9,
            "the late reply was drained"
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_configured_window_covers_a_reply_5_timeouts_late() {
        let (path, _slave) = scripted_slave(vec![TIMEOUT * 5], &[]);
        let options = ModbusLinkOptions {
            late_reply_quiet: Some(TIMEOUT * 5),
            ..once()
        };
        let link = link_to(path, options);
        assert!(link.read(11, read2(), TIMEOUT).await.is_err());
        assert_eq!(link.read(11, read2(), TIMEOUT).await, Ok(vec![2, 2]));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_reply_later_than_the_window_is_refused_by_its_unit_and_length() {
        let (path, _slave) = scripted_slave(vec![TIMEOUT * 5], &[]);
        let link = link_to(path, once());
        assert!(link.read(11, read2(), TIMEOUT).await.is_err());
        // The late reply of unit 11 arrives while a slower unit 12 is asked (the window is
        // twice the fast unit's timeout).
        let slow = TIMEOUT * 5;
        assert_eq!(
            link.read(12, read2(), slow).await,
            Err(LinkError::WrongUnit {
                expected: 12,
                got: 11
            })
        );
        assert_eq!(link.read(12, read2(), TIMEOUT).await, Ok(vec![3, 3]));

        let (path, _slave) = scripted_slave(vec![TIMEOUT * 5], &[]);
        let link = link_to(path, once());
        assert!(link.read(11, read2(), TIMEOUT).await.is_err());
        let read1 = ModbusRequest::ReadInput {
            address: 0x100,
            count: 1,
        };
        assert!(matches!(
            link.read(11, read1.clone(), slow).await,
            Err(LinkError::Mismatch { .. })
        ));
        assert_eq!(link.read(11, read1, TIMEOUT).await, Ok(vec![3]));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_traced_call_returns_the_bytes_on_the_wire() {
        let (path, _slave) = scripted_slave(vec![Duration::ZERO, TIMEOUT * 3], &[]);
        let link = link_to(path, ModbusLinkOptions::default());
        let (reply, wire) = link.call_traced(11, read2(), TIMEOUT).await;
        assert_eq!(reply, Ok(ModbusReply::Words(vec![1, 1])));
        assert_eq!(wire.sent, rtu_encode(11, &read2().encode()));
        let answer = Pdu::Registers {
            function: 0x04,
            values: vec![1, 1],
        };
        assert_eq!(wire.received, rtu_encode(11, &answer.encode()));
        // No reply in time: the request is shown, and nothing received.
        let (reply, wire) = link.call_traced(11, read2(), TIMEOUT).await;
        assert_eq!(reply, Err(LinkError::Timeout(TIMEOUT)));
        assert_eq!(wire.sent, rtu_encode(11, &read2().encode()));
        assert!(wire.received.is_empty(), "{wire:?}");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stale_reply_left_by_an_earlier_program_is_discarded() {
        let stale = rtu_encode(
            11,
            &Pdu::Registers {
                function: 0x04,
                values: vec![0xDEAD, 0xBEEF],
            }
            .encode(),
        );
        let (path, _slave) = scripted_slave(Vec::new(), &stale);
        // The stale bytes reach the slave end before the link opens the port.
        tokio::time::sleep(Duration::from_millis(50)).await;
        let link = link_to(path, once());
        assert_eq!(link.read(11, read2(), TIMEOUT).await, Ok(vec![1, 1]));
        assert!(LinkStats::get(&link.stats().drained_bytes) >= 9);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_lost_reply_is_repeated_and_the_caller_gets_the_answer() {
        let (path, _slave) = scripted_slave(vec![TIMEOUT * 5 / 2], &[]);
        let link = link_to(path, ModbusLinkOptions::default());
        // The first reply comes after the timeout and is drained; the repeat is answered.
        assert_eq!(link.read(11, read2(), TIMEOUT).await, Ok(vec![2, 2]));
        let st = link.stats();
        assert_eq!(LinkStats::get(&st.repeats), 1);
        assert_eq!(LinkStats::get(&st.requests), 2);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_device_silent_beyond_its_repeats_is_reported() {
        let late = vec![TIMEOUT * 3; 3];
        let (path, _slave) = scripted_slave(late, &[]);
        let options = ModbusLinkOptions {
            late_reply_quiet: Some(TIMEOUT * 4),
            repeats: 2,
            ..ModbusLinkOptions::default()
        };
        let link = link_to(path, options);
        assert_eq!(
            link.read(11, read2(), TIMEOUT).await,
            Err(LinkError::Timeout(TIMEOUT))
        );
        assert_eq!(LinkStats::get(&link.stats().requests), 3);
        assert_eq!(link.read(11, read2(), TIMEOUT).await, Ok(vec![4, 4]));
    }

    #[test]
    fn a_refused_request_is_not_repeated_and_a_busy_one_is() {
        let refused = LinkError::Exception {
            code: diflux_protocol::ExceptionCode::IllegalDataAddress,
            request: "read".into(),
        };
        let busy = LinkError::Exception {
            code: diflux_protocol::ExceptionCode::ServerDeviceBusy,
            request: "read".into(),
        };
        assert!(!refused.is_worth_repeating());
        assert!(busy.is_worth_repeating());
        assert!(
            LinkError::BadCrc {
                got: 1,
                computed: 2
            }
            .is_worth_repeating()
        );
        assert!(!LinkError::Closed("bus".into()).is_worth_repeating());
    }
}
