//! The station daemon's configuration: one TOML file, strictly parsed, then checked.
//!
//! Parsing is strict: every table rejects unknown keys and every value has one type, so a
//! typo is an error, never a silently ignored setting. The structural pass (TOML syntax,
//! unknown keys, wrong types, missing keys) stops at its first problem; the semantic pass
//! ([`Config::check`]) then reports every value out of range, every bad schedule expression and
//! every inconsistency at once. Each [`ConfigError`] names the key path and the reason, and the
//! line and column when the key is in the file.
//!
//! Two sections belong to other crates and are kept here as raw TOML tables: `[devices]`
//! (deserialised by the device drivers' own configuration type) and `[sim]` (by the
//! simulator's). They are carried verbatim, so their owners report their own errors.
//!
//! Units are part of every key name (`_deg`, `_arcmin`, `_arcsec`, `_nt`, `_s`, `_min`).
//! The reference of every key is `docs/configuration.md`.

mod error;

use std::path::{Path, PathBuf};

use diflux_schedule::{
    CronExpr, DisturbanceAction, DisturbancePolicy, MissedRunPolicy, RetryPolicy, Schedule,
};
use jiff::SignedDuration;
use jiff::tz::TimeZone;
use serde::{Deserialize, Serialize};

pub use diflux_formats::file_pattern::{FilePattern, PatternError};
pub use error::{ConfigError, ConfigErrors};

/// The built-in simulated station, as shipped in `config/simulated.toml`.
pub const SIMULATED_TOML: &str = include_str!("../../../config/simulated.toml");

/// The whole daemon configuration (one TOML file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Station metadata.
    pub station: Station,
    /// Constants of the DI-flux instrument.
    pub instrument: Instrument,
    /// The azimuth mark.
    pub mark: Mark,
    /// Difference between the DI pier and the scalar magnetometer's pier.
    pub pier: Pier,
    /// The station's variometer files.
    pub variometer: Variometer,
    /// Where absolute F comes from.
    pub scalar: Scalar,
    /// When observations run.
    pub schedule: ScheduleConfig,
    /// What one observation consists of.
    pub plan: Plan,
    /// Limits of the quality checks of every reduced set.
    #[serde(default)]
    pub quality: Quality,
    /// The SQLite database.
    #[serde(default)]
    pub database: Database,
    /// Log output.
    #[serde(default)]
    pub logging: Logging,
    /// Device drivers' section, kept raw: deserialised by the drivers' own configuration type.
    #[serde(default)]
    pub devices: toml::Table,
    /// Simulator's section, kept raw: deserialised by the simulator's own configuration type.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim: Option<toml::Table>,
    /// The text this configuration was parsed from (stored with every observation).
    #[serde(skip)]
    source_text: String,
}

/// Station metadata (also written into exported files).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Station {
    /// Station name as in IAGA-2002 headers (at most 45 characters).
    pub name: String,
    /// Three-letter IAGA code, upper case.
    pub iaga_code: String,
    /// Geodetic latitude, degrees north.
    pub latitude_deg: f64,
    /// Geodetic longitude, degrees east.
    pub longitude_deg: f64,
    /// Elevation above sea level, metres.
    pub elevation_m: f64,
    /// IANA time zone of the station; schedule times are local times in this zone.
    pub timezone: String,
}

/// Constants of the DI-flux instrument.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instrument {
    /// Largest |residual| (nT) the fluxgate electronics measure linearly; beyond it, re-point.
    pub fluxgate_linear_range_nt: f64,
    /// Sign of the fluxgate output for a field along the sensor's positive axis: +1 or −1,
    /// fixed by how the probe is wired and mounted. The only sign applied to the readings.
    pub residual_sign: i64,
    /// Wait after a move to a D or I position before the fluxgate reading, seconds.
    #[serde(default = "defaults::settle_time_s")]
    pub settle_time_s: f64,
    /// Largest acceptable tilt of the vertical axis, arcseconds.
    pub max_tilt_arcsec: f64,
    /// Half-width of the band around the predicted null within which a stop is accepted,
    /// arcminutes.
    #[serde(default = "defaults::stop_band_arcmin")]
    pub stop_band_arcmin: f64,
    /// Scale value of the fluxgate (output per nT along its axis), assumed for sets without
    /// scale readings: 1, or the value of a calibration.
    #[serde(default = "defaults::fluxgate_scale")]
    pub fluxgate_scale: f64,
}

/// The azimuth mark and how it is found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mark {
    /// True (geographic) azimuth of the mark from the DI pier, degrees clockwise from north.
    pub azimuth_deg: f64,
    /// Total width of the laser scan across the mark, arcminutes.
    #[serde(default = "defaults::scan_width_arcmin")]
    pub scan_width_arcmin: f64,
    /// Number of laser readings across the scan.
    #[serde(default = "defaults::scan_steps")]
    pub scan_steps: u32,
    /// Total width of the fine scan around the expected reading, arcminutes; the wide scan
    /// (`scan_width_arcmin`) follows only when it shows no peak.
    #[serde(default = "defaults::fine_scan_width_arcmin")]
    pub fine_scan_width_arcmin: f64,
    /// Number of laser readings across the fine scan.
    #[serde(default = "defaults::fine_scan_steps")]
    pub fine_scan_steps: u32,
    /// Wait after each mark-scan move before the laser reading, seconds (the laser needs only
    /// the pointing still, not the fluxgate's `instrument.settle_time_s`).
    #[serde(default = "defaults::mark_settle_time_s")]
    pub settle_time_s: f64,
    /// Raw azimuth circle reading (degrees) at which the upright line of sight points at the
    /// mark, as found at installation; used for the very first night, later nights scan
    /// around the last night's mark reading.
    #[serde(default)]
    pub expected_circle_deg: Option<f64>,
}

/// The pier difference: F at the DI pier = F from the scalar magnetometer + `delta_f_nt`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pier {
    /// ΔF, nT, added to the scalar magnetometer's F (never to stored raw values).
    pub delta_f_nt: f64,
}

/// Orientation of the variometer's three components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Orientation {
    /// H (magnetic north), E (magnetic east), Z (down).
    #[serde(rename = "HEZ")]
    Hez,
    /// X (geographic north), Y (geographic east), Z (down).
    #[serde(rename = "XYZ")]
    Xyz,
}

/// Sampling interval of an IAGA-2002 data file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cadence {
    /// One value per second (`.sec` files).
    Second,
    /// One value per minute (`.min` files).
    Minute,
}

impl Cadence {
    /// The conventional IAGA-2002 daily file name pattern for this cadence.
    pub fn default_pattern(self) -> &'static str {
        match self {
            Cadence::Second => "{iaga}%Y%m%dvsec.sec",
            Cadence::Minute => "{iaga}%Y%m%dvmin.min",
        }
    }

    /// The sampling interval.
    pub fn interval(self) -> SignedDuration {
        match self {
            Cadence::Second => SignedDuration::from_secs(1),
            Cadence::Minute => SignedDuration::from_mins(1),
        }
    }
}

/// The station's variometer, read from daily IAGA-2002 files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variometer {
    /// Directory holding the daily files.
    pub directory: PathBuf,
    /// Component orientation of the sensor.
    pub orientation: Orientation,
    /// File name pattern (see [`FilePattern`]); default from the cadence.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file_pattern: Option<String>,
    /// Sampling interval of the files.
    pub cadence: Cadence,
    /// The newest sample may be at most this old when an observation starts, seconds.
    #[serde(default = "defaults::max_staleness_s")]
    pub max_staleness_s: f64,
}

impl Variometer {
    /// The file name pattern in force (configured, or the cadence's default).
    pub fn pattern(&self) -> Result<FilePattern, PatternError> {
        FilePattern::parse(
            self.file_pattern
                .as_deref()
                .unwrap_or(self.cadence.default_pattern()),
        )
    }
}

/// Where absolute F comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScalarSource {
    /// The scalar magnetometer among the devices, read during the observation.
    Device,
    /// The F column of the variometer's own IAGA-2002 files.
    Variometer,
    /// Separate IAGA-2002 files (`directory`, `cadence`, `file_pattern` of this section).
    Files,
}

/// The scalar (F) source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scalar {
    /// Which source.
    pub source: ScalarSource,
    /// Directory of the scalar files (only with `source = "files"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub directory: Option<PathBuf>,
    /// File name pattern (only with `source = "files"`; default from the cadence).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file_pattern: Option<String>,
    /// Sampling interval (only with `source = "files"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cadence: Option<Cadence>,
    /// The newest F value may be at most this old when an observation starts, seconds.
    #[serde(default = "defaults::max_staleness_s")]
    pub max_staleness_s: f64,
}

impl Scalar {
    /// The file name pattern in force for files of `cadence` (configured, or the cadence's
    /// default).
    pub fn pattern(&self, cadence: Cadence) -> Result<FilePattern, PatternError> {
        FilePattern::parse(
            self.file_pattern
                .as_deref()
                .unwrap_or(cadence.default_pattern()),
        )
    }
}

/// Limits of the quality checks: a reduced set beyond one is stored flagged, never silently
/// as good.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quality {
    /// Largest fluxgate residual RMS of the exact fit, nT.
    #[serde(default = "defaults::max_residual_rms_nt")]
    pub max_residual_rms_nt: f64,
    /// Largest difference between the sensor offset S0 of the D half and of the I half, nT.
    #[serde(default = "defaults::max_offset_difference_nt")]
    pub max_offset_difference_nt: f64,
    /// Largest difference between ε·Z of the D half and of the I half, nT.
    #[serde(default = "defaults::max_epsilon_z_difference_nt")]
    pub max_epsilon_z_difference_nt: f64,
    /// Largest departure of a baseline from the median of the last fortnight's, nT (D0 as
    /// D0·H).
    #[serde(default = "defaults::max_baseline_jump_nt")]
    pub max_baseline_jump_nt: f64,
    /// Largest difference between the fluxgate scale values the set's scale readings give one
    /// by one, and of the set's from recent sets' median (0.001 = 0.1 %).
    #[serde(default = "defaults::max_scale_difference")]
    pub max_scale_difference: f64,
}

impl Default for Quality {
    fn default() -> Self {
        Quality {
            max_residual_rms_nt: defaults::max_residual_rms_nt(),
            max_offset_difference_nt: defaults::max_offset_difference_nt(),
            max_epsilon_z_difference_nt: defaults::max_epsilon_z_difference_nt(),
            max_baseline_jump_nt: defaults::max_baseline_jump_nt(),
            max_scale_difference: defaults::max_scale_difference(),
        }
    }
}

/// When observations run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Cron-like expressions (or `HH:MM`) in the station's local time.
    pub times: Vec<String>,
    /// Wait after a failed attempt before retrying, minutes.
    #[serde(default = "defaults::retry_interval_min")]
    pub retry_interval_min: u32,
    /// Retries must start within this many minutes of the scheduled time.
    #[serde(default = "defaults::retry_window_min")]
    pub retry_window_min: u32,
    /// Attempts per scheduled run, the first included.
    #[serde(default = "defaults::max_attempts")]
    pub max_attempts: u32,
    /// What to do with runs missed while the daemon was down.
    #[serde(default = "defaults::missed")]
    pub missed: MissedRunPolicy,
    /// A missed run is still started if the daemon is back within this many minutes.
    #[serde(default = "defaults::missed_window_min")]
    pub missed_window_min: u32,
    /// The disturbance rule.
    #[serde(default)]
    pub disturbance: Disturbance,
}

/// Skipping or postponing observations in a disturbed field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// `off`, `skip` or `postpone`.
    #[serde(default = "defaults::disturbance_action")]
    pub action: DisturbanceAction,
    /// Largest peak-to-peak range of any variometer component over the window, nT.
    #[serde(default = "defaults::disturbance_threshold_nt")]
    pub threshold_nt: f64,
    /// Length of the window before the start that the activity figure covers, minutes.
    #[serde(default = "defaults::disturbance_window_min")]
    pub window_min: u32,
    /// Wait between looks when postponing, minutes.
    #[serde(default = "defaults::postpone_step_min")]
    pub postpone_step_min: u32,
    /// Never start later than this after the scheduled time, minutes; then skip.
    #[serde(default = "defaults::postpone_max_min")]
    pub postpone_max_min: u32,
}

impl Default for Disturbance {
    fn default() -> Self {
        Disturbance {
            action: defaults::disturbance_action(),
            threshold_nt: defaults::disturbance_threshold_nt(),
            window_min: defaults::disturbance_window_min(),
            postpone_step_min: defaults::postpone_step_min(),
            postpone_max_min: defaults::postpone_max_min(),
        }
    }
}

/// What one observation consists of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Complete sets (mark, four D, four I positions) per observation.
    #[serde(default = "defaults::sets_per_observation")]
    pub sets_per_observation: u32,
    /// Fluxgate readings taken at each stop.
    #[serde(default = "defaults::readings_per_position")]
    pub readings_per_position: u32,
    /// Averaging time of one fluxgate reading, seconds.
    #[serde(default = "defaults::fluxgate_average_s")]
    pub fluxgate_average_s: f64,
    /// Turn of the working axis for the extra reading after D1 and after I1 that measures the
    /// fluxgate's scale value, arcminutes; 0 takes none.
    #[serde(default = "defaults::scale_offset_arcmin")]
    pub scale_offset_arcmin: f64,
    /// Predicted field for the very first observation, before any baseline exists.
    pub first_night: FirstNight,
}

/// The predicted null used when the database has no baseline yet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirstNight {
    /// Expected declination, degrees east.
    pub declination_deg: f64,
    /// Expected inclination, degrees down.
    pub inclination_deg: f64,
}

/// The SQLite database.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Database {
    /// Path of the database file (relative paths: against the working directory).
    #[serde(default = "defaults::database_path")]
    pub path: PathBuf,
}

impl Default for Database {
    fn default() -> Self {
        Database {
            path: defaults::database_path(),
        }
    }
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogFormat {
    /// Journald under systemd (when `JOURNAL_STREAM` names stderr), readable text otherwise.
    Auto,
    /// Readable text on stderr.
    Text,
    /// Structured records to the systemd journal (text on stderr, with a warning, when the
    /// journal cannot be reached).
    Journald,
}

/// Log output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Logging {
    /// Filter directives: a level (`info`) or `target=level` items, comma separated.
    #[serde(default = "defaults::log_level")]
    pub level: String,
    /// Output format.
    #[serde(default = "defaults::log_format")]
    pub format: LogFormat,
}

impl Default for Logging {
    fn default() -> Self {
        Logging {
            level: defaults::log_level(),
            format: defaults::log_format(),
        }
    }
}

/// Default values of optional keys (documented in `docs/configuration.md`).
pub mod defaults {
    use super::*;

    /// `instrument.settle_time_s`.
    pub fn settle_time_s() -> f64 {
        3.0
    }
    /// `instrument.stop_band_arcmin`.
    pub fn stop_band_arcmin() -> f64 {
        10.0
    }
    /// `mark.scan_width_arcmin`.
    pub fn scan_width_arcmin() -> f64 {
        30.0
    }
    /// `mark.scan_steps`.
    pub fn scan_steps() -> u32 {
        31
    }
    /// `mark.fine_scan_width_arcmin`: ±3′, six beam widths of a 60″ laser return, which holds
    /// the mark when last night's reading is within about ±2.7′ of tonight's.
    pub fn fine_scan_width_arcmin() -> f64 {
        6.0
    }
    /// `mark.fine_scan_steps`: 30″ apart with the default width, half the beam's σ, so seven
    /// stops or more see the beam.
    pub fn fine_scan_steps() -> u32 {
        13
    }
    /// `mark.settle_time_s`.
    pub fn mark_settle_time_s() -> f64 {
        0.5
    }
    /// `variometer.max_staleness_s` and `scalar.max_staleness_s`.
    pub fn max_staleness_s() -> f64 {
        300.0
    }
    /// `schedule.retry_interval_min`.
    pub fn retry_interval_min() -> u32 {
        10
    }
    /// `schedule.retry_window_min`.
    pub fn retry_window_min() -> u32 {
        60
    }
    /// `schedule.max_attempts`.
    pub fn max_attempts() -> u32 {
        3
    }
    /// `schedule.missed`.
    pub fn missed() -> MissedRunPolicy {
        MissedRunPolicy::RunLatest
    }
    /// `schedule.missed_window_min`.
    pub fn missed_window_min() -> u32 {
        120
    }
    /// `schedule.disturbance.action`.
    pub fn disturbance_action() -> DisturbanceAction {
        DisturbanceAction::Off
    }
    /// `schedule.disturbance.threshold_nt`.
    pub fn disturbance_threshold_nt() -> f64 {
        50.0
    }
    /// `schedule.disturbance.window_min`.
    pub fn disturbance_window_min() -> u32 {
        30
    }
    /// `schedule.disturbance.postpone_step_min`.
    pub fn postpone_step_min() -> u32 {
        30
    }
    /// `schedule.disturbance.postpone_max_min`.
    pub fn postpone_max_min() -> u32 {
        180
    }
    /// `plan.sets_per_observation`.
    pub fn sets_per_observation() -> u32 {
        1
    }
    /// `plan.readings_per_position`.
    pub fn readings_per_position() -> u32 {
        1
    }
    /// `plan.fluxgate_average_s`.
    pub fn fluxgate_average_s() -> f64 {
        1.0
    }
    /// `plan.scale_offset_arcmin`.
    pub fn scale_offset_arcmin() -> f64 {
        30.0
    }
    /// `instrument.fluxgate_scale`.
    pub fn fluxgate_scale() -> f64 {
        1.0
    }
    /// `database.path`.
    pub fn database_path() -> PathBuf {
        PathBuf::from("difluxd.sqlite")
    }
    /// `logging.level`.
    pub fn log_level() -> String {
        "info".to_string()
    }
    /// `logging.format`.
    pub fn log_format() -> LogFormat {
        LogFormat::Auto
    }
    /// `quality.max_residual_rms_nt`.
    pub fn max_residual_rms_nt() -> f64 {
        1.0
    }
    /// `quality.max_offset_difference_nt`.
    pub fn max_offset_difference_nt() -> f64 {
        2.0
    }
    /// `quality.max_epsilon_z_difference_nt`.
    pub fn max_epsilon_z_difference_nt() -> f64 {
        3.0
    }
    /// `quality.max_baseline_jump_nt`.
    pub fn max_baseline_jump_nt() -> f64 {
        5.0
    }
    /// `quality.max_scale_difference`: about five times the difference the readings' noise
    /// gives at a 30′ offset (0.03 nT on 240 and 440 nT).
    pub fn max_scale_difference() -> f64 {
        0.001
    }
}

/// A number with its unit, if it has one.
fn with_unit(value: f64, unit: &str) -> String {
    if unit.is_empty() {
        value.to_string()
    } else {
        format!("{value} {unit}")
    }
}

/// Collects semantic problems with their key paths.
struct Checker {
    errors: Vec<ConfigError>,
}

impl Checker {
    fn err(&mut self, path: &str, reason: impl Into<String>) {
        self.errors.push(ConfigError::new(path, reason));
    }

    /// `value` must be finite and within `[lo, hi]`.
    fn range(&mut self, path: &str, value: f64, lo: f64, hi: f64, unit: &str) {
        if !value.is_finite() {
            self.err(path, format!("{value} is not a finite number"));
        } else if value < lo || value > hi {
            self.err(
                path,
                format!(
                    "{} is outside the allowed range {lo} to {}",
                    with_unit(value, unit),
                    with_unit(hi, unit)
                ),
            );
        }
    }

    /// `value` must be finite, strictly positive and at most `hi`.
    fn positive(&mut self, path: &str, value: f64, hi: f64, unit: &str) {
        if !value.is_finite() {
            self.err(path, format!("{value} is not a finite number"));
        } else if value <= 0.0 || value > hi {
            self.err(
                path,
                format!(
                    "{} must be greater than 0 and at most {}",
                    with_unit(value, unit),
                    with_unit(hi, unit)
                ),
            );
        }
    }

    fn int_range(&mut self, path: &str, value: u32, lo: u32, hi: u32, unit: &str) {
        if value < lo || value > hi {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            self.err(
                path,
                format!("{value}{unit} is outside the allowed range {lo} to {hi}{unit}"),
            );
        }
    }

    fn pattern(&mut self, path: &str, parsed: Result<FilePattern, PatternError>) {
        if let Err(e) = parsed {
            self.err(path, e.to_string());
        }
    }
}

impl Config {
    /// Parses and checks a configuration from TOML text; every problem is returned.
    pub fn from_toml(text: &str) -> Result<Config, ConfigErrors> {
        let fail = |errors| ConfigErrors { file: None, errors };
        let de = toml::de::Deserializer::parse(text)
            .map_err(|e| fail(vec![toml_error(text, &e, "")]))?;
        let mut config: Config = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let path = if path == "." { String::new() } else { path };
            fail(vec![toml_error(text, e.inner(), &path)])
        })?;
        config.source_text = text.to_string();
        let mut errors = config.check();
        if errors.is_empty() {
            Ok(config)
        } else {
            error::locate_all(text, &mut errors);
            Err(fail(errors))
        }
    }

    /// Reads, parses and checks the configuration file at `path`.
    pub fn load(path: &Path) -> Result<Config, ConfigErrors> {
        let with_file = |mut e: ConfigErrors| {
            e.file = Some(path.to_path_buf());
            e
        };
        let text = std::fs::read_to_string(path).map_err(|e| {
            with_file(ConfigErrors {
                file: None,
                errors: vec![ConfigError::new("", format!("cannot read the file: {e}"))],
            })
        })?;
        Config::from_toml(&text).map_err(with_file)
    }

    /// What `difluxd check-config FILE` and `difluxd run` check: [`Config::load`], then
    /// [`Config::check_paths`]; every problem is returned, each naming the file.
    pub fn load_checked(path: &Path) -> Result<Config, ConfigErrors> {
        let config = Config::load(path)?;
        let mut errors = config.check_paths();
        if errors.is_empty() {
            return Ok(config);
        }
        error::locate_all(config.source_text(), &mut errors);
        Err(ConfigErrors {
            file: Some(path.to_path_buf()),
            errors,
        })
    }

    /// The built-in simulated station (`config/simulated.toml`), needing no file on disk.
    pub fn simulated() -> Config {
        Config::from_toml(SIMULATED_TOML)
            .unwrap_or_else(|e| panic!("the built-in config/simulated.toml is invalid:\n{e}"))
    }

    /// The TOML text this configuration was parsed from (empty if built in code).
    pub fn source_text(&self) -> &str {
        &self.source_text
    }

    /// The configuration written back as TOML (defaults filled in).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serialises")
    }

    /// Every semantic problem (ranges, units, time zone, schedule expressions, consistency);
    /// empty when the configuration is usable. Touches no file.
    pub fn check(&self) -> Vec<ConfigError> {
        let mut c = Checker { errors: Vec::new() };

        let s = &self.station;
        if s.name.trim().is_empty() {
            c.err("station.name", "must not be empty");
        } else if s.name.chars().count() > 45 {
            c.err(
                "station.name",
                format!(
                    "{:?} is {} characters long; IAGA-2002 headers allow at most 45",
                    s.name,
                    s.name.chars().count()
                ),
            );
        }
        if !(s.iaga_code.len() == 3 && s.iaga_code.bytes().all(|b| b.is_ascii_uppercase())) {
            c.err(
                "station.iaga_code",
                format!(
                    "{:?} is not a three-letter upper-case IAGA code",
                    s.iaga_code
                ),
            );
        }
        c.range("station.latitude_deg", s.latitude_deg, -90.0, 90.0, "°");
        c.range("station.longitude_deg", s.longitude_deg, -180.0, 360.0, "°");
        c.range("station.elevation_m", s.elevation_m, -500.0, 9000.0, "m");
        if let Err(e) = self.time_zone() {
            c.errors.push(e);
        }

        let i = &self.instrument;
        c.positive(
            "instrument.fluxgate_linear_range_nt",
            i.fluxgate_linear_range_nt,
            100_000.0,
            "nT",
        );
        if i.residual_sign != 1 && i.residual_sign != -1 {
            c.err(
                "instrument.residual_sign",
                format!(
                    "{} must be 1 or -1 (the sign of the probe's output, fixed by its wiring)",
                    i.residual_sign
                ),
            );
        }
        if let Some(e) = removed_polarity(&self.devices, i.residual_sign) {
            c.errors.push(e);
        }
        c.range("instrument.settle_time_s", i.settle_time_s, 0.0, 600.0, "s");
        c.positive("instrument.max_tilt_arcsec", i.max_tilt_arcsec, 3600.0, "″");
        c.positive("instrument.stop_band_arcmin", i.stop_band_arcmin, 60.0, "′");
        c.range("instrument.fluxgate_scale", i.fluxgate_scale, 0.9, 1.1, "");

        let m = &self.mark;
        if !(m.azimuth_deg.is_finite() && (0.0..360.0).contains(&m.azimuth_deg)) {
            c.err(
                "mark.azimuth_deg",
                format!("{} ° must be at least 0 and less than 360 °", m.azimuth_deg),
            );
        }
        c.positive("mark.scan_width_arcmin", m.scan_width_arcmin, 600.0, "′");
        c.int_range("mark.scan_steps", m.scan_steps, 3, 1001, "");
        c.positive(
            "mark.fine_scan_width_arcmin",
            m.fine_scan_width_arcmin,
            600.0,
            "′",
        );
        if m.fine_scan_width_arcmin.is_finite()
            && m.scan_width_arcmin.is_finite()
            && m.fine_scan_width_arcmin >= m.scan_width_arcmin
        {
            c.err(
                "mark.fine_scan_width_arcmin",
                format!(
                    "{} ′ must be narrower than mark.scan_width_arcmin ({} ′): the wide scan is the fallback when the fine one misses the mark",
                    m.fine_scan_width_arcmin, m.scan_width_arcmin
                ),
            );
        }
        c.int_range("mark.fine_scan_steps", m.fine_scan_steps, 3, 1001, "");
        c.range("mark.settle_time_s", m.settle_time_s, 0.0, 600.0, "s");
        if let Some(circle) = m.expected_circle_deg
            && !(circle.is_finite() && (0.0..360.0).contains(&circle))
        {
            c.errors.push(ConfigError::new(
                "mark.expected_circle_deg",
                format!("{circle} is outside [0, 360)"),
            ));
        }

        c.range(
            "pier.delta_f_nt",
            self.pier.delta_f_nt,
            -1000.0,
            1000.0,
            "nT",
        );

        let v = &self.variometer;
        if v.directory.as_os_str().is_empty() {
            c.err("variometer.directory", "must not be empty");
        }
        c.pattern("variometer.file_pattern", v.pattern());
        c.positive(
            "variometer.max_staleness_s",
            v.max_staleness_s,
            86_400.0,
            "s",
        );

        let sc = &self.scalar;
        if sc.source == ScalarSource::Files {
            match &sc.directory {
                None => c.err(
                    "scalar.directory",
                    "is required when scalar.source = \"files\"",
                ),
                Some(d) if d.as_os_str().is_empty() => {
                    c.err("scalar.directory", "must not be empty")
                }
                Some(_) => {}
            }
            match sc.cadence {
                None => c.err(
                    "scalar.cadence",
                    "is required when scalar.source = \"files\"",
                ),
                Some(cad) => c.pattern("scalar.file_pattern", sc.pattern(cad)),
            }
        } else {
            let src = match sc.source {
                ScalarSource::Device => "device",
                _ => "variometer",
            };
            for (key, set) in [
                ("scalar.directory", sc.directory.is_some()),
                ("scalar.file_pattern", sc.file_pattern.is_some()),
                ("scalar.cadence", sc.cadence.is_some()),
            ] {
                if set {
                    c.err(
                        key,
                        format!(
                            "is only used with scalar.source = \"files\", not {src:?}; remove it"
                        ),
                    );
                }
            }
        }
        c.positive("scalar.max_staleness_s", sc.max_staleness_s, 86_400.0, "s");

        let q = &self.quality;
        c.positive(
            "quality.max_residual_rms_nt",
            q.max_residual_rms_nt,
            100.0,
            "nT",
        );
        c.positive(
            "quality.max_offset_difference_nt",
            q.max_offset_difference_nt,
            1000.0,
            "nT",
        );
        c.positive(
            "quality.max_epsilon_z_difference_nt",
            q.max_epsilon_z_difference_nt,
            1000.0,
            "nT",
        );
        c.positive(
            "quality.max_baseline_jump_nt",
            q.max_baseline_jump_nt,
            10_000.0,
            "nT",
        );
        c.positive(
            "quality.max_scale_difference",
            q.max_scale_difference,
            0.5,
            "",
        );

        let sch = &self.schedule;
        if sch.times.is_empty() {
            c.err("schedule.times", "needs at least one time or expression");
        }
        for (k, t) in sch.times.iter().enumerate() {
            if let Err(e) = CronExpr::parse(t) {
                c.err(&format!("schedule.times[{k}]"), e.to_string());
            }
        }
        c.int_range(
            "schedule.retry_interval_min",
            sch.retry_interval_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.retry_window_min",
            sch.retry_window_min,
            0,
            1440,
            "min",
        );
        c.int_range("schedule.max_attempts", sch.max_attempts, 1, 20, "");
        if sch.max_attempts > 1 && sch.retry_interval_min > sch.retry_window_min {
            c.err(
                "schedule.retry_interval_min",
                format!(
                    "{} min is longer than schedule.retry_window_min ({} min), so no retry could ever start; \
                     lengthen the window or set schedule.max_attempts = 1",
                    sch.retry_interval_min, sch.retry_window_min
                ),
            );
        }
        c.int_range(
            "schedule.missed_window_min",
            sch.missed_window_min,
            0,
            10_080,
            "min",
        );
        let d = &sch.disturbance;
        c.positive(
            "schedule.disturbance.threshold_nt",
            d.threshold_nt,
            100_000.0,
            "nT",
        );
        c.int_range(
            "schedule.disturbance.window_min",
            d.window_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.disturbance.postpone_step_min",
            d.postpone_step_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.disturbance.postpone_max_min",
            d.postpone_max_min,
            0,
            1440,
            "min",
        );
        if d.action == DisturbanceAction::Postpone && d.postpone_max_min < d.postpone_step_min {
            c.err(
                "schedule.disturbance.postpone_max_min",
                format!(
                    "{} min is shorter than schedule.disturbance.postpone_step_min ({} min), so a run could never be postponed",
                    d.postpone_max_min, d.postpone_step_min
                ),
            );
        }

        let p = &self.plan;
        c.int_range(
            "plan.sets_per_observation",
            p.sets_per_observation,
            1,
            20,
            "",
        );
        c.int_range(
            "plan.readings_per_position",
            p.readings_per_position,
            1,
            20,
            "",
        );
        c.positive("plan.fluxgate_average_s", p.fluxgate_average_s, 60.0, "s");
        // Closer than 5′ the change of S is too small to measure the scale (the reduction
        // refuses such a reading); beyond 2° the reading leaves the near-zero regime.
        let offset = p.scale_offset_arcmin;
        if !(offset == 0.0 || (5.0..=120.0).contains(&offset)) {
            c.err(
                "plan.scale_offset_arcmin",
                format!("{offset} ′ must be 0 (no scale readings) or from 5 to 120 ′"),
            );
        }
        c.range(
            "plan.first_night.declination_deg",
            p.first_night.declination_deg,
            -180.0,
            180.0,
            "°",
        );
        c.range(
            "plan.first_night.inclination_deg",
            p.first_night.inclination_deg,
            -90.0,
            90.0,
            "°",
        );

        if self.database.path.as_os_str().is_empty() {
            c.err("database.path", "must not be empty");
        }
        if let Err(reason) = check_log_filter(&self.logging.level) {
            c.err("logging.level", reason);
        }
        c.errors
    }

    /// Problems with the paths as seen from this machine: the variometer (and scalar files)
    /// directory must exist, and the database's directory must exist. Separate from
    /// [`Config::check`] so that a configuration can be checked on another machine.
    pub fn check_paths(&self) -> Vec<ConfigError> {
        let mut c = Checker { errors: Vec::new() };
        let mut dir = |key: &str, d: &Path| match std::fs::metadata(d) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => c.err(key, format!("{} is not a directory", d.display())),
            Err(e) => c.err(key, format!("{}: {e}", d.display())),
        };
        dir("variometer.directory", &self.variometer.directory);
        if let (ScalarSource::Files, Some(d)) = (self.scalar.source, &self.scalar.directory) {
            dir("scalar.directory", d);
        }
        let parent = match self.database.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        dir("database.path", &parent);
        c.errors
    }

    /// The station's time zone.
    pub fn time_zone(&self) -> Result<TimeZone, ConfigError> {
        TimeZone::get(&self.station.timezone).map_err(|e| {
            ConfigError::new(
                "station.timezone",
                format!(
                    "{:?} is not a known IANA time zone name (like \"Europe/Berlin\"): {e}",
                    self.station.timezone
                ),
            )
        })
    }

    /// The observation schedule in the station's time zone.
    pub fn schedule(&self) -> Result<Schedule, ConfigError> {
        let tz = self.time_zone()?;
        Schedule::parse(&self.schedule.times, tz)
            .map_err(|(i, e)| ConfigError::new(format!("schedule.times[{i}]"), e.to_string()))
    }

    /// The retry rule.
    pub fn retry_policy(&self) -> RetryPolicy {
        RetryPolicy {
            interval: minutes(self.schedule.retry_interval_min),
            window: minutes(self.schedule.retry_window_min),
            max_attempts: self.schedule.max_attempts,
        }
    }

    /// The catch-up rule for missed runs and its window.
    pub fn missed_policy(&self) -> (MissedRunPolicy, SignedDuration) {
        (
            self.schedule.missed,
            minutes(self.schedule.missed_window_min),
        )
    }

    /// The disturbance rule, and the window its activity figure covers.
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

/// `devices.fluxgate.polarity` was a second sign of the fluxgate output, multiplied with
/// `instrument.residual_sign`. It was merged into that key, and an old file that still has it
/// must not lose a sign flip silently: the message says which `residual_sign` gives the sign
/// that was applied before. (The `[devices]` section would reject it too, but only as an
/// unknown field.)
fn removed_polarity(devices: &toml::Table, residual_sign: i64) -> Option<ConfigError> {
    let polarity = devices.get("fluxgate")?.as_table()?.get("polarity")?;
    let what_to_do = match polarity.as_integer() {
        Some(p @ (1 | -1)) if residual_sign == 1 || residual_sign == -1 => format!(
            "remove it and set instrument.residual_sign = {} (instrument.residual_sign {} \
             times polarity {}: the sign that was applied)",
            p * residual_sign,
            residual_sign,
            p
        ),
        _ => "remove it and set instrument.residual_sign to the sign of the probe as mounted"
            .to_string(),
    };
    Some(ConfigError::new(
        "devices.fluxgate.polarity",
        format!(
            "is no longer a key: the sign of the fluxgate output is instrument.residual_sign \
             alone; {what_to_do}"
        ),
    ))
}

fn minutes(m: u32) -> SignedDuration {
    SignedDuration::from_mins(i64::from(m))
}

/// Turns a TOML (or serde) error into a [`ConfigError`] with line and column.
fn toml_error(text: &str, e: &toml::de::Error, path: &str) -> ConfigError {
    ConfigError {
        path: path.to_string(),
        reason: e.message().trim_end().to_string(),
        location: e.span().map(|s| error::line_col(text, s.start)),
    }
}

/// Checks a log filter: `level` or `target=level` items, comma separated.
fn check_log_filter(filter: &str) -> Result<(), String> {
    const LEVELS: [&str; 6] = ["trace", "debug", "info", "warn", "error", "off"];
    let is_level = |l: &str| LEVELS.iter().any(|x| x.eq_ignore_ascii_case(l.trim()));
    if filter.trim().is_empty() {
        return Err("must not be empty (use \"info\" for the usual amount of output)".into());
    }
    for item in filter.split(',') {
        let item = item.trim();
        let (target, level) = match item.split_once('=') {
            Some((t, l)) => (Some(t.trim()), l),
            None => (None, item),
        };
        if let Some(t) = target
            && (t.is_empty()
                || !t
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == ':' || ch == '-'))
        {
            return Err(format!("{item:?}: {t:?} is not a module target"));
        }
        if !is_level(level) {
            return Err(format!(
                "{item:?}: {:?} is not a level (trace, debug, info, warn, error, off)",
                level.trim()
            ));
        }
    }
    Ok(())
}
