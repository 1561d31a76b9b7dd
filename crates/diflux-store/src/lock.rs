//! The instrument lock: one process at a time drives the instrument and owns the database's
//! running observations. It is an advisory lock (`flock`) on a file beside the database, so
//! it dies with its process however that ends, and the file names the holder (pid, command,
//! role, since when) for the refusal another process gets.
//!
//! The daemon and `observe` hold it as [`Role::Observing`] for as long as they run;
//! commissioning commands that move the instrument take it as [`Role::Commissioning`] and are
//! refused while the daemon holds it. Read-only commands never take it: they only ask who
//! holds it ([`InstrumentLock::state_of`]).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use jiff::Timestamp;

use crate::error::sidecar;

/// What the holder of the instrument lock is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Observing: the daemon or `difluxd observe`, which begin and finish observations.
    Observing,
    /// Commissioning: moving or probing the instrument by hand.
    Commissioning,
}

impl Role {
    /// Returns the role's name as the lock file records it.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Observing => "observing",
            Role::Commissioning => "commissioning",
        }
    }

    fn parse(s: &str) -> Option<Role> {
        match s {
            "observing" => Some(Role::Observing),
            "commissioning" => Some(Role::Commissioning),
            _ => None,
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The process that holds the instrument lock, as it recorded itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Holder {
    /// Its process id.
    pub pid: u32,
    /// Its command line.
    pub command: String,
    /// What it holds the lock for.
    pub role: Role,
    /// When it took the lock.
    pub since: Timestamp,
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "process {} (`{}`), {} since {}",
            self.pid, self.command, self.role, self.since
        )
    }
}

/// Whether the instrument lock is held.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LockState {
    /// No process holds it.
    Free,
    /// A process holds it; its record, if it could be read.
    Held(Option<Holder>),
}

/// Why the instrument lock could not be taken or read.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the lock.
    #[error("the instrument of {} is in use by {}", database.display(), holder_text(holder))]
    Held {
        /// The database whose lock it is.
        database: PathBuf,
        /// The holder, if its record could be read.
        holder: Option<Holder>,
    },
    /// The lock file could not be created, opened or locked.
    #[error("cannot use the instrument lock {}: {cause}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// What the operating system said.
        cause: std::io::Error,
    },
}

fn holder_text(holder: &Option<Holder>) -> String {
    match holder {
        Some(h) => h.to_string(),
        None => "a process that left no record of itself".into(),
    }
}

/// How long taking the lock keeps trying, so that a reader's brief look
/// ([`InstrumentLock::state_of`]) does not turn a start into a refusal.
const ACQUIRE_PATIENCE: Duration = Duration::from_millis(1000);
const RETRY_EVERY: Duration = Duration::from_millis(25);

/// The instrument lock, held until dropped (or until the process ends).
#[derive(Debug)]
pub struct InstrumentLock {
    file: File,
    path: PathBuf,
    database: PathBuf,
    holder: Holder,
}

impl InstrumentLock {
    /// Returns the lock file of the database at `database`: beside it, named after it.
    pub fn lock_file(database: &Path) -> PathBuf {
        sidecar(database, ".lock")
    }

    /// Takes the instrument lock of the database at `database` for `role`, recording this
    /// process as its holder; fails with [`LockError::Held`] naming the holder when another
    /// process has it.
    pub fn acquire(database: &Path, role: Role) -> Result<InstrumentLock, LockError> {
        let path = Self::lock_file(database);
        let io_err = |cause| LockError::Io {
            path: path.clone(),
            cause,
        };
        let mut file = open_for_writing(&path).map_err(io_err)?;
        let deadline = Instant::now() + ACQUIRE_PATIENCE;
        loop {
            match file.try_lock() {
                Ok(()) => break,
                Err(std::fs::TryLockError::WouldBlock) if Instant::now() < deadline => {
                    std::thread::sleep(RETRY_EVERY);
                }
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(LockError::Held {
                        database: database.to_path_buf(),
                        holder: read_holder(&mut file),
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io_err(e)),
            }
        }
        let holder = Holder {
            pid: std::process::id(),
            command: command_line(),
            role,
            since: Timestamp::now(),
        };
        write_holder(&mut file, &holder).map_err(io_err)?;
        Ok(InstrumentLock {
            file,
            path,
            database: database.to_path_buf(),
            holder,
        })
    }

    /// Returns whether, and by whom, the instrument lock of the database at `database` is
    /// held, without taking it.
    pub fn state_of(database: &Path) -> Result<LockState, LockError> {
        let path = Self::lock_file(database);
        let mut file = match File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(LockState::Free),
            Err(cause) => return Err(LockError::Io { path, cause }),
        };
        match file.try_lock_shared() {
            Ok(()) => {
                // Nobody holds it; the record in the file is a former holder's.
                let _ = file.unlock();
                Ok(LockState::Free)
            }
            Err(std::fs::TryLockError::WouldBlock) => Ok(LockState::Held(read_holder(&mut file))),
            Err(std::fs::TryLockError::Error(cause)) => Err(LockError::Io { path, cause }),
        }
    }

    /// Returns this process's record as the holder.
    pub fn holder(&self) -> &Holder {
        &self.holder
    }

    /// Returns the database whose instrument this lock holds.
    pub fn database(&self) -> &Path {
        &self.database
    }

    /// Returns the lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for InstrumentLock {
    fn drop(&mut self) {
        // The lock goes with the file; emptying it first keeps a stale record from being
        // read as a holder's.
        let _ = self.file.set_len(0);
        let _ = self.file.unlock();
    }
}

fn open_for_writing(path: &Path) -> std::io::Result<File> {
    let mut options = OpenOptions::new();
    options.read(true).write(true).create(true).truncate(false);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        // Readable by the database's group, so that operators' `status` can name the holder.
        options.mode(0o640);
    }
    options.open(path)
}

/// Returns this process's command line, as one line.
fn command_line() -> String {
    std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
        .replace(['\n', '\r'], " ")
}

fn write_holder(file: &mut File, holder: &Holder) -> std::io::Result<()> {
    let text = format!(
        "pid = {}\ncommand = {}\nrole = {}\nsince = {}\n",
        holder.pid, holder.command, holder.role, holder.since
    );
    file.set_len(0)?;
    file.seek(SeekFrom::Start(0))?;
    file.write_all(text.as_bytes())?;
    file.flush()
}

/// Reads the holder's record, trying again for a moment while it is being written.
fn read_holder(file: &mut File) -> Option<Holder> {
    for _ in 0..8 {
        let mut text = String::new();
        if file.seek(SeekFrom::Start(0)).is_ok()
            && file.read_to_string(&mut text).is_ok()
            && let Some(h) = parse_holder(&text)
        {
            return Some(h);
        }
        std::thread::sleep(RETRY_EVERY);
    }
    None
}

fn parse_holder(text: &str) -> Option<Holder> {
    let field = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key)?.strip_prefix(" = "))
    };
    Some(Holder {
        pid: field("pid")?.parse().ok()?,
        command: field("command")?.to_string(),
        role: Role::parse(field("role")?)?,
        since: field("since")?.parse().ok()?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_and_told_who_holds_it() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("station.sqlite");
        assert_eq!(InstrumentLock::state_of(&db).unwrap(), LockState::Free);
        let first = InstrumentLock::acquire(&db, Role::Observing).unwrap();
        assert_eq!(first.holder().pid, std::process::id());
        assert_eq!(
            InstrumentLock::state_of(&db).unwrap(),
            LockState::Held(Some(first.holder().clone()))
        );
        // Another open file description is another holder, as another process would be.
        let err = InstrumentLock::acquire(&db, Role::Commissioning).unwrap_err();
        let LockError::Held { holder, .. } = &err else {
            panic!("{err}")
        };
        assert_eq!(holder.as_ref(), Some(first.holder()));
        let text = err.to_string();
        assert!(
            text.contains(&format!("process {} (`", std::process::id()))
                && text.contains("observing since"),
            "{text}"
        );
        drop(first);
        assert_eq!(InstrumentLock::state_of(&db).unwrap(), LockState::Free);
        let second = InstrumentLock::acquire(&db, Role::Commissioning).unwrap();
        assert_eq!(second.holder().role, Role::Commissioning);
    }

    const CHILD_ENV: &str = "DIFLUX_STORE_LOCK_DB";

    #[test]
    fn the_lock_dies_with_its_process() {
        use std::io::BufRead;
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("station.sqlite");
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "lock::tests::lock_child",
                "--ignored",
                "--nocapture",
            ])
            .env(CHILD_ENV, &db)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
        assert!(
            lines.any(|l| l.is_ok_and(|l| l == "holding")),
            "the child takes the lock"
        );
        let err = InstrumentLock::acquire(&db, Role::Observing).unwrap_err();
        let LockError::Held {
            holder: Some(holder),
            ..
        } = err
        else {
            panic!("{err}")
        };
        assert_eq!(holder.pid, child.id());
        assert!(holder.command.contains("lock_child"), "{holder}");
        // SIGKILL: no destructor runs, and the kernel releases the lock all the same.
        child.kill().unwrap();
        child.wait().unwrap();
        let lock = InstrumentLock::acquire(&db, Role::Observing).unwrap();
        assert_eq!(lock.holder().pid, std::process::id());
    }

    /// The child process of [`the_lock_dies_with_its_process`]: holds the lock until killed.
    #[test]
    #[ignore = "run as a child process by the_lock_dies_with_its_process"]
    fn lock_child() {
        let Some(db) = std::env::var_os(CHILD_ENV) else {
            return;
        };
        let _lock = InstrumentLock::acquire(Path::new(&db), Role::Observing).unwrap();
        println!("holding");
        std::thread::sleep(Duration::from_secs(120));
    }

    #[test]
    fn a_lock_in_a_missing_directory_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("no/such/dir/station.sqlite");
        let err = InstrumentLock::acquire(&db, Role::Observing).unwrap_err();
        assert!(matches!(err, LockError::Io { .. }), "{err}");
        assert!(err.to_string().contains("station.sqlite.lock"), "{err}");
    }

    #[test]
    fn holder_records_round_trip() {
        let h = Holder {
            pid: 42,
            command: "difluxd run --config /etc/difluxd/station.toml".into(),
            role: Role::Observing,
            since: "2026-12-20T01:00:00Z".parse().unwrap(),
        };
        let dir = tempfile::tempdir().unwrap();
        let mut f = open_for_writing(&dir.path().join("x.lock")).unwrap();
        write_holder(&mut f, &h).unwrap();
        assert_eq!(read_holder(&mut f), Some(h));
        assert_eq!(parse_holder("pid = x\n"), None);
    }
}
