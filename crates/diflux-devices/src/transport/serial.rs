//! Opening serial ports, and a port handle that several owners can take turns polling.

use std::io;
use std::path::Path;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use diflux_protocol::serial::{Parity as ProtocolParity, SerialSettings};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, ReadBuf};
use tokio_serial::{ClearBuffer, DataBits, Parity, SerialPort, SerialPortBuilderExt, StopBits};

/// Opens a serial port (or pseudo-terminal) for async I/O, exclusively (`TIOCEXCL` and an
/// exclusive `flock`): a second program on the same bus would corrupt its traffic, so it
/// gets a clear error instead.
pub(crate) fn open(
    path: &Path,
    settings: &SerialSettings,
) -> io::Result<tokio_serial::SerialStream> {
    let builder = tokio_serial::new(path.to_string_lossy(), settings.baud)
        .data_bits(match settings.data_bits {
            7 => DataBits::Seven,
            _ => DataBits::Eight,
        })
        .parity(match settings.parity {
            ProtocolParity::None => Parity::None,
            ProtocolParity::Even => Parity::Even,
            ProtocolParity::Odd => Parity::Odd,
        })
        .stop_bits(match settings.stop_bits {
            2 => StopBits::Two,
            _ => StopBits::One,
        })
        .timeout(Duration::from_millis(10));
    builder.open_native_async().map_err(|e| {
        let in_use = e.description.contains("exclusive lock");
        let e = io::Error::from(e);
        if in_use {
            io::Error::new(
                e.kind(),
                format!("in use by another program or driver ({e})"),
            )
        } else {
            e
        }
    })
}

/// A serial port shared between a Modbus context and the code that drains the line, so
/// that the context can be rebuilt without closing the port.
#[derive(Debug, Clone)]
pub(crate) struct SharedPort(Arc<Mutex<tokio_serial::SerialStream>>);

impl SharedPort {
    pub(crate) fn new(port: tokio_serial::SerialStream) -> Self {
        Self(Arc::new(Mutex::new(port)))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, tokio_serial::SerialStream> {
        // A panic while polling cannot leave the stream in a state worse than a line error.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Discards bytes the OS has received but nobody has read.
    pub(crate) fn clear_input(&self) -> io::Result<()> {
        self.lock()
            .clear(ClearBuffer::Input)
            .map_err(io::Error::from)
    }

    /// Reads and discards bytes for at least `min`, then until the line has been quiet for
    /// `quiet`, for at most `max` in all. Returns the number of bytes discarded.
    pub(crate) async fn drain(
        &self,
        min: Duration,
        quiet: Duration,
        max: Duration,
    ) -> io::Result<usize> {
        // Bytes already received count as drained too.
        let flushed = {
            let port = self.lock();
            let n = port.bytes_to_read().map_err(io::Error::from)?;
            port.clear(ClearBuffer::Input).map_err(io::Error::from)?;
            n as usize
        };
        let start = tokio::time::Instant::now();
        let (earliest, deadline) = (start + min, start + max.max(min));
        let mut reader = self.clone();
        let mut buf = [0u8; 256];
        let mut dropped = flushed;
        loop {
            let now = tokio::time::Instant::now();
            if now >= deadline {
                return Ok(dropped);
            }
            let wake = (now + quiet).max(earliest).min(deadline);
            match tokio::time::timeout_at(wake, reader.read(&mut buf)).await {
                Err(_) if tokio::time::Instant::now() >= earliest => return Ok(dropped),
                Err(_) => {}
                Ok(Ok(0)) => return Err(io::ErrorKind::UnexpectedEof.into()),
                Ok(Ok(n)) => dropped += n,
                Ok(Err(e)) => return Err(e),
            }
        }
    }
}

impl AsyncRead for SharedPort {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut *self.lock()).poll_read(cx, buf)
    }
}

impl AsyncWrite for SharedPort {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut *self.lock()).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut *self.lock()).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut *self.lock()).poll_shutdown(cx)
    }
}
