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

/// Opens a serial port (or pseudo-terminal) for async I/O, not exclusively: a station may
/// keep a monitor attached, and a pty's other end may hold the slave open across reopens.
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
    let mut port = builder.open_native_async().map_err(io::Error::from)?;
    #[cfg(unix)]
    port.set_exclusive(false).map_err(io::Error::from)?;
    Ok(port)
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

    /// Reads and discards bytes until the line has been quiet for `quiet`, for at most `max`.
    /// Returns the number of bytes discarded.
    pub(crate) async fn drain(&self, quiet: Duration, max: Duration) -> io::Result<usize> {
        self.clear_input()?;
        let deadline = tokio::time::Instant::now() + max;
        let mut reader = self.clone();
        let mut buf = [0u8; 256];
        let mut dropped = 0;
        loop {
            let now = tokio::time::Instant::now();
            if now >= deadline {
                return Ok(dropped);
            }
            let wait = quiet.min(deadline - now);
            match tokio::time::timeout(wait, reader.read(&mut buf)).await {
                Err(_) => return Ok(dropped),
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
