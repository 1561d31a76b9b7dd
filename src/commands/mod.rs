//! One module per subcommand, and the connection to the instrument that `observe` and `run`
//! share.

use crate::settings::Settings;
use anyhow::{Context, Result};
use diflux_devices::Devices;
use diflux_devices::config::Resolved;

pub mod central;
pub mod check_blv;
pub mod check_config;
pub mod device;
pub mod export;
pub mod import_magpy;
pub mod network;
pub mod observe;
pub mod paper;
pub mod plot;
pub mod probe;
pub mod reduce;
pub mod report;
pub mod reprocess;
pub mod run;
#[cfg(feature = "simulator")]
pub mod sim;
pub mod status;
pub mod sync;

/// Connects the drivers of the configuration's `[devices]` section and returns them with the
/// resolved configuration they were built from (whose fluxgate profile the station needs).
pub fn connect_devices(settings: &Settings) -> Result<(Devices, Resolved)> {
    let config = settings
        .devices
        .as_ref()
        .context("the configuration has no [devices] section")?;
    let resolved = config.resolve().context("cannot connect to the devices")?;
    let devices = diflux_devices::connect(config).context("cannot connect to the devices")?;
    Ok((devices, resolved))
}
