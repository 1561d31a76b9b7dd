//! The daemon's one configuration file, composed: the file is parsed once and each section
//! is handed to its owner (`diflux-config` for the daemon's own sections, `diflux-devices`
//! for `[devices]`, `diflux-sim` for `[sim]`, `diflux-central` for `[central]`,
//! `diflux-web` for `[http]`), and every owner's problems are reported together.

use std::path::Path;

use anyhow::{Result, bail};
use diflux_central::CentralConfig;
use diflux_config::Config;
use diflux_devices::DevicesConfig;
#[cfg(feature = "simulator")]
use diflux_sim::SimConfig;
use diflux_toml::{ConfigError, Document, read_file};
use diflux_web::HttpConfig;

/// A configuration with every section parsed and checked.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The daemon's own sections.
    pub config: Config,
    /// The drivers' section, when the file has a `[devices]` with keys in it.
    pub devices: Option<DevicesConfig>,
    /// The simulator's section, when the file has a `[sim]` (empty for every default).
    #[cfg(feature = "simulator")]
    pub sim: Option<SimConfig>,
    /// The network's central store, when the file has a `[central]`.
    pub central: Option<CentralConfig>,
    /// The metrics and status page, when the file has an `[http]` section.
    pub http: Option<HttpConfig>,
}

/// The checks a configuration goes through besides its values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Checks {
    /// The values only: the file may be meant for another machine.
    Values,
    /// The values, and that the directories it names exist on this machine.
    ValuesAndPaths,
}

impl Settings {
    /// Parses `text` once, hands each section to its owner and returns every owner's
    /// problems together.
    fn from_toml(text: &str, checks: Checks) -> Result<Settings, ConfigError> {
        let document = Document::parse(text)?;
        let mut problems = ConfigError::default();
        let config = problems.gather(match checks {
            Checks::Values => Config::from_document(&document),
            Checks::ValuesAndPaths => Config::from_document_for_this_machine(&document),
        });
        // An empty `[devices]` is no devices, as an absent one is.
        let devices = document
            .section(diflux_devices::config::SECTION)
            .filter(|section| !section.is_empty())
            .and_then(|section| problems.gather(DevicesConfig::from_section(&section)));
        #[cfg(feature = "simulator")]
        let sim = document
            .section(diflux_sim::config::SECTION)
            .and_then(|section| problems.gather(SimConfig::from_section(&section)));
        // A file with a [sim] section describes a simulated station: its simulator serves the
        // devices as the [devices] section describes them.
        #[cfg(feature = "simulator")]
        let sim = match (sim, &devices) {
            (Some(sim), Some(devices)) => problems.gather(
                diflux_station::simulated::serving_station_devices(sim, devices),
            ),
            (sim, _) => sim,
        };
        let central = document
            .section(diflux_central::SECTION)
            .and_then(|section| problems.gather(CentralConfig::from_section(&section)));
        let http = document
            .section(diflux_web::config::SECTION)
            .and_then(|section| problems.gather(HttpConfig::from_section(&section)));
        match config {
            Some(config) if problems.is_empty() => Ok(Settings {
                config,
                devices,
                #[cfg(feature = "simulator")]
                sim,
                central,
                http,
            }),
            _ => Err(problems),
        }
    }
}

fn read(path: &Path, checks: Checks) -> Result<Settings, ConfigError> {
    let text = read_file(path)?;
    Settings::from_toml(&text, checks).map_err(|e| e.in_file(path))
}

/// Reads and checks the file at `path`; every problem is returned, each naming the file.
pub fn load(path: &Path) -> Result<Settings, ConfigError> {
    read(path, Checks::Values)
}

/// Reads and checks the file at `path` as [`load`] does, and also that the directories it
/// names exist on this machine: what `difluxd check-config` reports.
pub fn load_checked(path: &Path) -> Result<Settings, ConfigError> {
    read(path, Checks::ValuesAndPaths)
}

/// Returns the built-in simulated station.
pub fn simulated() -> Settings {
    Settings::from_toml(diflux_config::SIMULATED_TOML, Checks::Values).unwrap_or_else(|e| {
        panic!("the built-in configuration config/simulated.toml is invalid:\n{e}")
    })
}

/// Loads `path`, or fails with every problem listed.
pub fn load_or_fail(path: &Path) -> Result<Settings> {
    match load(path) {
        Ok(settings) => Ok(settings),
        Err(problems) => bail!(
            "invalid configuration:\n  {}",
            problems.to_string().replace('\n', "\n  ")
        ),
    }
}
