//! Text lines over a TCP connection (a raw socket, as SCPI instruments serve on port 5025):
//! one query at a time, each bounded by its timeout, the connection opened on first use and
//! reopened with backoff after it is lost.
//!
//! A query that times out closes the connection, so that its late reply lands on a socket
//! nobody reads and can never be taken for the answer to the next query; bytes that arrive
//! unasked between queries are discarded before the next request is written.

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;
use tokio::sync::Mutex;
use tokio::time::Instant;

use super::line::LineStats;
use super::{Backoff, BackoffConfig};
use crate::error::LinkError;

/// Handle to one TCP line device; cheap to clone, queries are serialised.
#[derive(Clone)]
pub struct TcpLine {
    endpoint: Arc<str>,
    addr: SocketAddr,
    max_line: usize,
    state: Arc<Mutex<State>>,
    stats: Arc<LineStats>,
}

struct State {
    stream: Option<BufReader<TcpStream>>,
    backoff: Backoff,
    last_error: Option<String>,
}

impl fmt::Debug for TcpLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TcpLine")
            .field("endpoint", &self.endpoint)
            .finish_non_exhaustive()
    }
}

impl TcpLine {
    /// Creates the handle; nothing is connected until the first query.
    pub fn new(addr: SocketAddr, backoff: BackoffConfig, max_line: usize) -> Self {
        Self {
            endpoint: addr.to_string().into(),
            addr,
            max_line,
            state: Arc::new(Mutex::new(State {
                stream: None,
                backoff: Backoff::new(backoff),
                last_error: None,
            })),
            stats: Arc::new(LineStats::default()),
        }
    }

    /// The line's counters (`opens` counts connections, `unsolicited` stays 0: bytes that
    /// arrive unasked are discarded).
    pub fn stats(&self) -> &LineStats {
        &self.stats
    }

    /// Returns the address, for messages.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// Writes `command` (terminator included) and returns the next line received, up to and
    /// including its LF, all within `timeout`.
    pub async fn query_line(
        &self,
        command: &[u8],
        timeout: Duration,
    ) -> Result<Vec<u8>, LinkError> {
        let mut state = self.state.lock().await;
        self.stats.queries.fetch_add(1, Ordering::Relaxed);
        let deadline = Instant::now() + timeout;
        let result = tokio::time::timeout_at(deadline, self.exchange(&mut state, command)).await;
        match result {
            Ok(Ok(line)) => {
                state.backoff.succeeded();
                Ok(line)
            }
            Ok(Err(e)) => {
                match e {
                    LinkError::Unavailable { .. } => {}
                    // The rest of an overlong line must not answer the next query.
                    LinkError::Malformed(_) => state.stream = None,
                    _ => self.lose(&mut state, &e.to_string()),
                }
                Err(e)
            }
            Err(_) => {
                // The reply may still come; it must find the connection closed.
                state.stream = None;
                self.stats.timeouts.fetch_add(1, Ordering::Relaxed);
                Err(LinkError::Timeout(timeout))
            }
        }
    }

    /// Writes `command` (terminator included) without waiting for an answer.
    pub async fn send(&self, command: &[u8], timeout: Duration) -> Result<(), LinkError> {
        let mut state = self.state.lock().await;
        let write = async {
            let stream = self.connected(&mut state).await?;
            write_all(stream, command, &self.endpoint).await
        };
        match tokio::time::timeout(timeout, write).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => {
                if !matches!(e, LinkError::Unavailable { .. }) {
                    self.lose(&mut state, &e.to_string());
                }
                Err(e)
            }
            Err(_) => {
                state.stream = None;
                Err(LinkError::Timeout(timeout))
            }
        }
    }

    async fn exchange(&self, state: &mut State, command: &[u8]) -> Result<Vec<u8>, LinkError> {
        let max_line = self.max_line;
        let endpoint = self.endpoint.clone();
        let stream = self.connected(state).await?;
        discard_unasked(stream);
        write_all(stream, command, &endpoint).await?;
        let mut line = Vec::new();
        loop {
            let available = stream.fill_buf().await.map_err(|e| lost(&endpoint, &e))?;
            if available.is_empty() {
                return Err(lost(&endpoint, &io::ErrorKind::UnexpectedEof.into()));
            }
            let (take, done) = match available.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (available.len(), false),
            };
            line.extend_from_slice(&available[..take]);
            stream.consume(take);
            if line.len() > max_line {
                return Err(LinkError::Malformed(format!(
                    "more than {max_line} bytes without a line terminator"
                )));
            }
            if done {
                return Ok(line);
            }
        }
    }

    async fn connected<'a>(
        &self,
        state: &'a mut State,
    ) -> Result<&'a mut BufReader<TcpStream>, LinkError> {
        if state.stream.is_none() {
            if let Some(left) = state.backoff.wait_left(Instant::now()) {
                return Err(LinkError::Unavailable {
                    endpoint: self.endpoint.to_string(),
                    reason: format!(
                        "{}; next attempt in {} ms",
                        state.last_error.as_deref().unwrap_or("not connected"),
                        left.as_millis()
                    ),
                });
            }
            match TcpStream::connect(self.addr).await {
                Ok(s) => {
                    self.stats.opens.fetch_add(1, Ordering::Relaxed);
                    let _ = s.set_nodelay(true);
                    state.stream = Some(BufReader::new(s));
                    state.last_error = None;
                }
                Err(e) => {
                    state.backoff.failed(Instant::now());
                    state.last_error = Some(e.to_string());
                    return Err(LinkError::Unavailable {
                        endpoint: self.endpoint.to_string(),
                        reason: e.to_string(),
                    });
                }
            }
        }
        Ok(state.stream.as_mut().expect("connected above"))
    }

    fn lose(&self, state: &mut State, reason: &str) {
        if state.stream.take().is_some() {
            tracing::warn!(line = %self.endpoint, error = %reason, "TCP line lost; reconnecting with backoff");
        }
        state.backoff.failed(Instant::now());
        state.last_error = Some(reason.to_string());
    }
}

/// Drops whatever the device sent since the last reply (buffered or waiting in the socket).
fn discard_unasked(stream: &mut BufReader<TcpStream>) {
    let buffered = stream.buffer().len();
    stream.consume(buffered);
    let mut chunk = [0u8; 256];
    while let Ok(n) = stream.get_ref().try_read(&mut chunk) {
        if n == 0 {
            break;
        }
    }
}

async fn write_all(
    stream: &mut BufReader<TcpStream>,
    bytes: &[u8],
    endpoint: &str,
) -> Result<(), LinkError> {
    let s = stream.get_mut();
    s.write_all(bytes).await.map_err(|e| lost(endpoint, &e))?;
    s.flush().await.map_err(|e| lost(endpoint, &e))
}

fn lost(endpoint: &str, e: &io::Error) -> LinkError {
    LinkError::Lost {
        endpoint: endpoint.to_string(),
        reason: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;
    use tokio::net::TcpListener;

    /// A device answering each line of each connection with `n\n`, n counting over all
    /// connections, the first answer `late` late.
    async fn device(late: Duration) -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        tokio::spawn(async move {
            let seq = Arc::new(std::sync::atomic::AtomicU32::new(0));
            loop {
                let Ok((mut s, _)) = listener.accept().await else {
                    return;
                };
                let seq = seq.clone();
                tokio::spawn(async move {
                    let mut chunk = [0u8; 64];
                    while let Ok(n) = s.read(&mut chunk).await {
                        if n == 0 {
                            return;
                        }
                        for _ in chunk[..n].iter().filter(|&&b| b == b'\n') {
                            let k = seq.fetch_add(1, Ordering::SeqCst) + 1;
                            if k == 1 {
                                tokio::time::sleep(late).await;
                            }
                            let _ = s.write_all(format!("{k}\n").as_bytes()).await;
                        }
                    }
                });
            }
        });
        addr
    }

    #[tokio::test]
    async fn a_late_reply_never_answers_the_next_query() {
        let addr = device(Duration::from_millis(150)).await;
        let line = TcpLine::new(addr, BackoffConfig::default(), 512);
        let timeout = Duration::from_millis(50);
        assert_eq!(
            line.query_line(b"Q\n", timeout).await,
            Err(LinkError::Timeout(timeout))
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
        let long = Duration::from_millis(500);
        assert_eq!(line.query_line(b"Q\n", long).await.unwrap(), b"2\n");
        assert_eq!(line.query_line(b"Q\n", long).await.unwrap(), b"3\n");
    }

    #[tokio::test]
    async fn an_absent_device_is_unavailable_then_backed_off() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        drop(listener);
        let line = TcpLine::new(addr, BackoffConfig::default(), 512);
        let t = Duration::from_millis(200);
        let first = line.query_line(b"Q\n", t).await.unwrap_err();
        assert!(matches!(first, LinkError::Unavailable { .. }), "{first}");
        let second = line.query_line(b"Q\n", t).await.unwrap_err();
        assert!(second.to_string().contains("next attempt"), "{second}");
    }
}
