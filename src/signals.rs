//! The signals that end `observe` and `run` safely, and SIGHUP, which `run` takes as a
//! request to re-read its configuration.
//!
//! SIGTERM (systemd, `kill`, `timeout`), SIGINT (Ctrl-C) and, for `observe`, SIGHUP (the
//! terminal or ssh session went away) all ask for the same: the observation in progress stops
//! at its next step, the instrument is parked, the observation is recorded as aborted, and
//! the command exits. A signal that comes again while that happens changes nothing: parking
//! is not cut short.

use anyhow::{Context, Result};
use diflux_station::daemon::Requests;
use tokio::signal::unix::{Signal, SignalKind, signal};
use tokio::sync::watch;

/// What SIGHUP asks of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hangup {
    /// Stop, as SIGTERM does (`observe`: nothing else can be meant).
    Stop,
    /// Re-read the configuration between observations (`run`, as daemons do).
    Reload,
}

fn handler(kind: SignalKind, name: &str) -> Result<Signal> {
    signal(kind).with_context(|| format!("cannot handle {name}"))
}

/// Installs the handlers, from here on in place of the signals' default of ending the process
/// at once, and returns the requests they make. Must be called within the runtime.
pub fn listen(hangup: Hangup) -> Result<Requests> {
    let mut term = handler(SignalKind::terminate(), "SIGTERM")?;
    let mut int = handler(SignalKind::interrupt(), "SIGINT")?;
    let mut hup = handler(SignalKind::hangup(), "SIGHUP")?;
    let (stop_tx, stop) = watch::channel(false);
    let (reload_tx, reload) = watch::channel(());
    tokio::spawn(async move {
        loop {
            let name = tokio::select! {
                _ = term.recv() => "SIGTERM",
                _ = int.recv() => "SIGINT",
                _ = hup.recv() => "SIGHUP",
            };
            if name == "SIGHUP" && hangup == Hangup::Reload {
                tracing::info!(
                    "SIGHUP: the configuration is read again once no observation is running"
                );
                reload_tx.send_replace(());
            } else if *stop_tx.borrow() {
                tracing::warn!("{name}: already stopping (parking the instrument first)");
            } else {
                tracing::warn!(
                    "{name}: stopping safely: the observation in progress ends at its next \
                     step, the instrument is parked and the observation recorded as aborted"
                );
                stop_tx.send_replace(true);
            }
        }
    });
    Ok(Requests { stop, reload })
}
