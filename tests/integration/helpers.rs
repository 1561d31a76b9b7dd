//! Running the binary and reading its output.

use diflux_store::{ObservationSummary, Store};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `difluxd` with `args`, feeding `stdin` if given.
pub fn difluxd(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_difluxd"))
        .args(args)
        .current_dir(root())
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("difluxd starts");
    if let Some(text) = stdin {
        child
            .stdin
            .take()
            .unwrap()
            .write_all(text.as_bytes())
            .unwrap();
    }
    child.wait_with_output().expect("difluxd finishes")
}

/// Standard output as text, asserting success.
pub fn success(out: &Output) -> String {
    assert!(
        out.status.success(),
        "difluxd failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// Standard error as text, asserting failure with nothing on standard output.
pub fn failure(out: &Output) -> String {
    assert!(!out.status.success(), "difluxd unexpectedly succeeded");
    assert!(
        out.stdout.is_empty(),
        "output on failure: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stderr.clone()).unwrap()
}

/// An empty scratch directory `NAME` of the test group `GROUP` in the build directory.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A single-threaded runtime for the tests' own database work.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// The observations stored in `db`, oldest first; none while it does not exist or cannot be
/// read yet (a process is creating it).
pub fn observations(db: &Path) -> Vec<ObservationSummary> {
    if !db.exists() {
        return Vec::new();
    }
    runtime().block_on(async {
        let Ok(store) = Store::open_read_only(db).await else {
            return Vec::new();
        };
        let from = jiff::Timestamp::from_second(0).unwrap();
        let to = jiff::Timestamp::from_second(4_000_000_000).unwrap();
        store
            .observations_between(from, to)
            .await
            .unwrap_or_default()
    })
}

/// SIGHUP: the terminal or session went away (or `systemctl reload`).
pub const SIGHUP: i32 = 1;
/// SIGINT: Ctrl-C.
pub const SIGINT: i32 = 2;
/// SIGTERM: `kill`, `timeout`, `systemctl stop`.
pub const SIGTERM: i32 = 15;

unsafe extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// Sends `signal` to the running `child`.
pub fn send_signal(child: &Child, signal: i32) {
    // SAFETY: plain kill(2) on our own child's pid, which has not been waited for yet.
    let r = unsafe { libc_kill(child.id() as i32, signal) };
    assert_eq!(r, 0, "kill({}, {signal}) failed", child.id());
}

/// Waits for `child` to exit, at most `limit`.
pub fn exit_within(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            t0.elapsed() < limit,
            "{what}: still running after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits until `done` holds for the observations in `db`, at most `limit`; `log` is shown
/// when it never does.
pub fn wait_for_observations(
    db: &Path,
    what: &str,
    limit: Duration,
    log: &Path,
    done: impl Fn(&[ObservationSummary]) -> bool,
) -> Vec<ObservationSummary> {
    let t0 = Instant::now();
    loop {
        let o = observations(db);
        if done(&o) {
            return o;
        }
        if t0.elapsed() > limit {
            let log = std::fs::read_to_string(log).unwrap_or_default();
            let states: Vec<_> = o.iter().map(|x| x.status).collect();
            panic!("timed out waiting for {what}: {states:?}\n{log}");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}
