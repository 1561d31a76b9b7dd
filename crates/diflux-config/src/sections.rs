//! The tables of the daemon's own sections, one type each, with the defaults of their
//! optional keys.

use std::path::PathBuf;

use diflux_schedule::{DisturbanceAction, MissedRunPolicy};
use jiff::SignedDuration;
use serde::{Deserialize, Serialize};

use crate::defaults;
use crate::{FilePattern, PatternError};

/// The `[station]` section: the station's name, code, position and time zone, which
/// exported files also carry.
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

/// The `[instrument]` section: the constants of the DI-flux instrument and its fluxgate.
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
    /// Time between the inclinometer readings taken throughout each fluxgate reading, whose
    /// mean is the reading's dips, seconds.
    #[serde(default = "defaults::inclinometer_interval_s")]
    pub inclinometer_interval_s: f64,
    /// Half-width of the band around the predicted null within which a stop is accepted,
    /// arcminutes.
    #[serde(default = "defaults::stop_band_arcmin")]
    pub stop_band_arcmin: f64,
    /// Scale value of the fluxgate (output per nT along its axis), assumed for sets without
    /// scale readings: 1, or the value of a calibration.
    #[serde(default = "defaults::fluxgate_scale")]
    pub fluxgate_scale: f64,
}

/// The `[mark]` section: where the azimuth mark is and how the laser scans find it.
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

/// The `[pier]` section: the pier difference, so that F at the DI pier is F from the scalar
/// magnetometer plus `delta_f_nt`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pier {
    /// ΔF, nT, added to the scalar magnetometer's F (never to stored raw values).
    pub delta_f_nt: f64,
}

/// The orientation of the variometer's three components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Orientation {
    /// H (magnetic north), E (magnetic east), Z (down).
    #[serde(rename = "HEZ")]
    Hez,
    /// X (geographic north), Y (geographic east), Z (down).
    #[serde(rename = "XYZ")]
    Xyz,
}

/// The sampling interval of an IAGA-2002 data file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cadence {
    /// One value per second (`.sec` files).
    Second,
    /// One value per minute (`.min` files).
    Minute,
}

impl Cadence {
    /// Returns the conventional IAGA-2002 daily file name pattern for this cadence.
    pub fn default_pattern(self) -> &'static str {
        match self {
            Cadence::Second => "{iaga}%Y%m%dvsec.sec",
            Cadence::Minute => "{iaga}%Y%m%dvmin.min",
        }
    }

    /// Returns the time between two samples.
    pub fn interval(self) -> SignedDuration {
        match self {
            Cadence::Second => SignedDuration::from_secs(1),
            Cadence::Minute => SignedDuration::from_mins(1),
        }
    }
}

/// The `[variometer]` section: where the station's variometer writes its daily IAGA-2002
/// files, and how they are read.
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
    /// Returns the file name pattern in force: the configured one, or the cadence's default.
    pub fn pattern(&self) -> Result<FilePattern, PatternError> {
        FilePattern::parse(
            self.file_pattern
                .as_deref()
                .unwrap_or(self.cadence.default_pattern()),
        )
    }
}

/// The source of absolute F.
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

/// The `[scalar]` section: where absolute F comes from, and its files when it is read from
/// files.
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
    /// Returns the file name pattern in force for files of `cadence`: the configured one, or
    /// the cadence's default.
    pub fn pattern(&self, cadence: Cadence) -> Result<FilePattern, PatternError> {
        FilePattern::parse(
            self.file_pattern
                .as_deref()
                .unwrap_or(cadence.default_pattern()),
        )
    }
}

/// The `[quality]` section: the limits of the quality checks. A reduced set beyond one is
/// stored with a flag, never silently as good.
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

/// The `[schedule]` section: when observations run, how failed ones are retried and what
/// happens to runs the daemon missed.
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

/// The `[schedule.disturbance]` section: whether an observation in a disturbed field is
/// skipped or postponed.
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

/// The `[plan]` section: what one observation consists of.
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
    /// Days a measured scale value stands for: an observation takes scale readings only when
    /// no set of the last this many days measured one, and otherwise reduces with their
    /// median; 0 takes scale readings in every observation.
    #[serde(default)]
    pub scale_interval_days: f64,
    /// In which order a set visits its positions.
    #[serde(default)]
    pub order: PositionOrder,
    /// Predicted field for the very first observation, before any baseline exists.
    pub first_night: FirstNight,
}

/// In which order a set visits its positions (`plan.order`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PositionOrder {
    /// The four D positions, then the four I positions in the meridian they found.
    #[default]
    Halves,
    /// All eight positions (and the mark's two faces) in the one order that slews least.
    OneTour,
}

/// The `[plan.first_night]` section: the field that predicts the null while the database has
/// no baseline yet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirstNight {
    /// Expected declination, degrees east.
    pub declination_deg: f64,
    /// Expected inclination, degrees down.
    pub inclination_deg: f64,
}

/// The `[database]` section: where the SQLite database is.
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

/// The format of the log output.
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

/// The `[logging]` section: what the daemon logs, and where.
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
