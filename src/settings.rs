//! The daemon's one configuration file, with the sections other crates own (`[devices]`,
//! `[sim]`, `[central]`) parsed by their owners, every problem reported at once.

use anyhow::{Result, bail};
use diflux_central::CentralConfig;
use diflux_config::Config;
use diflux_devices::DevicesConfig;
#[cfg(feature = "simulator")]
use diflux_sim::SimConfig;
use std::path::Path;

/// A configuration with every section parsed.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The daemon's own sections.
    pub config: Config,
    /// `[devices]`, when the file has one.
    pub devices: Option<DevicesConfig>,
    /// `[sim]`, when the file has one.
    #[cfg(feature = "simulator")]
    pub sim: Option<SimConfig>,
    /// `[central]`, when the file has one.
    pub central: Option<CentralConfig>,
}

/// Every problem of a configuration, one line each, naming the key.
pub type Problems = Vec<String>;

fn parse_sections(config: Config, file: &str) -> Result<Settings, Problems> {
    let mut problems = Problems::new();
    let devices = if config.devices.is_empty() {
        None
    } else {
        match DevicesConfig::from_toml_section(config.source_text())
            .and_then(|d| d.validate().map(|()| d))
        {
            Ok(d) => Some(d),
            Err(e) => {
                problems.extend(
                    e.0.iter()
                        .map(|i| format!("{file}: {}: {}", i.path, i.message)),
                );
                None
            }
        }
    };
    #[cfg(feature = "simulator")]
    let sim = match &config.sim {
        None => None,
        Some(table) => match toml::Value::Table(table.clone()).try_into::<SimConfig>() {
            Ok(s) => match s.validate() {
                Ok(()) => Some(s),
                Err(e) => {
                    problems.push(format!("{file}: sim: {e}"));
                    None
                }
            },
            Err(e) => {
                problems.push(format!("{file}: sim: {}", e.to_string().trim_end()));
                None
            }
        },
    };
    let central = match CentralConfig::from_toml_section(config.source_text()) {
        Ok(c) => c,
        Err(issues) => {
            problems.extend(issues.iter().map(|i| format!("{file}: {i}")));
            None
        }
    };
    if problems.is_empty() {
        Ok(Settings {
            config,
            devices,
            #[cfg(feature = "simulator")]
            sim,
            central,
        })
    } else {
        Err(problems)
    }
}

/// Reads and checks the file at `path`; every problem is returned.
pub fn load(path: &Path) -> Result<Settings, Problems> {
    let file = path.display().to_string();
    let config = Config::load(path).map_err(|e| {
        e.errors
            .iter()
            .map(|x| format!("{file}: {x}"))
            .collect::<Problems>()
    })?;
    parse_sections(config, &file)
}

/// The built-in simulated station.
pub fn simulated() -> Settings {
    parse_sections(Config::simulated(), "built-in config/simulated.toml")
        .unwrap_or_else(|p| panic!("the built-in configuration is invalid:\n{}", p.join("\n")))
}

/// Loads `path` or fails with every problem listed.
pub fn load_or_fail(path: &Path) -> Result<Settings> {
    match load(path) {
        Ok(s) => Ok(s),
        Err(problems) => bail!("invalid configuration:\n  {}", problems.join("\n  ")),
    }
}
