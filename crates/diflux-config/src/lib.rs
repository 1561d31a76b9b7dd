//! The station daemon's own sections of its one TOML file, strictly parsed, then checked.
//!
//! The file is parsed once into a [`Document`]; each section has one owner that deserialises
//! it from there. This crate owns the daemon's sections (`[station]`, `[instrument]`,
//! `[schedule]`, ...); `[devices]` belongs to `diflux-devices`, `[sim]` to `diflux-sim` and
//! `[central]` to `diflux-central` and `[http]` to `diflux-web`, which report their own
//! problems in the same form. The binary composes them.
//!
//! Parsing is strict: every table rejects unknown keys and every value has one type, so a
//! typo is an error, never a silently ignored setting. The structural pass (unknown keys,
//! wrong types, missing keys) stops at its first problem; the semantic pass
//! ([`Config::check`]) then reports every value out of range, every bad schedule expression and
//! every inconsistency at once. Each [`Issue`] names the key path and the reason, and the line
//! and column when the key is in the file.
//!
//! Units are part of every key name (`_deg`, `_arcmin`, `_arcsec`, `_nt`, `_s`, `_min`).
//! The reference of every key is `docs/configuration.md`.

mod check;
pub mod defaults;
mod sections;

use std::path::Path;

use diflux_schedule::{DisturbancePolicy, MissedRunPolicy, RetryPolicy, Schedule};
use jiff::SignedDuration;
use jiff::tz::TimeZone;
use serde::de::IgnoredAny;
use serde::{Deserialize, Serialize};

pub use diflux_formats::file_pattern::{FilePattern, PatternError};
pub use diflux_toml::{ConfigError, Document, Issue, Location};
pub use sections::*;

/// The built-in simulated station, as shipped in `config/simulated.toml`.
pub const SIMULATED_TOML: &str = include_str!("../../../config/simulated.toml");

/// Days of earlier observations the station looks back over: the recent nights a new set is
/// judged against, and the longest `plan.scale_interval_days`.
pub const RECENT_DAYS: i64 = 14;

/// The daemon's own sections of the configuration file, and the text they were parsed from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The station's name, code, position and time zone.
    pub station: Station,
    /// The constants of the DI-flux instrument.
    pub instrument: Instrument,
    /// The azimuth mark.
    pub mark: Mark,
    /// The difference between the DI pier and the scalar magnetometer's pier.
    pub pier: Pier,
    /// The station's variometer files.
    pub variometer: Variometer,
    /// Where absolute F comes from.
    pub scalar: Scalar,
    /// When observations run.
    pub schedule: ScheduleConfig,
    /// What one observation consists of.
    pub plan: Plan,
    /// The limits of the quality checks of every reduced set.
    #[serde(default)]
    pub quality: Quality,
    /// The SQLite database.
    #[serde(default)]
    pub database: Database,
    /// The log output.
    #[serde(default)]
    pub logging: Logging,
    /// `[devices]` belongs to `diflux-devices`; it is named here only so that the file may
    /// have it.
    #[serde(default, skip_serializing)]
    devices: Option<IgnoredAny>,
    /// `[sim]` belongs to `diflux-sim`; it is named here only so that the file may have it.
    #[serde(default, skip_serializing)]
    sim: Option<IgnoredAny>,
    /// `[central]` belongs to `diflux-central`; it is named here only so that the file may
    /// have it.
    #[serde(default, skip_serializing)]
    central: Option<IgnoredAny>,
    /// `[http]` belongs to `diflux-web`; it is named here only so that the file may have it.
    #[serde(default, skip_serializing)]
    http: Option<IgnoredAny>,
    /// The text this configuration was parsed from (stored with every observation).
    #[serde(skip)]
    source_text: String,
}

impl Config {
    /// Parses and checks the daemon's own sections of a configuration given as TOML text;
    /// every problem is returned.
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        Config::from_document(&Document::parse(text)?)
    }

    /// Reads the configuration file at `path` and parses and checks its daemon's own
    /// sections; every problem is returned, each naming the file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = diflux_toml::read_file(path)?;
        Config::from_toml(&text).map_err(|e| e.in_file(path))
    }

    /// Parses the daemon's own sections from `document` and checks them; every problem of
    /// their values is returned at once, each located in the document.
    pub fn from_document(document: &Document<'_>) -> Result<Config, ConfigError> {
        Config::parse_and_check(document, false)
    }

    /// Parses and checks the daemon's own sections as [`Config::from_document`] does, and
    /// also checks that the directories they name exist on this machine
    /// ([`Config::check_paths`]); every problem is returned at once.
    pub fn from_document_for_this_machine(document: &Document<'_>) -> Result<Config, ConfigError> {
        Config::parse_and_check(document, true)
    }

    fn parse_and_check(document: &Document<'_>, paths: bool) -> Result<Config, ConfigError> {
        let root = document.root();
        let mut config: Config = root.parse()?;
        config.source_text = document.text().to_string();
        let mut issues = config.check();
        issues.extend(check::removed_polarity(
            document,
            config.instrument.residual_sign,
        ));
        if paths {
            // A path the values already refuse (an empty one) is reported once, as a value.
            for issue in config.check_paths() {
                if !issues.iter().any(|known| known.path == issue.path) {
                    issues.push(issue);
                }
            }
        }
        root.finish(issues)?;
        Ok(config)
    }

    /// Returns the built-in simulated station (`config/simulated.toml`), which needs no file
    /// on disk.
    pub fn simulated() -> Config {
        Config::from_toml(SIMULATED_TOML)
            .unwrap_or_else(|e| panic!("the built-in config/simulated.toml is invalid:\n{e}"))
    }

    /// Returns the TOML text this configuration was parsed from.
    pub fn source_text(&self) -> &str {
        &self.source_text
    }

    /// Writes the daemon's own sections back as TOML, with the defaults filled in.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serialises")
    }

    /// Looks up the station's time zone.
    pub fn time_zone(&self) -> Result<TimeZone, ConfigError> {
        TimeZone::get(&self.station.timezone).map_err(|e| {
            let reason = format!(
                "{:?} is not a known IANA time zone name (like \"Europe/Berlin\"): {e}",
                self.station.timezone
            );
            Issue::new("station.timezone", reason).into()
        })
    }

    /// Builds the observation schedule in the station's time zone.
    pub fn schedule(&self) -> Result<Schedule, ConfigError> {
        let tz = self.time_zone()?;
        Schedule::parse(&self.schedule.times, tz)
            .map_err(|(i, e)| Issue::new(format!("schedule.times[{i}]"), e.to_string()).into())
    }

    /// Returns the rule for retrying a failed attempt.
    pub fn retry_policy(&self) -> RetryPolicy {
        RetryPolicy {
            interval: minutes(self.schedule.retry_interval_min),
            window: minutes(self.schedule.retry_window_min),
            max_attempts: self.schedule.max_attempts,
        }
    }

    /// Returns the rule for runs missed while the daemon was down, and how late a missed run
    /// may still start.
    pub fn missed_policy(&self) -> (MissedRunPolicy, SignedDuration) {
        (
            self.schedule.missed,
            minutes(self.schedule.missed_window_min),
        )
    }

    /// Returns the disturbance rule, and the window before the start that its activity
    /// figure covers.
    pub fn disturbance_policy(&self) -> (DisturbancePolicy, SignedDuration) {
        let d = &self.schedule.disturbance;
        (
            DisturbancePolicy {
                action: d.action,
                threshold_nt: d.threshold_nt,
                postpone_step: minutes(d.postpone_step_min),
                postpone_max: minutes(d.postpone_max_min),
            },
            minutes(d.window_min),
        )
    }
}

fn minutes(m: u32) -> SignedDuration {
    SignedDuration::from_mins(i64::from(m))
}
