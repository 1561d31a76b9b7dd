//! `difluxd status`: the daemon's state, the last observation and the next scheduled one,
//! and what keeps the station from storing: another process holding the instrument, writes
//! waiting in the journal because the database refused them. It only reads: the database is
//! opened read-only and the instrument lock is looked at, never taken.

use crate::settings;
use anyhow::{Context, Result};
use diflux_station::StationError;
use diflux_store::{DaemonState, InstrumentLock, Journal, LockState, Store};
use jiff::{SignedDuration, Timestamp};
use std::path::{Path, PathBuf};

/// How long the daemon may be silent in the database before `status` says so (it writes a
/// heartbeat every 15 s).
const MAX_SILENCE: SignedDuration = SignedDuration::from_secs(90);

/// Prints the status from the configuration's database.
pub fn run(path: &Path, db: Option<PathBuf>) -> Result<()> {
    let settings = settings::load_or_fail(path)?;
    let db = db.unwrap_or_else(|| settings.config.database.path.clone());
    let lock = InstrumentLock::state_of(&db)?;
    if !db.exists() {
        // The daemon creates the database with its first observation.
        println!("database   none yet at {}", db.display());
        print_daemon(&lock, None, Timestamp::now());
        println!("last       no observation stored yet");
        print_journal(&db)?;
        return print_next(&settings, Timestamp::now());
    }
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let store = Store::open_read_only(&db).await?;
        let now = Timestamp::now();
        print_daemon(&lock, store.daemon_state().await?.as_ref(), now);
        match store.last_observation().await? {
            Some(o) => println!(
                "last       observation {} started {}: {}{}",
                o.id,
                o.started_at,
                o.status.as_str(),
                o.reason.map(|r| format!(" ({r})")).unwrap_or_default()
            ),
            None => println!("last       no observation yet"),
        }
        if let Some(r) = store.last_good_result().await? {
            println!(
                "baseline   {} from observation {}",
                describe(&r.result.baselines),
                r.observation_id
            );
        }
        store.close().await;
        print_journal(&db)?;
        print_next(&settings, now)
    })
}

/// Prints who holds the instrument and what the daemon last wrote about itself. The lock
/// says whether a process is alive; the heartbeat in the database, whether it can still
/// write there.
fn print_daemon(lock: &LockState, state: Option<&DaemonState>, now: Timestamp) {
    match lock {
        LockState::Held(Some(holder)) => println!("instrument held by {holder}"),
        LockState::Held(None) => {
            println!("instrument held by a process that left no record of itself")
        }
        LockState::Free => println!("instrument free"),
    }
    let held = matches!(lock, LockState::Held(_));
    match state {
        Some(s) if held && s.is_alive(now, MAX_SILENCE) => {
            println!(
                "daemon     {} (pid {}, version {}, since {})",
                s.state, s.pid, s.software_version, s.started_at
            );
            if let Some(d) = &s.detail {
                println!("           {d}");
            }
            println!("           last sign of life {}", s.heartbeat_at);
        }
        Some(s) if held => println!(
            "daemon     running, but its last sign of life in the database is {} ({}): the \
             database is locked by another program or its disk is full (see the daemon's log)",
            s.heartbeat_at, s.state
        ),
        Some(s) => println!(
            "daemon     not running (last state {} at {})",
            s.state, s.heartbeat_at
        ),
        None => println!("daemon     never ran with this database"),
    }
}

/// Prints the writes waiting in the journal, if any: observations the database refused,
/// which the daemon stores at its next chance.
fn print_journal(db: &Path) -> Result<()> {
    let journal = Journal::beside(db);
    let pending = journal
        .pending()
        .with_context(|| format!("cannot read the journal {}", journal.dir().display()))?;
    if !pending.is_empty() {
        println!(
            "journal    {} write(s) waiting in {} for the database:",
            pending.len(),
            journal.dir().display()
        );
        for kept in &pending {
            println!("           {}", kept.describe());
        }
    }
    Ok(())
}

/// The next scheduled observation after `now`.
fn print_next(settings: &settings::Settings, now: Timestamp) -> Result<()> {
    let schedule = settings.config.schedule().map_err(StationError::Schedule)?;
    match schedule.next_after(now) {
        Some(t) => println!(
            "next       {} ({} local)",
            t,
            schedule.time_zone().to_datetime(t)
        ),
        None => println!("next       the schedule never fires"),
    }
    Ok(())
}

fn describe(b: &diflux_store::Baselines) -> String {
    match *b {
        diflux_store::Baselines::Hez { h_nt, d_rad, z_nt } => format!(
            "N0 {h_nt:.2} nT, D0 {:.3}′, Z0 {z_nt:.2} nT",
            d_rad.to_degrees() * 60.0
        ),
        diflux_store::Baselines::Xyz { x_nt, y_nt, z_nt } => {
            format!("X0 {x_nt:.2} nT, Y0 {y_nt:.2} nT, Z0 {z_nt:.2} nT")
        }
    }
}
