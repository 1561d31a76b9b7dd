//! What the tests of the central store share (cargo feature `testing`): the throwaway
//! PostgreSQL server `scripts/test.sh` starts, a fresh database on it per test, station roles
//! with their password files, and a TCP relay that can stall or cut the link to the server.
//!
//! [`assert_same`] checks that the central store holds a station's database exactly.
//!
//! The server is named by `DIFLUX_POSTGRES_URL` (its superuser's URL) and its certificate
//! authority by `DIFLUX_POSTGRES_CA`. Without the URL a test that needs the server fails,
//! saying so; with `DIFLUX_SKIP_POSTGRES=1` it is skipped, saying that too.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};

use sqlx::postgres::PgConnectOptions;
use sqlx::{AssertSqlSafe, Connection, PgConnection};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use diflux_store::Store;

use crate::{Central, CentralAttempt, CentralConfig, CentralObservation, TlsMode};

/// The test server's superuser URL; `None` (after saying so) when the run skips PostgreSQL.
pub fn server_url() -> Option<String> {
    if let Ok(url) = std::env::var("DIFLUX_POSTGRES_URL") {
        return Some(url);
    }
    if std::env::var_os("DIFLUX_SKIP_POSTGRES").is_some_and(|v| v == "1") {
        eprintln!("PostgreSQL checks skipped (DIFLUX_SKIP_POSTGRES=1)");
        return None;
    }
    panic!(
        "no PostgreSQL server for the central store's tests: run scripts/test.sh, which starts \
         one, or set DIFLUX_POSTGRES_URL to a throwaway server's superuser URL \
         (DIFLUX_SKIP_POSTGRES=1 skips these checks)"
    );
}

/// The certificate authority of the test server, when `scripts/test.sh` made one.
pub fn server_ca() -> Option<PathBuf> {
    std::env::var_os("DIFLUX_POSTGRES_CA").map(PathBuf::from)
}

/// A database of its own on the test server, migrated, with the superuser's connection.
#[derive(Debug)]
pub struct TestDatabase {
    /// The superuser's connection to it.
    pub admin: Central,
    /// Its name.
    pub name: String,
    /// The server's host.
    pub host: String,
    /// The server's port.
    pub port: u16,
}

static NEXT: AtomicU16 = AtomicU16::new(0);

/// Creates a fresh database named after `test` on the server at `url` and applies the
/// central store's migrations to it.
pub async fn fresh_database(url: &str, test: &str) -> TestDatabase {
    let base = PgConnectOptions::from_str(url).expect("DIFLUX_POSTGRES_URL is a PostgreSQL URL");
    let name = format!(
        "t_{}_{}_{}",
        test,
        std::process::id(),
        NEXT.fetch_add(1, Ordering::SeqCst)
    );
    let mut conn = PgConnection::connect_with(&base)
        .await
        .expect("the test server answers");
    sqlx::query(AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&mut conn)
        .await
        .expect("a test database can be created");
    conn.close().await.ok();
    let admin = Central::connect(base.clone().database(&name), url)
        .await
        .expect("the test database accepts the superuser");
    admin.migrate().await.expect("the migrations apply");
    TestDatabase {
        admin,
        name,
        host: base.get_host().to_string(),
        port: base.get_port(),
    }
}

impl TestDatabase {
    /// Registers station `code` with a role of its own and writes the role's password into a
    /// private file in `dir`; returns the `[central]` section a station would have, without
    /// TLS, towards the server (or towards `port` when given, e.g. a relay's).
    pub async fn station(&self, code: &str, dir: &Path) -> CentralConfig {
        self.register(code, false, dir).await
    }

    /// Registers station `code` as [`TestDatabase::station`] does, for simulations when
    /// `simulated`.
    pub async fn register(&self, code: &str, simulated: bool, dir: &Path) -> CentralConfig {
        let role = format!("{}_{}", self.name, code.to_lowercase());
        let password = format!("pw-{role}");
        self.admin
            .create_station(code, Some("Test station"), &role, &password, simulated)
            .await
            .expect("the station is registered");
        self.config_for(&role, &password, dir)
    }

    /// The `[central]` section of role `role` with `password`, its password file in `dir`.
    pub fn config_for(&self, role: &str, password: &str, dir: &Path) -> CentralConfig {
        use std::os::unix::fs::PermissionsExt;
        let password_file = dir.join(format!("{role}.password"));
        std::fs::write(&password_file, format!("{password}\n")).unwrap();
        std::fs::set_permissions(&password_file, std::fs::Permissions::from_mode(0o600)).unwrap();
        CentralConfig {
            host: self.host.clone(),
            port: self.port,
            dbname: self.name.clone(),
            role: role.to_string(),
            password_file,
            tls: TlsMode::Disable,
            ca_file: None,
            batch_size: crate::DEFAULT_BATCH_SIZE,
            timeout_s: 30.0,
        }
    }
}

/// A TCP relay on 127.0.0.1 in front of a server, counting the bytes clients send; it can
/// stall the link (stop relaying, keeping the connections open) or cut it (close every
/// connection, refuse new ones) once the clients have sent a given number of bytes.
#[derive(Debug)]
pub struct Relay {
    /// The port clients connect to.
    pub port: u16,
    state: Arc<RelayState>,
}

#[derive(Debug)]
struct RelayState {
    sent: AtomicU64,
    /// Client bytes after which the link fails (`u64::MAX`: never).
    limit: AtomicU64,
    /// Whether reaching the limit cuts (else stalls).
    cut: AtomicBool,
    failed: AtomicBool,
    /// Milliseconds each chunk a client sends waits before it is relayed (a slow link).
    delay_ms: AtomicU64,
}

impl Relay {
    /// Starts a relay to `target_port` of 127.0.0.1.
    pub async fn start(target_port: u16) -> Relay {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = listener.local_addr().unwrap().port();
        let state = Arc::new(RelayState {
            sent: AtomicU64::new(0),
            limit: AtomicU64::new(u64::MAX),
            cut: AtomicBool::new(true),
            failed: AtomicBool::new(false),
            delay_ms: AtomicU64::new(0),
        });
        let shared = state.clone();
        tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                let state = shared.clone();
                if state.failed.load(Ordering::SeqCst) && state.cut.load(Ordering::SeqCst) {
                    drop(client);
                    continue;
                }
                tokio::spawn(async move {
                    if let Ok(server) = TcpStream::connect(("127.0.0.1", target_port)).await {
                        relay_connection(client, server, state).await;
                    }
                });
            }
        });
        Relay { port, state }
    }

    /// Bytes the clients have sent through the relay so far.
    pub fn bytes_sent(&self) -> u64 {
        self.state.sent.load(Ordering::SeqCst)
    }

    /// Cuts the link once the clients have sent `bytes` in all from now on.
    pub fn cut_after(&self, bytes: u64) {
        self.fail_after(bytes, true);
    }

    /// Stalls the link once the clients have sent `bytes` in all from now on.
    pub fn stall_after(&self, bytes: u64) {
        self.fail_after(bytes, false);
    }

    fn fail_after(&self, bytes: u64, cut: bool) {
        self.state.cut.store(cut, Ordering::SeqCst);
        self.state.failed.store(false, Ordering::SeqCst);
        self.state
            .limit
            .store(self.bytes_sent().saturating_add(bytes), Ordering::SeqCst);
    }

    /// Makes every chunk a client sends wait `delay` before it is relayed, as on a slow link.
    pub fn slow_down(&self, delay: std::time::Duration) {
        self.state
            .delay_ms
            .store(delay.as_millis() as u64, Ordering::SeqCst);
    }

    /// Whether the link has failed (cut or stalled).
    pub fn has_failed(&self) -> bool {
        self.state.failed.load(Ordering::SeqCst)
    }

    /// Relays again, without a limit, for new connections.
    pub fn heal(&self) {
        self.state.limit.store(u64::MAX, Ordering::SeqCst);
        self.state.failed.store(false, Ordering::SeqCst);
    }
}

async fn relay_connection(client: TcpStream, server: TcpStream, state: Arc<RelayState>) {
    let (mut client_read, mut client_write) = client.into_split();
    let (mut server_read, mut server_write) = server.into_split();
    let upstream_state = state.clone();
    let upstream = async move {
        let mut buf = vec![0u8; 8192];
        loop {
            let n = match client_read.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            };
            let state = &upstream_state;
            let delay = state.delay_ms.load(Ordering::SeqCst);
            if delay > 0 {
                tokio::time::sleep(std::time::Duration::from_millis(delay)).await;
            }
            let before = state.sent.fetch_add(n as u64, Ordering::SeqCst);
            let limit = state.limit.load(Ordering::SeqCst);
            let allowed = limit.saturating_sub(before).min(n as u64) as usize;
            if server_write.write_all(&buf[..allowed]).await.is_err() {
                return;
            }
            if allowed < n {
                state.failed.store(true, Ordering::SeqCst);
                // A stall keeps both connections open and relays nothing more; a cut ends
                // them here.
                if !state.cut.load(Ordering::SeqCst) {
                    std::future::pending::<()>().await;
                }
                return;
            }
        }
    };
    let downstream = async move {
        let mut buf = vec![0u8; 8192];
        loop {
            let n = match server_read.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            };
            if state.failed.load(Ordering::SeqCst) && !state.cut.load(Ordering::SeqCst) {
                std::future::pending::<()>().await;
            }
            if client_write.write_all(&buf[..n]).await.is_err() {
                return;
            }
        }
    };
    // Whichever direction ends first ends the connection.
    tokio::select! {
        _ = upstream => {}
        _ = downstream => {}
    }
}

/// Checks that the central store holds every ended observation and every attempt of the
/// station database `store` once, with the same values, and nothing else of `station`.
pub async fn assert_same(store: &Store, central: &Central, station: &str) {
    let keys = store.observation_keys().await.unwrap();
    let result_uuids: std::collections::HashMap<i64, uuid::Uuid> = store
        .result_keys()
        .await
        .unwrap()
        .iter()
        .map(|k| (k.id, k.uuid.parse().unwrap()))
        .collect();
    let mut expected = Vec::new();
    for key in keys
        .iter()
        .filter(|k| k.status != diflux_store::Status::Running)
    {
        let record = store.observation(key.id).await.unwrap().unwrap();
        let mine = CentralObservation::from_station(key, &record, &result_uuids).unwrap();
        let theirs = central.observation(station, mine.uuid).await.unwrap();
        assert_eq!(theirs.as_ref(), Some(&mine), "observation {}", key.uuid);
        expected.push(mine);
    }
    let held = central.observation_uuids(station).await.unwrap();
    assert_eq!(
        held,
        expected.iter().map(|o| o.uuid).collect::<Vec<_>>(),
        "the ended observations, each once, oldest first"
    );
    let attempts: Vec<CentralAttempt> = store
        .attempt_keys()
        .await
        .unwrap()
        .iter()
        .map(|k| CentralAttempt::from_station(k).unwrap())
        .collect();
    assert_eq!(central.attempts(station).await.unwrap(), attempts);
    let counts = central.row_counts(station).await.unwrap();
    let sets: usize = expected.iter().map(|o| o.sets.len()).sum();
    let readings: usize = expected
        .iter()
        .flat_map(|o| &o.sets)
        .map(|s| s.readings.len())
        .sum();
    let results: usize = expected
        .iter()
        .flat_map(|o| &o.sets)
        .map(|s| s.results.len())
        .sum();
    assert_eq!(
        (
            counts.observations,
            counts.sets,
            counts.readings,
            counts.results,
            counts.attempts
        ),
        (
            expected.len() as i64,
            sets as i64,
            readings as i64,
            results as i64,
            attempts.len() as i64
        )
    );
}
