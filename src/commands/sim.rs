//! `difluxd sim`: the simulated instrument, standalone, until Ctrl-C or SIGTERM.

use crate::settings;
use anyhow::Result;
use diflux_sim::SimConfig;
use std::path::Path;

/// Serves the simulator of the configuration's `[sim]` section (defaults without one) in `dir`,
/// or in a new private directory without one.
pub fn run(config: Option<&Path>, dir: Option<&Path>) -> Result<()> {
    let sim = match config {
        Some(path) => settings::load_or_fail(path)?.sim.unwrap_or_default(),
        None => SimConfig::default(),
    };
    let rt = crate::runtime()?;
    rt.block_on(diflux_sim::run_standalone(sim, dir))?;
    Ok(())
}
