//! `difluxd check-config`: every problem of a configuration file, or "ok".

use crate::settings;
use anyhow::{Result, bail};
use std::path::Path;

/// Checks the file; prints a summary when it is usable.
pub fn run(path: &Path) -> Result<()> {
    match settings::load(path) {
        Ok(s) => {
            let c = &s.config;
            println!("{}: ok", path.display());
            println!(
                "  station   {} ({}), time zone {}",
                c.station.name, c.station.iaga_code, c.station.timezone
            );
            println!("  schedule  {}", c.schedule.times.join(", "));
            println!("  database  {}", c.database.path.display());
            println!(
                "  devices   {}",
                if s.devices.is_some() {
                    "configured"
                } else {
                    "none ([devices] missing)"
                }
            );
            #[cfg(feature = "simulator")]
            if s.sim.is_some() {
                println!("  sim       [sim] section present (used by `difluxd sim`)");
            }
            Ok(())
        }
        Err(problems) => {
            for p in &problems {
                eprintln!("{p}");
            }
            bail!("{} problem(s) in {}", problems.len(), path.display())
        }
    }
}
