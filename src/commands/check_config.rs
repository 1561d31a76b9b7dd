//! `difluxd check-config`: every problem of a configuration file, or "ok" with a summary.

use crate::output::{errln, outln};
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
            outln!("{}: ok", path.display());
            outln!(
                "  station   {} ({}), time zone {}",
                c.station.name,
                c.station.iaga_code,
                c.station.timezone
            );
            outln!("  schedule  {}", c.schedule.times.join(", "));
            outln!("  database  {}", c.database.path.display());
            outln!(
                "  devices   {}",
                if s.devices.is_some() {
                    "configured"
                } else {
                    "none ([devices] missing)"
                }
            );
            if let Some(central) = &s.central {
                outln!(
                    "  central   {}:{} as {}",
                    central.host,
                    central.port,
                    central.role
                );
            }
            match &s.http {
                Some(http) if http.is_loopback() => {
                    outln!(
                        "  http      metrics and status page at {} (this machine only)",
                        http.listen
                    )
                }
                Some(http) => outln!(
                    "  http      metrics and status page at {}: reachable from other machines",
                    http.listen
                ),
                None => outln!("  http      off (no [http] section)"),
            }
            #[cfg(feature = "simulator")]
            if s.sim.is_some() {
                outln!("  sim       [sim] section present (used by `difluxd sim`)");
            }
            Ok(())
        }
        Err(problems) => {
            errln!("{problems}");
            bail!("{} problem(s) in {}", problems.issues.len(), path.display())
        }
    }
}
