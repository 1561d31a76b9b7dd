//! Scalar magnetometer streaming one line per sample, in the line description of its
//! profile (`ScalarProfile::line`, by default GSM-90-style lines).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use diflux_protocol::scalar::{ScalarStream, default_line};
use tokio::sync::broadcast;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use super::protocol_kind;
use crate::error::{DeviceError, DeviceErrorKind, DeviceResult, LinkError};
use crate::health;
use crate::traits::{Device, DeviceKind, Identity, Location, ScalarMagnetometer, ScalarReading};
use crate::transport::line::AsciiLine;

/// A streaming scalar magnetometer; a task decodes every line as it arrives.
#[derive(Debug)]
pub struct StreamScalar {
    name: String,
    line: AsciiLine,
    interval: Duration,
    timeout: Duration,
    /// Whether the stream is the built-in GSM-90-style one.
    built_in: bool,
    latest: Arc<Mutex<Option<ScalarReading>>>,
    readings: broadcast::Sender<Result<ScalarReading, DeviceError>>,
    task: JoinHandle<()>,
}

impl Drop for StreamScalar {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Decodes one stream line.
pub(crate) fn decode(
    line: &[u8],
    stream: &ScalarStream,
    at: Instant,
) -> Result<ScalarReading, DeviceErrorKind> {
    let s = stream.decode(line).map_err(protocol_kind)?;
    let s = s
        .checked(stream.profile())
        .map_err(|e| DeviceErrorKind::InvalidReading(e.to_string()))?;
    Ok(ScalarReading {
        field_nt: s.field_nt,
        device_time_ms: Some(s.unix_ms),
        at,
    })
}

impl StreamScalar {
    /// Must be called inside a tokio runtime: starts the decoding task.
    pub(crate) fn new(
        name: String,
        line: AsciiLine,
        stream: ScalarStream,
        time_scale: f64,
        timeout: Duration,
    ) -> Self {
        let interval = Duration::from_secs_f64(stream.profile().interval_s / time_scale);
        let built_in = stream.profile().line == default_line();
        let latest = Arc::new(Mutex::new(None));
        let (readings, _) = broadcast::channel(64);
        let task = tokio::spawn(Self::decode_task(
            name.clone(),
            line.subscribe(),
            stream,
            latest.clone(),
            readings.clone(),
        ));
        Self {
            name,
            line,
            interval,
            timeout,
            built_in,
            latest,
            readings,
            task,
        }
    }

    async fn decode_task(
        name: String,
        mut lines: broadcast::Receiver<Result<crate::transport::line::ReceivedLine, LinkError>>,
        stream: ScalarStream,
        latest: Arc<Mutex<Option<ScalarReading>>>,
        out: broadcast::Sender<Result<ScalarReading, DeviceError>>,
    ) {
        loop {
            let item = match lines.recv().await {
                Ok(item) => item,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::warn!(device = %name, lost = n, "scalar lines dropped");
                    continue;
                }
                Err(broadcast::error::RecvError::Closed) => return,
            };
            let result = item.map_err(|e| health::failure(&name, e)).and_then(|l| {
                decode(&l.bytes, &stream, l.at).map_err(|k| health::failure(&name, k))
            });
            if let Ok(r) = &result {
                *latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(*r);
            }
            let _ = out.send(result);
        }
    }
}

#[async_trait]
impl Device for StreamScalar {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::Scalar
    }

    fn location(&self) -> Location {
        Location {
            port: self.line.endpoint().to_string(),
            address: "-".into(),
        }
    }

    /// The stream has no identity query: the identity says what the line carries, once
    /// the port is open.
    async fn identify(&self) -> DeviceResult<Identity> {
        if let Some(e) = self.line.unavailable() {
            return Err(health::failure(&self.name, e));
        }
        Ok(Identity {
            model: if self.built_in {
                "GSM-90-style stream"
            } else {
                "described stream"
            }
            .into(),
            firmware: "n/a".into(),
            serial: None,
        })
    }

    async fn check(&self) -> DeviceResult<String> {
        let r = self.next_reading(self.interval + self.timeout).await?;
        Ok(format!("F = {:.2} nT", r.field_nt))
    }
}

#[async_trait]
impl ScalarMagnetometer for StreamScalar {
    async fn next_reading(&self, timeout: Duration) -> DeviceResult<ScalarReading> {
        let mut rx = self.readings.subscribe();
        let deadline = Instant::now() + timeout;
        loop {
            match tokio::time::timeout_at(deadline, rx.recv()).await {
                Err(_) => {
                    // Silence on a port that is not even open is the port's fault.
                    let e = self
                        .line
                        .unavailable()
                        .unwrap_or(LinkError::Timeout(timeout));
                    return Err(health::failure(&self.name, e));
                }
                Ok(Ok(r)) => return r,
                Ok(Err(broadcast::error::RecvError::Lagged(_))) => continue,
                Ok(Err(broadcast::error::RecvError::Closed)) => {
                    return Err(health::failure(
                        &self.name,
                        LinkError::Closed(self.line.endpoint().to_string()),
                    ));
                }
            }
        }
    }

    fn latest(&self) -> Option<ScalarReading> {
        *self.latest.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_and_rejects_low_quality() {
        let p = diflux_protocol::scalar::ScalarProfile::default()
            .stream()
            .unwrap();
        let now = Instant::now();
        let r = decode(b"20261212 081530.5 50012.35 99\r\n", &p, now).unwrap();
        assert_eq!(r.field_nt, 50012.35);
        assert_eq!(r.device_time_ms, Some(1_797_063_330_500));
        assert!(matches!(
            decode(b"20261212 081530.5 50012.35 20\r\n", &p, now),
            Err(DeviceErrorKind::InvalidReading(_))
        ));
        assert!(matches!(
            decode(b"20261212 081530.5 5001x.35 99\r\n", &p, now),
            Err(DeviceErrorKind::BadReply(_))
        ));
    }
}
