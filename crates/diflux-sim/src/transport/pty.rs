//! Pseudo-terminals in raw mode, with the master side driven by tokio.

use std::ffi::CStr;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::path::{Path, PathBuf};

use tokio::io::unix::AsyncFd;

/// A pseudo-terminal: the simulator holds the master; clients open the slave's path.
pub struct Pty {
    master: AsyncFd<OwnedFd>,
    // Keeping the slave open means the master never sees EIO/hang-up when a client closes
    // its end, and the line settings survive between clients.
    slave: OwnedFd,
    path: PathBuf,
}

fn cvt(r: libc::c_int) -> io::Result<libc::c_int> {
    if r < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(r)
    }
}

impl Pty {
    /// Opens a new pseudo-terminal in raw mode.
    pub fn open() -> io::Result<Self> {
        let mut m: RawFd = -1;
        let mut s: RawFd = -1;
        // SAFETY: openpty writes two descriptors into the provided ints; the name, termios and
        // window-size pointers may be null.
        cvt(unsafe {
            libc::openpty(
                &mut m,
                &mut s,
                std::ptr::null_mut(),
                std::ptr::null(),
                std::ptr::null(),
            )
        })?;
        // SAFETY: both descriptors were just returned by openpty and are owned by nobody else.
        let (master, slave) = unsafe { (OwnedFd::from_raw_fd(m), OwnedFd::from_raw_fd(s)) };
        let mut buf = [0 as libc::c_char; 128];
        // SAFETY: buf is a writable buffer of the length given.
        let r = unsafe { libc::ttyname_r(slave.as_raw_fd(), buf.as_mut_ptr(), buf.len()) };
        if r != 0 {
            return Err(io::Error::from_raw_os_error(r));
        }
        // SAFETY: ttyname_r succeeded, so buf holds a NUL-terminated string.
        let path = PathBuf::from(
            unsafe { CStr::from_ptr(buf.as_ptr()) }
                .to_string_lossy()
                .into_owned(),
        );
        set_raw(slave.as_raw_fd())?;
        set_raw(master.as_raw_fd())?;
        // SAFETY: fcntl on a descriptor we own.
        unsafe {
            let fl = cvt(libc::fcntl(master.as_raw_fd(), libc::F_GETFL))?;
            cvt(libc::fcntl(
                master.as_raw_fd(),
                libc::F_SETFL,
                fl | libc::O_NONBLOCK,
            ))?;
        }
        // SAFETY: the OwnedFd is a valid open descriptor and stays so until the AsyncFd drops it.
        let master = unsafe { AsyncFd::register(master) }.map_err(io::Error::from)?;
        Ok(Self {
            master,
            slave,
            path,
        })
    }

    /// The slave's device path (e.g. `/dev/pts/3`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads what the client wrote.
    pub async fn read(&self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            let mut guard = self.master.readable().await?;
            match guard.try_io(|fd| {
                // SAFETY: reading into a valid buffer of the given length.
                let n = unsafe { libc::read(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
                if n < 0 {
                    Err(io::Error::last_os_error())
                } else {
                    Ok(n as usize)
                }
            }) {
                Ok(r) => return r,
                Err(_would_block) => continue,
            }
        }
    }

    fn try_write(&self, buf: &[u8]) -> io::Result<usize> {
        // SAFETY: writing from a valid buffer of the given length.
        let n = unsafe {
            libc::write(
                self.master.get_ref().as_raw_fd(),
                buf.as_ptr().cast(),
                buf.len(),
            )
        };
        if n < 0 {
            Err(io::Error::last_os_error())
        } else {
            Ok(n as usize)
        }
    }

    /// Writes all of `buf` to the client.
    pub async fn write_all(&self, mut buf: &[u8]) -> io::Result<()> {
        while !buf.is_empty() {
            let mut guard = self.master.writable().await?;
            match guard.try_io(|_| self.try_write(buf)) {
                Ok(Ok(n)) => buf = &buf[n..],
                Ok(Err(e)) => return Err(e),
                Err(_would_block) => continue,
            }
        }
        Ok(())
    }

    /// Writes `buf` if the line has room now; when nobody reads and the buffer is full the
    /// oldest unread input is discarded first, as a UART's receive buffer overflows.
    pub fn write_or_drop(&self, buf: &[u8]) -> io::Result<()> {
        match self.try_write(buf) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                // SAFETY: tcflush on the slave descriptor we own.
                unsafe { libc::tcflush(self.slave.as_raw_fd(), libc::TCIFLUSH) };
                self.try_write(buf).map(|_| ()).or_else(|e| {
                    if e.kind() == io::ErrorKind::WouldBlock {
                        Ok(())
                    } else {
                        Err(e)
                    }
                })
            }
            Err(e) => Err(e),
        }
    }

    /// Discards input the client has not read yet (stale lines before a client opens).
    pub fn flush_unread(&self) {
        // SAFETY: tcflush on the slave descriptor we own.
        unsafe { libc::tcflush(self.slave.as_raw_fd(), libc::TCIFLUSH) };
    }
}

fn set_raw(fd: RawFd) -> io::Result<()> {
    // SAFETY: termios is plain data; tcgetattr fills it before use.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        cvt(libc::tcgetattr(fd, &mut t))?;
        libc::cfmakeraw(&mut t);
        cvt(libc::tcsetattr(fd, libc::TCSANOW, &t))?;
    }
    Ok(())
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
        let pty = Pty::open().unwrap();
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
