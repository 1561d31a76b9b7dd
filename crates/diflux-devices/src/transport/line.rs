//! ASCII serial lines: one task per port, serving query/response devices (one query at a
//! time, each with a timeout) and streaming devices (unsolicited lines are broadcast).
//!
//! A line is everything up to and including LF, handed over raw (terminator included) so
//! that the profile's parser judges framing, checksum and content. Before a query is sent, bytes already
//! received are discarded, so the tail of a late reply is not taken for the new answer.
//! After a query times out, the line is held for the same time again and whatever arrives
//! in that window is discarded, so a late reply cannot answer the next query.
//! The port is kept open; when it is lost it is reopened with exponential backoff.

use std::fmt;
use std::io;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{broadcast, mpsc, oneshot};
use tokio::time::Instant;
use tokio_serial::{ClearBuffer, SerialPort};

use super::serial;
use super::{Backoff, BackoffConfig, SerialSettings};
use crate::error::LinkError;

/// Tuning of an ASCII line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineOptions {
    /// Reopen policy.
    pub backoff: BackoffConfig,
    /// Longest accepted line in bytes; longer input without a terminator is garbage.
    pub max_line: usize,
}

impl Default for LineOptions {
    fn default() -> Self {
        Self {
            backoff: BackoffConfig::default(),
            max_line: 512,
        }
    }
}

/// A line received without a pending query (a streaming device, or a late reply).
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedLine {
    /// The bytes of the line, terminator included.
    pub bytes: Vec<u8>,
    /// When the terminator arrived.
    pub at: Instant,
}

/// Counters of a line, for diagnostics and tests.
#[derive(Debug, Default)]
pub struct LineStats {
    /// Queries sent.
    pub queries: AtomicU64,
    /// Queries that timed out.
    pub timeouts: AtomicU64,
    /// Times the port was opened (the first open included).
    pub opens: AtomicU64,
    /// Lines received without a pending query.
    pub unsolicited: AtomicU64,
    /// Queries sent again by their driver after a lost, late or garbled reply.
    pub repeats: AtomicU64,
}

enum Job {
    Query {
        command: Vec<u8>,
        lines: usize,
        timeout: Duration,
        reply: oneshot::Sender<Result<Vec<Vec<u8>>, LinkError>>,
    },
    Send {
        bytes: Vec<u8>,
        timeout: Duration,
        reply: oneshot::Sender<Result<(), LinkError>>,
    },
}

/// Handle to the task owning one ASCII serial port; cheap to clone.
#[derive(Clone)]
pub struct AsciiLine {
    endpoint: Arc<str>,
    tx: mpsc::Sender<Job>,
    closed_because: Arc<std::sync::Mutex<Option<String>>>,
    stream: broadcast::Sender<Result<ReceivedLine, LinkError>>,
    stats: Arc<LineStats>,
}

impl fmt::Debug for AsciiLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("AsciiLine")
            .field("endpoint", &self.endpoint)
            .finish_non_exhaustive()
    }
}

impl AsciiLine {
    /// Opens `port` (a failure is kept and retried by the task) and starts the task owning
    /// it on the current tokio runtime; the task stops when the last handle is dropped.
    pub fn spawn(port: PathBuf, settings: SerialSettings, options: LineOptions) -> Self {
        let (tx, rx) = mpsc::channel(16);
        let (stream, _) = broadcast::channel(256);
        let stats = Arc::new(LineStats::default());
        let endpoint: Arc<str> = port.display().to_string().into();
        let closed_because = Arc::new(std::sync::Mutex::new(None));
        let mut actor = Actor {
            closed_because: closed_because.clone(),
            name: endpoint.clone(),
            path: port,
            opened: serial::LastOpened::default(),
            settings,
            options,
            backoff: Backoff::new(options.backoff),
            port: None,
            last_error: None,
            buf: Vec::new(),
            pending: None,
            hold_until: None,
            stream: stream.clone(),
            stats: stats.clone(),
        };
        // Opened here, not in the task, so that the first call already knows the outcome.
        actor.open();
        tokio::spawn(actor.run(rx));
        Self {
            endpoint,
            tx,
            closed_because,
            stream,
            stats,
        }
    }

    /// Why the port is not open right now (`None` while it is open).
    pub fn unavailable(&self) -> Option<LinkError> {
        let reason = self
            .closed_because
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()?;
        Some(LinkError::Unavailable {
            endpoint: self.endpoint.to_string(),
            reason,
        })
    }

    /// The port path, for messages.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The line's counters.
    pub fn stats(&self) -> &LineStats {
        &self.stats
    }

    /// Sends `command` (terminator included) and returns the next `lines` lines received.
    /// `timeout` bounds the write and the wait for all lines.
    pub async fn query(
        &self,
        command: impl Into<Vec<u8>>,
        lines: usize,
        timeout: Duration,
    ) -> Result<Vec<Vec<u8>>, LinkError> {
        let (reply, rx) = oneshot::channel();
        self.submit(Job::Query {
            command: command.into(),
            lines: lines.max(1),
            timeout,
            reply,
        })
        .await?;
        rx.await.map_err(|_| self.closed())?
    }

    /// Sends `command` and returns the single line answering it.
    pub async fn query_line(
        &self,
        command: impl Into<Vec<u8>>,
        timeout: Duration,
    ) -> Result<Vec<u8>, LinkError> {
        let mut lines = self.query(command, 1, timeout).await?;
        Ok(lines.pop().expect("query returns the requested lines"))
    }

    /// Writes bytes without waiting for an answer.
    pub async fn send(
        &self,
        bytes: impl Into<Vec<u8>>,
        timeout: Duration,
    ) -> Result<(), LinkError> {
        let (reply, rx) = oneshot::channel();
        self.submit(Job::Send {
            bytes: bytes.into(),
            timeout,
            reply,
        })
        .await?;
        rx.await.map_err(|_| self.closed())?
    }

    /// Receiver of lines that arrive while no query is pending, and of line failures.
    pub fn subscribe(&self) -> broadcast::Receiver<Result<ReceivedLine, LinkError>> {
        self.stream.subscribe()
    }

    async fn submit(&self, job: Job) -> Result<(), LinkError> {
        self.tx.send(job).await.map_err(|_| self.closed())
    }

    fn closed(&self) -> LinkError {
        LinkError::Closed(self.endpoint.to_string())
    }
}

struct Pending {
    lines: usize,
    got: Vec<Vec<u8>>,
    deadline: Instant,
    timeout: Duration,
    reply: oneshot::Sender<Result<Vec<Vec<u8>>, LinkError>>,
}

struct Actor {
    name: Arc<str>,
    closed_because: Arc<std::sync::Mutex<Option<String>>>,
    path: PathBuf,
    /// What the path led to when it was last opened: a reopening must find it again.
    opened: serial::LastOpened,
    settings: SerialSettings,
    options: LineOptions,
    backoff: Backoff,
    port: Option<tokio_serial::SerialStream>,
    last_error: Option<String>,
    buf: Vec<u8>,
    pending: Option<Pending>,
    hold_until: Option<Instant>,
    stream: broadcast::Sender<Result<ReceivedLine, LinkError>>,
    stats: Arc<LineStats>,
}

impl Actor {
    async fn run(mut self, mut rx: mpsc::Receiver<Job>) {
        let mut chunk = [0u8; 256];
        loop {
            if self.port.is_none() && self.backoff.wait_left(Instant::now()).is_none() {
                self.open();
            }
            let reopen_at = self.backoff.next_attempt(Instant::now());
            let deadline = self.pending.as_ref().map(|p| p.deadline);
            let hold = self.hold_until.filter(|t| *t > Instant::now());
            if hold.is_none() {
                self.hold_until = None;
            }
            tokio::select! {
                job = rx.recv(), if self.pending.is_none() && hold.is_none() => match job {
                    None => break,
                    Some(job) => self.start(job).await,
                },
                read = async {
                    match self.port.as_mut() {
                        Some(p) => p.read(&mut chunk).await,
                        None => std::future::pending().await,
                    }
                }, if self.port.is_some() => match read {
                    Ok(0) => {
                        self.lose(io::ErrorKind::UnexpectedEof.into());
                    }
                    Ok(n) => self.received(&chunk[..n]),
                    Err(e) => {
                        self.lose(e);
                    }
                },
                _ = tokio::time::sleep_until(deadline.unwrap_or_else(Instant::now)),
                    if deadline.is_some() => self.timed_out(),
                _ = tokio::time::sleep_until(reopen_at), if self.port.is_none() => {}
                _ = tokio::time::sleep_until(hold.unwrap_or_else(Instant::now)), if hold.is_some() => {}
            }
        }
    }

    fn open(&mut self) {
        match serial::open(&self.path, &self.settings, &mut self.opened) {
            Ok(port) => {
                if self.stats.opens.fetch_add(1, Ordering::Relaxed) > 0 {
                    tracing::info!(line = %self.name, "serial line reopened");
                    crate::health::record_reconnect(&self.name);
                }
                self.port = Some(port);
                self.buf.clear();
                self.set_closed(None);
            }
            Err(e) => {
                self.backoff.failed(Instant::now());
                self.last_error = Some(e.to_string());
                self.set_closed(Some(e.to_string()));
            }
        }
    }

    fn set_closed(&self, reason: Option<String>) {
        *self
            .closed_because
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = reason;
    }

    fn unavailable(&self) -> LinkError {
        let left = self
            .backoff
            .wait_left(Instant::now())
            .map(|d| format!("; next attempt in {} ms", d.as_millis()))
            .unwrap_or_default();
        LinkError::Unavailable {
            endpoint: self.name.to_string(),
            reason: format!("{}{left}", self.last_error.as_deref().unwrap_or("not open")),
        }
    }

    async fn start(&mut self, job: Job) {
        // A caller that gave up before its turn came must not have its command sent.
        let gone = match &job {
            Job::Query { reply, .. } => reply.is_closed(),
            Job::Send { reply, .. } => reply.is_closed(),
        };
        if gone {
            return;
        }
        match job {
            Job::Query {
                command,
                lines,
                timeout,
                reply,
            } => {
                self.stats.queries.fetch_add(1, Ordering::Relaxed);
                match self.write(&command, timeout, true).await {
                    Ok(()) => {
                        self.pending = Some(Pending {
                            lines,
                            got: Vec::with_capacity(lines),
                            deadline: Instant::now() + timeout,
                            timeout,
                            reply,
                        });
                    }
                    Err(e) => {
                        let _ = reply.send(Err(e));
                    }
                }
            }
            Job::Send {
                bytes,
                timeout,
                reply,
            } => {
                let r = self.write(&bytes, timeout, false).await;
                let _ = reply.send(r);
            }
        }
    }

    async fn write(
        &mut self,
        bytes: &[u8],
        timeout: Duration,
        fresh: bool,
    ) -> Result<(), LinkError> {
        let Some(port) = self.port.as_mut() else {
            return Err(self.unavailable());
        };
        if fresh {
            // Whatever arrived before the query cannot be its answer.
            self.buf.clear();
            if let Err(e) = port.clear(ClearBuffer::Input) {
                let err = io::Error::from(e);
                return Err(self.lose(err));
            }
        }
        let write = async {
            port.write_all(bytes).await?;
            port.flush().await
        };
        match tokio::time::timeout(timeout, write).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(self.lose(e)),
            Err(_) => {
                self.stats.timeouts.fetch_add(1, Ordering::Relaxed);
                Err(LinkError::Timeout(timeout))
            }
        }
    }

    fn received(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if self.buf.len() >= self.options.max_line {
                self.buf.clear();
                self.fail(LinkError::Malformed(format!(
                    "more than {} bytes without a line terminator",
                    self.options.max_line
                )));
            }
            self.buf.push(b);
            if b == b'\n' {
                let line = std::mem::take(&mut self.buf);
                self.line(line);
            }
        }
    }

    fn line(&mut self, bytes: Vec<u8>) {
        self.backoff.succeeded();
        if let Some(p) = self.pending.as_mut() {
            p.got.push(bytes);
            if p.got.len() >= p.lines {
                let p = self.pending.take().expect("checked above");
                let _ = p.reply.send(Ok(p.got));
            }
        } else {
            self.stats.unsolicited.fetch_add(1, Ordering::Relaxed);
            let _ = self.stream.send(Ok(ReceivedLine {
                bytes,
                at: Instant::now(),
            }));
        }
    }

    /// Reports a failure to the pending query, or to stream subscribers.
    fn fail(&mut self, err: LinkError) {
        if let Some(p) = self.pending.take() {
            let _ = p.reply.send(Err(err));
        } else {
            let _ = self.stream.send(Err(err));
        }
    }

    fn timed_out(&mut self) {
        if let Some(p) = self.pending.take() {
            self.stats.timeouts.fetch_add(1, Ordering::Relaxed);
            self.buf.clear();
            self.hold_until = Some(Instant::now() + p.timeout);
            let err = if p.got.is_empty() {
                LinkError::Timeout(p.timeout)
            } else {
                LinkError::Malformed(format!(
                    "{} of {} reply lines within {} ms",
                    p.got.len(),
                    p.lines,
                    p.timeout.as_millis()
                ))
            };
            let _ = p.reply.send(Err(err));
        }
    }

    /// Closes the port after an I/O error; it is reopened after the backoff.
    fn lose(&mut self, e: io::Error) -> LinkError {
        self.port = None;
        self.buf.clear();
        self.backoff.failed(Instant::now());
        self.last_error = Some(e.to_string());
        self.set_closed(Some(e.to_string()));
        tracing::warn!(line = %self.name, error = %e, "serial line lost; reopening with backoff");
        let err = LinkError::Lost {
            endpoint: self.name.to_string(),
            reason: e.to_string(),
        };
        self.fail(err.clone());
        err
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio_serial::SerialPort;

    /// A device on the master side of a pseudo-terminal pair answering each line with
    /// `n\r\n`, n its sequence number, the first answer `late` late.
    fn scripted_device(late: Duration) -> (PathBuf, tokio_serial::SerialStream) {
        let (mut master, slave) = tokio_serial::SerialStream::pair().expect("pty pair");
        let path = PathBuf::from(slave.name().expect("pty name"));
        tokio::spawn(async move {
            let mut chunk = [0u8; 64];
            let mut seq = 0u32;
            loop {
                let Ok(n) = master.read(&mut chunk).await else {
                    return;
                };
                for _ in chunk[..n].iter().filter(|&&b| b == b'\n') {
                    seq += 1;
                    if seq == 1 {
                        tokio::time::sleep(late).await;
                    }
                    let _ = master.write_all(format!("{seq}\r\n").as_bytes()).await;
                }
            }
        });
        (path, slave)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_late_line_within_the_window_never_answers_the_next_query() {
        let timeout = Duration::from_millis(100);
        let (path, _slave) = scripted_device(Duration::from_millis(160));
        let line = AsciiLine::spawn(path, SerialSettings::ascii(), LineOptions::default());
        let mut late = line.subscribe();
        assert_eq!(
            line.query_line("Q\r\n", timeout).await,
            Err(LinkError::Timeout(timeout))
        );
        assert_eq!(line.query_line("Q\r\n", timeout).await.unwrap(), b"2\r\n");
        assert_eq!(line.query_line("Q\r\n", timeout).await.unwrap(), b"3\r\n");
        // The late answer arrived while no query was pending.
        assert_eq!(late.recv().await.unwrap().unwrap().bytes, b"1\r\n");
        assert_eq!(line.stats().timeouts.load(Ordering::Relaxed), 1);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn overlong_garbage_is_reported_to_the_pending_query() {
        let (mut master, slave) = tokio_serial::SerialStream::pair().expect("pty pair");
        let path = PathBuf::from(slave.name().expect("pty name"));
        let line = AsciiLine::spawn(path, SerialSettings::ascii(), LineOptions::default());
        tokio::spawn(async move {
            let mut chunk = [0u8; 64];
            if master.read(&mut chunk).await.is_ok() {
                let _ = master.write_all(&[b'x'; 600]).await;
            }
            std::future::pending::<()>().await;
        });
        let err = line
            .query_line("Q\r\n", Duration::from_millis(500))
            .await
            .unwrap_err();
        assert!(
            matches!(err, LinkError::Malformed(ref m) if m.contains("512")),
            "{err}"
        );
    }
}
