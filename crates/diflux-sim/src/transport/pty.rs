//! Pseudo-terminals in raw mode, opened through tokio-serial, with the simulator on the
//! master side.

use std::io;
use std::path::{Path, PathBuf};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_serial::{ClearBuffer, SerialPort, SerialStream};

/// A pseudo-terminal: the simulator holds the master; clients open the slave's path.
pub struct Pty {
    master: SerialStream,
    // Keeping the slave open means the master never sees EIO/hang-up when a client closes
    // its end, and the line settings survive between clients.
    slave: SerialStream,
    path: PathBuf,
}

impl Pty {
    /// Opens a new pseudo-terminal in raw mode.
    pub fn open() -> io::Result<Self> {
        let (master, slave) = SerialStream::pair()?;
        let path = slave
            .name()
            .map(PathBuf::from)
            .ok_or_else(|| io::Error::other("the new pseudo-terminal has no device path"))?;
        Ok(Self {
            master,
            slave,
            path,
        })
    }

    /// Returns the slave's device path (e.g. `/dev/pts/3`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads what the client wrote.
    pub async fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.master.read(buf).await
    }

    /// Writes all of `buf` to the client.
    pub async fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.master.write_all(buf).await
    }

    /// Writes `buf` if the line has room now; when nobody reads and the buffer is full the
    /// oldest unread input is discarded first, as a UART's receive buffer overflows.
    pub fn write_or_drop(&mut self, buf: &[u8]) -> io::Result<()> {
        match self.master.try_write(buf) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                // A failed flush leaves the stale input for the client, which resynchronises
                // on the next line as after any line noise.
                let _ = self.slave.clear(ClearBuffer::Input);
                match self.master.try_write(buf) {
                    Err(e) if e.kind() != io::ErrorKind::WouldBlock => Err(e),
                    _ => Ok(()),
                }
            }
            Err(e) => Err(e),
        }
    }
}

/// Returns `first`, or else a new pseudo-terminal, with the symlink `link` pointed at it; or
/// `None`, logged with `what` (the simulated device), when neither can be had: that device
/// then stops being served.
pub(crate) fn linked(first: Option<Pty>, link: &Path, what: &str) -> Option<Pty> {
    let pty = match first.map(Ok).unwrap_or_else(Pty::open) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("{what} stops: cannot open a pseudo-terminal: {e}");
            return None;
        }
    };
    if let Err(e) = relink(pty.path(), link) {
        tracing::error!("{what} stops: cannot link {}: {e}", link.display());
        return None;
    }
    Some(pty)
}

/// Points the symlink `link` at `target`, replacing an existing link atomically.
pub fn relink(target: &Path, link: &Path) -> io::Result<()> {
    let tmp = link.with_extension("new-link");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)?;
    std::fs::rename(&tmp, link)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[tokio::test]
    async fn bytes_pass_unchanged_both_ways() {
        let mut pty = Pty::open().unwrap();
        let mut client = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(pty.path())
            .unwrap();
        // CR, LF and control bytes must pass untouched in raw mode.
        client.write_all(b"\r\n\x03\x11ab").unwrap();
        let mut buf = [0u8; 16];
        let mut got = Vec::new();
        while got.len() < 6 {
            let n = pty.read(&mut buf).await.unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, b"\r\n\x03\x11ab");
        pty.write_all(b"x\r\ny\n").await.unwrap();
        let mut back = [0u8; 5];
        client.read_exact(&mut back).unwrap();
        assert_eq!(&back, b"x\r\ny\n");
    }
}
