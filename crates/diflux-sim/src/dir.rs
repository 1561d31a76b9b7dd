//! The simulator's directory: where it puts its device links, variometer files and truth.
//!
//! The simulator replaces and removes files in its directory (the links at every start and
//! port loss, the day's variometer file when it backfills), so it works only in a directory
//! that is its own: one it created (private, mode 0700, with a marker file), or an empty one
//! it then marks. It never follows a symbolic link to a directory, never works in a directory
//! owned by another user or writable by other users, and never in one holding files it did
//! not make.

use std::io;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use diflux_model::random::SplitMix64;

use crate::SimError;

/// The file that marks a directory as the simulator's own.
pub const MARKER: &str = ".difluxd-sim";

/// What the marker file says to whoever opens it.
const MARKER_TEXT: &str = "This directory belongs to the difluxd simulator: it replaces and \
removes the files in it (device links, variometer files, truth.json) whenever it starts.\n";

/// Why a directory cannot be the simulator's.
fn refused(dir: &Path, problem: impl Into<String>) -> SimError {
    SimError::Directory {
        path: dir.to_path_buf(),
        problem: problem.into(),
    }
}

fn io_error(dir: &Path, doing: &str) -> impl FnOnce(io::Error) -> SimError {
    let context = format!("{doing} {}", dir.display());
    move |source| SimError::Io { context, source }
}

/// Makes `dir` the simulator's directory: creates it (mode 0700, its missing parents as the
/// user's umask says) and marks it, or checks that an existing one may be used: a real
/// directory (not a symbolic link), owned by this user, writable by no other user, and either
/// marked by an earlier start of the simulator or empty (it is then marked).
pub fn claim(dir: &Path) -> Result<(), SimError> {
    match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).map_err(io_error(parent, "creating"))?;
            }
            std::fs::DirBuilder::new()
                .mode(0o700)
                .create(dir)
                .map_err(io_error(dir, "creating"))?;
            mark(dir)
        }
        Err(e) => Err(io_error(dir, "reading")(e)),
        Ok(meta) => {
            check_owned_directory(dir, &meta)?;
            if is_marked(dir)? {
                return Ok(());
            }
            let mut entries = std::fs::read_dir(dir).map_err(io_error(dir, "reading"))?;
            match entries.next() {
                None => mark(dir),
                Some(entry) => {
                    let name = entry
                        .map(|e| e.file_name().to_string_lossy().into_owned())
                        .unwrap_or_default();
                    Err(refused(
                        dir,
                        format!(
                            "holds files the simulator did not make (such as {name:?}); \
                             give a new or empty directory"
                        ),
                    ))
                }
            }
        }
    }
}

/// Creates a new private directory under `parent`, named `prefix` and a random suffix (as
/// `mkdtemp` does: a name nobody else holds, mode 0700), and marks it as the simulator's.
pub fn create_private(parent: &Path, prefix: &str) -> Result<PathBuf, SimError> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mut rng = SplitMix64::new(nanos ^ (u64::from(std::process::id()) << 32));
    for _ in 0..100 {
        let dir = parent.join(format!("{prefix}{:012x}", rng.next_u64() >> 16));
        match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => {
                mark(&dir)?;
                return Ok(dir);
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io_error(&dir, "creating")(e)),
        }
    }
    Err(refused(
        parent,
        "no free name for a private directory after 100 tries",
    ))
}

/// Checks that `sub` (a directory the simulator makes inside its own, such as its variometer
/// directory) is not a symbolic link or anything but a directory, when it exists.
pub fn check_subdirectory(sub: &Path) -> Result<(), SimError> {
    match std::fs::symlink_metadata(sub) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_error(sub, "reading")(e)),
        Ok(meta) if meta.file_type().is_symlink() => Err(refused(
            sub,
            "is a symbolic link; the simulator writes only into directories of its own",
        )),
        Ok(meta) if !meta.is_dir() => Err(refused(sub, "is not a directory")),
        Ok(_) => Ok(()),
    }
}

fn check_owned_directory(dir: &Path, meta: &std::fs::Metadata) -> Result<(), SimError> {
    if meta.file_type().is_symlink() {
        return Err(refused(
            dir,
            "is a symbolic link; the simulator follows no link to its directory: give the \
             directory itself",
        ));
    }
    if !meta.is_dir() {
        return Err(refused(dir, "is not a directory"));
    }
    let me = rustix::process::geteuid().as_raw();
    if meta.uid() != me {
        return Err(refused(
            dir,
            format!(
                "is owned by user {}, not by this user ({me}); give a directory of your own",
                meta.uid()
            ),
        ));
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(refused(
            dir,
            format!(
                "is writable by other users (mode {mode:04o}); `chmod go-w` it, or give a \
                 directory of your own"
            ),
        ));
    }
    Ok(())
}

fn is_marked(dir: &Path) -> Result<bool, SimError> {
    let marker = dir.join(MARKER);
    match std::fs::symlink_metadata(&marker) {
        Ok(meta) => Ok(meta.is_file()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(io_error(&marker, "reading")(e)),
    }
}

fn mark(dir: &Path) -> Result<(), SimError> {
    use std::io::Write;
    let marker = dir.join(MARKER);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&marker)
        .and_then(|mut f| f.write_all(MARKER_TEXT.as_bytes()))
        .map_err(io_error(&marker, "writing"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("diflux-sim-dir-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        dir
    }

    #[test]
    fn a_new_directory_is_private_and_marked_and_can_be_claimed_again() {
        let base = scratch("new");
        let dir = base.join("a/sim");
        claim(&dir).unwrap();
        let mode = std::fs::metadata(&dir).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        assert!(dir.join(MARKER).is_file());
        // The simulator's own directory, as an earlier start left it.
        std::fs::write(dir.join("truth.json"), "{}").unwrap();
        claim(&dir).unwrap();
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn an_empty_directory_is_claimed_and_one_with_other_files_refused() {
        let base = scratch("existing");
        let empty = base.join("empty");
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&empty)
            .unwrap();
        claim(&empty).unwrap();
        assert!(empty.join(MARKER).is_file());

        let data = base.join("data");
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&data)
            .unwrap();
        std::fs::write(data.join("rs485"), "a station's file").unwrap();
        let err = claim(&data).unwrap_err().to_string();
        assert!(
            err.contains("did not make") && err.contains("rs485"),
            "{err}"
        );
        assert_eq!(
            std::fs::read_to_string(data.join("rs485")).unwrap(),
            "a station's file"
        );
        assert!(!data.join(MARKER).exists());
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn a_symlinked_or_shared_directory_is_refused() {
        let base = scratch("refused");
        let target = base.join("target");
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&target)
            .unwrap();
        let link = base.join("link");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let err = claim(&link).unwrap_err().to_string();
        assert!(err.contains("symbolic link"), "{err}");
        assert!(!target.join(MARKER).exists());

        let shared = base.join("shared");
        std::fs::create_dir(&shared).unwrap();
        std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o777)).unwrap();
        let err = claim(&shared).unwrap_err().to_string();
        assert!(err.contains("writable by other users"), "{err}");
        assert!(!shared.join(MARKER).exists());

        let sub = base.join("sub");
        std::os::unix::fs::symlink(&target, &sub).unwrap();
        assert!(check_subdirectory(&sub).is_err());
        assert!(check_subdirectory(&target).is_ok());
        assert!(check_subdirectory(&base.join("missing")).is_ok());
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[tokio::test]
    async fn the_simulator_leaves_a_directory_it_may_not_use_untouched() {
        let base = scratch("start");
        // A station's directory holding files with the simulator's names, reached through a
        // symbolic link, and directly.
        let station = base.join("station");
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&station)
            .unwrap();
        for name in ["rs485", "fluxgate", "truth.json"] {
            std::fs::write(station.join(name), "the station's").unwrap();
        }
        let link = base.join("sim");
        std::os::unix::fs::symlink(&station, &link).unwrap();
        let before = std::fs::read_dir(&station).unwrap().count();
        for dir in [&link, &station] {
            let config = crate::SimConfig::default();
            let err = match crate::Simulator::start(config, dir).await {
                Ok(_) => panic!("{} was used", dir.display()),
                Err(e) => e.to_string(),
            };
            assert!(err.starts_with("simulator directory"), "{err}");
        }
        assert_eq!(std::fs::read_dir(&station).unwrap().count(), before);
        for name in ["rs485", "fluxgate", "truth.json"] {
            assert_eq!(
                std::fs::read_to_string(station.join(name)).unwrap(),
                "the station's"
            );
        }
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn private_directories_are_new_and_private() {
        let base = scratch("private");
        let a = create_private(&base, "diflux-sim-").unwrap();
        let b = create_private(&base, "diflux-sim-").unwrap();
        assert_ne!(a, b);
        for dir in [&a, &b] {
            let meta = std::fs::symlink_metadata(dir).unwrap();
            assert!(meta.is_dir());
            assert_eq!(meta.permissions().mode() & 0o777, 0o700);
            assert!(dir.join(MARKER).is_file());
            claim(dir).unwrap();
        }
        std::fs::remove_dir_all(&base).unwrap();
    }
}
