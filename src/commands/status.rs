//! `difluxd status`: the daemon's state, the last observation and the next scheduled one.

use crate::settings;
use anyhow::Result;
use diflux_station::StationError;
use diflux_store::Store;
use jiff::{SignedDuration, Timestamp};
use std::path::{Path, PathBuf};

/// Prints the status from the configuration's database.
pub fn run(path: &Path, db: Option<PathBuf>) -> Result<()> {
    let settings = settings::load_or_fail(path)?;
    let db = db.unwrap_or_else(|| settings.config.database.path.clone());
    if !db.exists() {
        // The daemon creates the database with its first observation.
        println!("database   none yet at {}", db.display());
        println!("daemon     never ran with this database");
        println!("last       no observation stored yet");
        return print_next(&settings, Timestamp::now());
    }
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let store = Store::open_read_only(&db).await?;
        let now = Timestamp::now();
        match store.daemon_state().await? {
            Some(s) if s.is_alive(now, SignedDuration::from_secs(90)) => {
                println!(
                    "daemon     {} (pid {}, version {}, since {})",
                    s.state, s.pid, s.software_version, s.started_at
                );
                if let Some(d) = &s.detail {
                    println!("           {d}");
                }
                println!("           last sign of life {}", s.heartbeat_at);
            }
            Some(s) => println!(
                "daemon     not running (last state {} at {})",
                s.state, s.heartbeat_at
            ),
            None => println!("daemon     never ran with this database"),
        }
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
        print_next(&settings, now)
    })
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
