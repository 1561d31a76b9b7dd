//! Transports: Modbus RTU buses and Modbus TCP connections ([`modbus`], their frames on the
//! wire in `modbus_wire`), ASCII serial lines ([`line`](mod@line)) and text lines over TCP
//! ([`tcp_line`]), each serialising requests, bounding every call with a timeout and
//! reopening lost ports with backoff.

pub mod line;
pub mod modbus;
mod modbus_wire;
mod serial;
pub mod tcp_line;
pub mod wire_trace;

use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::time::Instant;

pub use diflux_protocol::serial::SerialSettings;

/// The link of a line device: a serial line of its own, or a TCP connection.
#[derive(Debug, Clone)]
pub enum LineLink {
    /// A serial line.
    Serial(line::AsciiLine),
    /// A raw TCP socket.
    Tcp(tcp_line::TcpLine),
}

impl LineLink {
    /// Sends `command` (terminator included) and returns the line answering it.
    pub async fn query_line(
        &self,
        command: &[u8],
        timeout: Duration,
    ) -> Result<Vec<u8>, crate::error::LinkError> {
        match self {
            Self::Serial(l) => l.query_line(command.to_vec(), timeout).await,
            Self::Tcp(l) => l.query_line(command, timeout).await,
        }
    }

    /// Writes `command` without waiting for an answer.
    pub async fn send(
        &self,
        command: &[u8],
        timeout: Duration,
    ) -> Result<(), crate::error::LinkError> {
        match self {
            Self::Serial(l) => l.send(command.to_vec(), timeout).await,
            Self::Tcp(l) => l.send(command, timeout).await,
        }
    }

    /// Returns the link's counters.
    pub fn stats(&self) -> &line::LineStats {
        match self {
            Self::Serial(l) => l.stats(),
            Self::Tcp(l) => l.stats(),
        }
    }

    /// Returns the port path or address, for messages.
    pub fn endpoint(&self) -> &str {
        match self {
            Self::Serial(l) => l.endpoint(),
            Self::Tcp(l) => l.endpoint(),
        }
    }
}

/// Reopen policy for a lost port or connection: exponential backoff between attempts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackoffConfig {
    /// Delay after the first failed attempt, milliseconds.
    pub initial_ms: u64,
    /// Upper bound of the delay, milliseconds.
    pub max_ms: u64,
}

impl Default for BackoffConfig {
    fn default() -> Self {
        Self {
            initial_ms: 100,
            max_ms: 5_000,
        }
    }
}

/// Backoff state: when the next open attempt is allowed.
#[derive(Debug)]
pub(crate) struct Backoff {
    config: BackoffConfig,
    delay: Duration,
    next_attempt: Option<Instant>,
}

impl Backoff {
    pub(crate) fn new(config: BackoffConfig) -> Self {
        Self {
            config,
            delay: Duration::from_millis(config.initial_ms),
            next_attempt: None,
        }
    }

    /// Time left before another attempt is allowed, if any.
    pub(crate) fn wait_left(&self, now: Instant) -> Option<Duration> {
        self.next_attempt
            .and_then(|t| t.checked_duration_since(now))
            .filter(|d| !d.is_zero())
    }

    /// Instant of the next allowed attempt (now if none is pending).
    pub(crate) fn next_attempt(&self, now: Instant) -> Instant {
        self.next_attempt.unwrap_or(now).max(now)
    }

    /// Records a failed attempt: the next one waits the current delay, which then doubles.
    pub(crate) fn failed(&mut self, now: Instant) {
        self.next_attempt = Some(now + self.delay);
        let max = Duration::from_millis(self.config.max_ms.max(self.config.initial_ms));
        self.delay = (self.delay * 2).min(max);
    }

    /// Records a success: the next failure starts again from the initial delay.
    pub(crate) fn succeeded(&mut self) {
        self.delay = Duration::from_millis(self.config.initial_ms);
        self.next_attempt = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_max_and_resets() {
        let mut b = Backoff::new(BackoffConfig {
            initial_ms: 100,
            max_ms: 350,
        });
        let t0 = Instant::now();
        assert_eq!(b.wait_left(t0), None);
        b.failed(t0);
        assert_eq!(b.wait_left(t0), Some(Duration::from_millis(100)));
        b.failed(t0);
        assert_eq!(b.wait_left(t0), Some(Duration::from_millis(200)));
        b.failed(t0);
        assert_eq!(b.wait_left(t0), Some(Duration::from_millis(350)));
        b.failed(t0);
        assert_eq!(b.wait_left(t0), Some(Duration::from_millis(350)));
        assert_eq!(b.wait_left(t0 + Duration::from_millis(400)), None);
        b.succeeded();
        assert_eq!(b.wait_left(t0), None);
        b.failed(t0);
        assert_eq!(b.wait_left(t0), Some(Duration::from_millis(100)));
    }
}
