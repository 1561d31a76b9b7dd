//! Where the commands' output goes: standard output and error, which a reader may close at any
//! time (`difluxd observe | head -3`, a dropped ssh session), and output files, which are
//! written whole or not at all and never over the database.
//!
//! Printing never panics and never stops the work a command does: once a stream cannot be
//! written, nothing more is printed to it. A reader that closed standard output wanted no
//! more of it, which is not an error; any other write failure (a full disk behind a
//! redirection) is remembered, and [`finished`] reports it when the command ends.

use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// What became of standard output: still open, closed by its reader, or failed.
#[derive(Debug)]
enum State {
    Open,
    ReaderGone,
    Failed(io::Error),
}

static STDOUT: Mutex<State> = Mutex::new(State::Open);

/// Prints one line to standard output, until it cannot be written.
macro_rules! outln {
    () => {
        $crate::output::stdout_text("\n")
    };
    ($($arg:tt)*) => {
        $crate::output::stdout_text(&format!("{}\n", format_args!($($arg)*)))
    };
}

/// Prints one line to standard error; a line that cannot be written is dropped.
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::output::stderr_text(&format!("{}\n", format_args!($($arg)*)))
    };
}

pub(crate) use {errln, outln};

/// Writes `text` to standard output unless an earlier write failed.
pub fn stdout_text(text: &str) {
    let mut state = STDOUT.lock().unwrap_or_else(|p| p.into_inner());
    if !matches!(*state, State::Open) {
        return;
    }
    let mut out = io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        *state = if e.kind() == io::ErrorKind::BrokenPipe {
            tracing::info!("standard output was closed by its reader: nothing more is printed");
            State::ReaderGone
        } else {
            tracing::warn!("cannot write to standard output ({e}): nothing more is printed");
            State::Failed(e)
        };
    }
}

/// Writes `text` to standard error, ignoring a failure: there is nowhere left to report it.
pub fn stderr_text(text: &str) {
    let _ = io::stderr().lock().write_all(text.as_bytes());
}

/// Returns whether the reader of standard output has closed it.
pub fn stdout_closed() -> bool {
    !matches!(
        *STDOUT.lock().unwrap_or_else(|p| p.into_inner()),
        State::Open
    )
}

/// Fails when writing to standard output failed for a reason other than its reader's going
/// (what it holds is then incomplete, and whoever reads it must know).
pub fn finished() -> Result<()> {
    match &*STDOUT.lock().unwrap_or_else(|p| p.into_inner()) {
        State::Failed(e) => {
            bail!("cannot write to standard output: {e}; what it holds is incomplete")
        }
        State::Open | State::ReaderGone => Ok(()),
    }
}

/// Writes a command's product to `out` when given (whole, see [`write_file`]), else to
/// standard output, never over the database `database` (when the product comes from one).
pub fn write_product(out: Option<&Path>, text: &str, database: Option<&Path>) -> Result<()> {
    match out {
        None => {
            stdout_text(text);
            Ok(())
        }
        Some(path) => write_file(path, text, database),
    }
}

/// Writes `text` to the file `path` whole: into a new temporary file beside it, flushed to
/// disk, then renamed over `path`, so that a reader never sees half of it and a failure
/// leaves the old file as it was. A path that is the database `database` or one of its
/// companion files (`-wal`, `-shm`, `-journal`), by any name or link, is refused; a product
/// of the central store has no `database` to guard.
pub fn write_file(path: &Path, text: &str, database: Option<&Path>) -> Result<()> {
    if let Some(database) = database {
        refuse_database(path, database)?;
    }
    let (dir, name) = split(path)?;
    let (tmp, mut file) = temporary_beside(&dir, &name)?;
    let written = file
        .write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))
        .and_then(|()| {
            std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
        });
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The directory and file name of an output path.
fn split(path: &Path) -> Result<(PathBuf, std::ffi::OsString)> {
    let Some(name) = path.file_name() else {
        bail!("{}: not a file name", path.display());
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((dir, name.to_os_string()))
}

/// Creates a new file `.NAME.PID.N.tmp` in `dir`, one that no other writer has.
fn temporary_beside(dir: &Path, name: &std::ffi::OsStr) -> Result<(PathBuf, File)> {
    for n in 0..100 {
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir.join(tmp_name);
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(file) => return Ok((tmp, file)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                return Err(e).with_context(|| format!("cannot write in {}", dir.display()));
            }
        }
    }
    bail!(
        "cannot write in {}: no free temporary file name",
        dir.display()
    )
}

/// The files SQLite keeps beside a database: all of them are the database.
const COMPANIONS: [&str; 4] = ["", "-wal", "-shm", "-journal"];

/// Refuses an output path that is the database or one of its companion files: the same
/// file (device and inode, through any link), or the same place (the canonical directory
/// and name, for a companion that does not exist at the moment).
fn refuse_database(path: &Path, database: &Path) -> Result<()> {
    let refuse = || {
        bail!(
            "--out {} is the database {} (or one of its -wal, -shm, -journal files): \
             refusing to write over it",
            path.display(),
            database.display()
        )
    };
    let out_place = place(path);
    let out_file = std::fs::metadata(path).ok();
    let Ok((db_dir, db_name)) = split(database) else {
        return Ok(());
    };
    let db_dir = db_dir.canonicalize().unwrap_or(db_dir);
    for suffix in COMPANIONS {
        let mut name = db_name.clone();
        name.push(suffix);
        let companion = db_dir.join(&name);
        if out_place.as_ref().is_some_and(|p| *p == companion) {
            return refuse();
        }
        if let (Some(out), Ok(db)) = (&out_file, std::fs::metadata(&companion))
            && out.dev() == db.dev()
            && out.ino() == db.ino()
        {
            return refuse();
        }
    }
    Ok(())
}

/// The canonical directory of `path` joined with its file name, when the directory exists.
fn place(path: &Path) -> Option<PathBuf> {
    let (dir, name) = split(path).ok()?;
    Some(dir.canonicalize().ok()?.join(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("difluxd-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn the_database_and_its_companions_are_refused_by_any_name() {
        let dir = scratch("refuse");
        let db = dir.join("station.sqlite");
        std::fs::write(&db, "database").unwrap();
        std::fs::write(dir.join("station.sqlite-wal"), "wal").unwrap();
        std::fs::create_dir(dir.join("sub")).unwrap();
        std::os::unix::fs::symlink(&db, dir.join("link.csv")).unwrap();
        std::fs::hard_link(&db, dir.join("hard.csv")).unwrap();
        for out in [
            db.clone(),
            dir.join("sub/../station.sqlite"),
            dir.join("station.sqlite-wal"),
            // Not there now, but SQLite creates it beside the database.
            dir.join("station.sqlite-shm"),
            dir.join("link.csv"),
            dir.join("hard.csv"),
        ] {
            let e = write_file(&out, "csv", Some(&db)).unwrap_err().to_string();
            assert!(e.contains("is the database"), "{}: {e}", out.display());
        }
        assert_eq!(std::fs::read_to_string(&db).unwrap(), "database");
        // The database named through a different path is still the database.
        let e = write_file(&db, "csv", Some(&dir.join("sub/../station.sqlite"))).unwrap_err();
        assert!(e.to_string().contains("is the database"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_is_replaced_whole_and_no_temporary_file_is_left() {
        let dir = scratch("whole");
        let db = dir.join("station.sqlite");
        let out = dir.join("export.csv");
        std::fs::write(&out, "old").unwrap();
        write_file(&out, "new text", Some(&db)).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "new text");
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, [std::ffi::OsString::from("export.csv")]);
        // A directory that cannot take the file leaves nothing behind and names the path.
        let e = write_file(&dir.join("missing/export.csv"), "x", Some(&db)).unwrap_err();
        assert!(e.to_string().contains("missing"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
