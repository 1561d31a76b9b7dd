//! The bytes of one exchange as they went over the wire, for commissioning: a port or stream
//! wrapped so that what passes through it is copied into a [`WireTrace`].

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll, ready};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// The bytes one exchange put on the wire and took off it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WireTrace {
    /// Bytes written, in order.
    pub sent: Vec<u8>,
    /// Bytes read while the reply was awaited, in order (all of them: a reply followed by
    /// more bytes shows them too).
    pub received: Vec<u8>,
}

/// A port or stream that copies the bytes passing through it into a trace, when it has one.
pub(crate) struct Recording<'a, S> {
    inner: &'a mut S,
    trace: Option<&'a mut WireTrace>,
}

impl<'a, S> Recording<'a, S> {
    /// Wraps `inner`; without a trace the bytes pass through uncopied.
    pub(crate) fn new(inner: &'a mut S, trace: Option<&'a mut WireTrace>) -> Self {
        Self { inner, trace }
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Recording<'_, S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        ready!(Pin::new(&mut *self.inner).poll_read(cx, buf))?;
        if let Some(trace) = self.trace.as_mut() {
            trace.received.extend_from_slice(&buf.filled()[before..]);
        }
        Poll::Ready(Ok(()))
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Recording<'_, S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let n = ready!(Pin::new(&mut *self.inner).poll_write(cx, buf))?;
        if let Some(trace) = self.trace.as_mut() {
            trace.sent.extend_from_slice(&buf[..n]);
        }
        Poll::Ready(Ok(n))
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut *self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut *self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt, duplex};

    #[tokio::test]
    async fn both_directions_are_copied_in_order() {
        let (mut ours, mut theirs) = duplex(64);
        let mut trace = WireTrace::default();
        let mut rec = Recording::new(&mut ours, Some(&mut trace));
        rec.write_all(&[1, 2, 3]).await.unwrap();
        theirs.write_all(&[9, 8]).await.unwrap();
        let mut got = [0u8; 2];
        rec.read_exact(&mut got).await.unwrap();
        let mut echoed = [0u8; 3];
        theirs.read_exact(&mut echoed).await.unwrap();
        assert_eq!(echoed, [1, 2, 3]);
        assert_eq!(
            trace,
            WireTrace {
                sent: vec![1, 2, 3],
                received: vec![9, 8]
            }
        );
    }
}
