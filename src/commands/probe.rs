//! `difluxd probe`: the commissioning check of every configured device.

use crate::settings;
use anyhow::{Context, Result, bail};
use std::path::Path;

/// Probes every device of the configuration's `[devices]`, prints the table, fails if any
/// device fails. It talks to the devices, so it holds the instrument lock as commissioning
/// and is refused while the daemon or `observe` holds it.
pub fn run(path: &Path) -> Result<()> {
    let s = settings::load_or_fail(path)?;
    let devices = s
        .devices
        .with_context(|| format!("{}: no [devices] section", path.display()))?;
    let _lock = super::device::commissioning_lock(&s.config.database.path)?;
    let rt = crate::runtime()?;
    let report = rt
        .block_on(diflux_devices::probe(&devices))
        .with_context(|| format!("cannot probe the devices of {}", path.display()))?;
    crate::output::stdout_text(&report.to_string());
    let failed: Vec<String> = report.failures().map(|r| r.device.clone()).collect();
    if !failed.is_empty() {
        bail!("{} device(s) failed: {}", failed.len(), failed.join(", "));
    }
    Ok(())
}
