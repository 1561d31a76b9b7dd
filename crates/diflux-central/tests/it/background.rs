//! The daemon's sync after an observation never holds the daemon up: it runs in a task of its
//! own, one at a time, and a central store that does not answer, or refuses the link, ends it
//! with a logged failure instead of an error passed on. No PostgreSQL server is needed.

use std::os::unix::fs::PermissionsExt;

use diflux_central::{BackgroundSync, CentralConfig, TlsMode};
use diflux_store::Store;

fn config(port: u16, dir: &std::path::Path, timeout_s: f64) -> CentralConfig {
    let password_file = dir.join("password");
    std::fs::write(&password_file, "pw\n").unwrap();
    std::fs::set_permissions(&password_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    CentralConfig {
        host: "127.0.0.1".into(),
        port,
        dbname: "diflux".into(),
        role: "station_sim".into(),
        password_file,
        tls: TlsMode::Disable,
        ca_file: None,
        batch_size: 10,
        timeout_s,
    }
}

#[tokio::test]
async fn a_server_that_never_answers_is_given_up_after_the_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("station.sqlite"))
        .await
        .unwrap();
    // Accepts connections and never says a word.
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let held = tokio::spawn(async move {
        let mut open = Vec::new();
        while let Ok((socket, _)) = listener.accept().await {
            open.push(socket);
        }
    });
    let background = BackgroundSync::new(config(port, dir.path(), 0.5), store, "SIM");
    let first = background.start().expect("a sync starts");
    assert!(
        background.start().is_none(),
        "a second sync does not start while the first runs"
    );
    assert_eq!(first.await.unwrap(), None, "given up, not failed");
    // Once it has ended the next one starts.
    let next = background.start().expect("the next sync starts");
    assert_eq!(next.await.unwrap(), None);
    held.abort();
}

#[tokio::test]
async fn a_refused_link_and_a_missing_password_file_are_logged_not_passed_on() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("station.sqlite"))
        .await
        .unwrap();
    // A port nothing listens on.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let background = BackgroundSync::new(config(port, dir.path(), 30.0), store.clone(), "SIM");
    assert_eq!(background.start().unwrap().await.unwrap(), None);
    let mut no_password = config(port, dir.path(), 30.0);
    no_password.password_file = dir.path().join("missing");
    let background = BackgroundSync::new(no_password, store, "SIM");
    assert_eq!(background.start().unwrap().await.unwrap(), None);
}
