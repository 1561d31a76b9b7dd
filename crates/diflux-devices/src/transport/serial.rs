//! Opening serial ports, and a port handle that several owners can take turns polling.
//!
//! A port is reopened after its line was lost; the path must then still lead to the device it
//! led to ([`Opened::admits`]). A pseudo-terminal whose program died leaves its link behind,
//! and the kernel soon gives its number to another program's terminal: without this check the
//! drivers would write Modbus frames and queries into that terminal.

use std::io;
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::Path;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use diflux_protocol::serial::{Parity as ProtocolParity, SerialSettings};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, ReadBuf};
use tokio_serial::{ClearBuffer, DataBits, Parity, SerialPort, SerialPortBuilderExt, StopBits};

/// Which file a path names: its file system, inode and last status change. A pseudo-terminal
/// made anew under a reused number has the same inode and device number, but its node's
/// change time is when it was made (to the tick of the kernel's coarse clock), which tells
/// it from the one made when its simulator started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FileId {
    dev: u64,
    ino: u64,
    ctime: (i64, i64),
}

impl FileId {
    fn of(meta: &std::fs::Metadata) -> Self {
        Self {
            dev: meta.dev(),
            ino: meta.ino(),
            ctime: (meta.ctime(), meta.ctime_nsec()),
        }
    }
}

/// What a serial path led to when it was opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Opened {
    /// The path itself, when it is a symbolic link.
    link: Option<FileId>,
    /// The device node it led to.
    node: FileId,
    /// That node's device number.
    rdev: u64,
}

/// The first Unix 98 pseudo-terminal slave major number, and the last.
const PTY_SLAVE_MAJORS: std::ops::RangeInclusive<u64> = 136..=143;

fn major(rdev: u64) -> u64 {
    ((rdev >> 8) & 0xfff) | ((rdev >> 32) & !0xfff)
}

impl Opened {
    /// Looks at what `path` leads to now, without opening it.
    fn look(path: &Path) -> io::Result<Self> {
        let link = std::fs::symlink_metadata(path)?;
        let node = std::fs::metadata(path)?;
        Ok(Self {
            link: link.file_type().is_symlink().then(|| FileId::of(&link)),
            node: FileId::of(&node),
            rdev: node.rdev(),
        })
    }

    fn is_pty(&self) -> bool {
        PTY_SLAVE_MAJORS.contains(&major(self.rdev))
    }

    /// Whether `now` may be opened as the device that was opened as `self`: a link made anew
    /// (by the device manager, or by a simulator that started again) may lead to a new
    /// device; otherwise the path must lead to the same one: the same pseudo-terminal, not
    /// another one under its number, or a device node of the same device number.
    fn admits(&self, now: &Opened) -> bool {
        if now.link.is_some() && now.link != self.link {
            return true;
        }
        if self.is_pty() || now.is_pty() {
            return now.node == self.node && now.rdev == self.rdev;
        }
        now.rdev == self.rdev
    }
}

/// The device a link's serial path led to when the link last opened it, which a reopening
/// must find again ([`Opened::admits`]); nothing before the first opening.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct LastOpened(Option<Opened>);

/// Refuses to reopen `path` when it no longer leads to the device it led to, before anything
/// (not even the line settings) touches what it leads to now.
fn check_same_device(path: &Path, last: &LastOpened, now: &Opened) -> io::Result<()> {
    match &last.0 {
        Some(before) if !before.admits(now) => {
            let target = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
            Err(io::Error::other(format!(
                "{} now leads to {}, which is not the device opened there before (that one \
                 went away and another took its place): not opening it; it is opened again \
                 once the device is back under a new link, or after a restart of difluxd",
                path.display(),
                target.display()
            )))
        }
        _ => Ok(()),
    }
}

/// Opens a serial port (or pseudo-terminal) for async I/O, exclusively (`TIOCEXCL` and an
/// exclusive `flock`): a second program on the same bus would corrupt its traffic, so it
/// gets a clear error instead. A path the link opened before (`last`) must still lead to the
/// same device ([`Opened::admits`]); `last` then records what was opened.
pub(crate) fn open(
    path: &Path,
    settings: &SerialSettings,
    last: &mut LastOpened,
) -> io::Result<tokio_serial::SerialStream> {
    let before = Opened::look(path)?;
    check_same_device(path, last, &before)?;
    let port = open_port(path, settings)?;
    // What was opened, from the open descriptor: the path may have changed meanwhile.
    let fd = std::fs::metadata(format!("/proc/self/fd/{}", port.as_raw_fd()))?;
    if FileId::of(&fd) != before.node {
        return Err(io::Error::other(format!(
            "{} changed while it was being opened: not using it",
            path.display()
        )));
    }
    last.0 = Some(before);
    Ok(port)
}

fn open_port(path: &Path, settings: &SerialSettings) -> io::Result<tokio_serial::SerialStream> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;
    use tokio_serial::SerialPort;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "diflux-devices-serial-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Points the symbolic link `link` at `target`, replacing it as a simulator does when it
    /// starts again (a new link, renamed into place).
    fn relink(target: &Path, link: &Path) {
        let tmp = link.with_extension("new");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(target, &tmp).unwrap();
        std::fs::rename(&tmp, link).unwrap();
    }

    fn pty() -> (tokio_serial::SerialStream, PathBuf) {
        let (master, slave) = tokio_serial::SerialStream::pair().unwrap();
        let path = PathBuf::from(slave.name().unwrap());
        drop(slave);
        (master, path)
    }

    #[tokio::test]
    async fn a_link_left_behind_that_leads_to_another_terminal_is_not_reopened() {
        let dir = scratch("left-behind");
        // The configured link, as a dead simulator leaves it, leads through `name` to a
        // terminal's number; whatever takes that number is reached through the unchanged
        // link. Here the number's new holder is modelled by `name` pointing elsewhere.
        let (device, device_path) = pty();
        let name = dir.join("pts-number");
        let link = dir.join("fluxgate");
        std::os::unix::fs::symlink(&device_path, &name).unwrap();
        std::os::unix::fs::symlink(&name, &link).unwrap();
        let settings = SerialSettings::ascii();
        let mut last = LastOpened::default();
        let port = open(&link, &settings, &mut last).unwrap();
        // The same device, reopened after a lost line: accepted.
        drop(port);
        let port = open(&link, &settings, &mut last).unwrap();
        drop(port);
        drop(device);

        // A terminal made later, as another program's is: its node is made at least one
        // tick of the kernel's coarse clock after the device's, even under the same number.
        std::thread::sleep(Duration::from_millis(50));
        let (other, other_path) = pty();
        std::fs::remove_file(&name).unwrap();
        std::os::unix::fs::symlink(&other_path, &name).unwrap();
        let err = open(&link, &settings, &mut last).unwrap_err().to_string();
        assert!(err.contains("not the device opened there before"), "{err}");
        // Nothing reached the other terminal: nothing to read.
        assert_eq!(other.bytes_to_read().unwrap(), 0);

        // A link made anew (the simulator started again) leads to its new device.
        relink(&other_path, &link);
        open(&link, &settings, &mut last).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[tokio::test]
    async fn a_pseudo_terminal_path_is_reopened_only_while_it_is_the_same_terminal() {
        let (device, path) = pty();
        let settings = SerialSettings::ascii();
        let mut last = LastOpened::default();
        drop(open(&path, &settings, &mut last).unwrap());
        drop(open(&path, &settings, &mut last).unwrap());
        // Another terminal at the same path: a device node made anew. Only the number is
        // the same, so the recorded terminal is compared with a fresh one's identity.
        let seen = last.0.unwrap();
        let (_other, other_path) = pty();
        let other = Opened::look(&other_path).unwrap();
        assert!(seen.is_pty() && other.is_pty());
        assert!(!seen.admits(&other));
        assert!(seen.admits(&Opened::look(&path).unwrap()));
        drop(device);
    }

    #[test]
    fn device_nodes_of_the_same_number_are_the_same_device() {
        let node = |ino, rdev| Opened {
            link: None,
            node: FileId {
                dev: 5,
                ino,
                ctime: (ino as i64, 0),
            },
            rdev,
        };
        // /dev/ttyUSB0 (188, 0) made anew by the device manager when the adapter is plugged
        // in again: the same device.
        let usb = 188 << 8;
        assert!(node(10, usb).admits(&node(11, usb)));
        assert!(!node(10, usb).admits(&node(11, usb + 1)));
        // A pseudo-terminal (136, 3) made anew under its number: another terminal.
        let pts = (136 << 8) | 3;
        assert!(!node(10, pts).admits(&node(11, pts)));
        assert!(node(10, pts).admits(&node(10, pts)));
    }
}
