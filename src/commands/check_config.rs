//! `difluxd check-config`: every problem of a configuration file, or "ok" with a summary.

use crate::settings;
use anyhow::{Result, bail};
use std::path::Path;

/// Checks the file's values, and that the directories it names exist on this machine;
/// prints a summary when it is usable, and otherwise every problem, each naming its key and
/// line.
pub fn run(path: &Path) -> Result<()> {
    match settings::load_checked(path) {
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
            match &s.http {
                Some(http) if http.is_loopback() => {
                    println!(
                        "  http      metrics and status page at {} (this machine only)",
                        http.listen
                    )
                }
                Some(http) => println!(
                    "  http      metrics and status page at {}: reachable from other machines",
                    http.listen
                ),
                None => println!("  http      off (no [http] section)"),
            }
            #[cfg(feature = "simulator")]
            if s.sim.is_some() {
                println!("  sim       [sim] section present (used by `difluxd sim`)");
            }
            Ok(())
        }
        Err(problems) => {
            eprintln!("{problems}");
            bail!("{} problem(s) in {}", problems.issues.len(), path.display())
        }
    }
}
