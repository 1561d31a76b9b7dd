//! What goes wrong in the station: the stage at which an observation stopped, why it failed,
//! why the scalar files gave no F, and the errors that stop the station itself.

use diflux_devices::{DeviceError, ProbeReport};
use diflux_formats::file_pattern::PatternError;
use diflux_formats::variometer::VariometerError;
use diflux_sequencer::SequenceError;
use diflux_store::StoreError;
use jiff::Timestamp;
use std::fmt;
use std::path::PathBuf;

/// The part of a run at which it stopped, as the attempts table and the operator name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The configuration cannot serve this observation (shown as `config`).
    Config,
    /// The checks before the instrument moves: devices, level, fresh variometer and scalar
    /// data (shown as `pre-check`).
    PreCheck,
    /// The sequence on the instrument (shown as `sequence`).
    Sequence,
    /// F for the readings from the scalar files (shown as `scalar`).
    Scalar,
    /// The reduction of the measured sets (shown as `reduction`).
    Reduction,
    /// The daemon's schedule, which skips or postpones runs (shown as `schedule`).
    Schedule,
}

impl Stage {
    /// Returns the stage's name as it is stored and shown.
    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Config => "config",
            Stage::PreCheck => "pre-check",
            Stage::Sequence => "sequence",
            Stage::Scalar => "scalar",
            Stage::Reduction => "reduction",
            Stage::Schedule => "schedule",
        }
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An error that stops the station itself rather than one observation.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    /// The database failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The configuration's schedule cannot be built. The configuration's error type carries
    /// no error trait, so its text stands in for a source.
    #[error("{0}")]
    Schedule(diflux_config::ConfigError),
    /// The variometer files' name pattern does not parse.
    #[error("variometer.file_pattern")]
    VariometerPattern(#[source] PatternError),
}

/// Why an observation failed; its stage travels beside it in [`crate::observation::Outcome`].
#[derive(Debug, thiserror::Error)]
pub enum ObservationError {
    /// The scalar files are not usably configured, not fresh, or hold no F.
    #[error(transparent)]
    ScalarFiles(#[from] ScalarFilesError),
    /// A variometer file cannot be read.
    #[error("variometer")]
    Variometer(#[source] VariometerError),
    /// The variometer files hold no sample for today or yesterday.
    #[error("variometer: no data in {} for today or yesterday", directory.display())]
    NoVariometerData {
        /// The configured variometer directory.
        directory: PathBuf,
    },
    /// The newest variometer sample is older than `variometer.max_staleness_s`.
    #[error("variometer: newest sample at {at} is {age_s:.0} s old (limit {limit_s} s)")]
    StaleVariometer {
        /// Time of the newest sample.
        at: Timestamp,
        /// Its age when the observation was to start (s).
        age_s: f64,
        /// The configured limit (s).
        limit_s: f64,
    },
    /// Some devices did not answer the probe or reported faults.
    #[error(
        "devices not answering or reporting faults: {}\n{report}",
        failed_devices(report)
    )]
    DevicesFailing {
        /// The probe of every device, the failing ones among them.
        report: ProbeReport,
    },
    /// A device failed before the sequence started (the level reading, the axes' travel).
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The instrument is tilted beyond `instrument.max_tilt_arcsec`.
    #[error(
        "tilt {along_arcsec:.0}″ along, {across_arcsec:.0}″ across exceeds {limit_arcsec:.0}″: \
         level the instrument"
    )]
    Tilted {
        /// Tilt along the line of sight (″).
        along_arcsec: f64,
        /// Tilt across it (″).
        across_arcsec: f64,
        /// The configured limit (″).
        limit_arcsec: f64,
    },
    /// The first observation has neither a stored mark reading nor a configured one.
    #[error("mark.expected_circle_deg is needed for the first observation")]
    NoExpectedMark,
    /// The sequence stopped on an error of the instrument or of the method.
    #[error(transparent)]
    Sequence(SequenceError),
    /// A reading has no F from the scalar files. The text is the pipeline's: the files' reason
    /// followed by the set and reading it concerns.
    #[error("{0}")]
    MissingScalar(String),
}

fn failed_devices(report: &ProbeReport) -> String {
    let failed: Vec<&str> = report.failures().map(|r| r.device.as_str()).collect();
    failed.join(", ")
}

/// Why the scalar magnetometer's files gave no F, in the words of scalar files (the reader
/// underneath speaks of a variometer).
#[derive(Debug, thiserror::Error)]
pub enum ScalarFilesError {
    /// `scalar.source = "files"` without a directory or a cadence.
    #[error("scalar.directory and scalar.cadence are needed with scalar.source = \"files\"")]
    NotConfigured,
    /// The scalar files' name pattern does not parse.
    #[error("scalar.file_pattern")]
    Pattern(#[source] PatternError),
    /// Neither today's file nor yesterday's holds an F.
    #[error(
        "scalar: no F in {} for today or yesterday (today's file would be {today})",
        directory.display()
    )]
    NoData {
        /// The configured directory.
        directory: PathBuf,
        /// The path of today's file.
        today: String,
    },
    /// The newest F is older than `scalar.max_staleness_s`.
    #[error("scalar: newest F at {at} in {file} is {age_s:.0} s old (limit {limit_s} s)")]
    Stale {
        /// Time of the newest F.
        at: Timestamp,
        /// The file it is in.
        file: String,
        /// Its age (s).
        age_s: f64,
        /// The configured limit (s).
        limit_s: f64,
    },
    /// The file of the day asked for does not exist.
    #[error("scalar: no F at {at}: the file {path} does not exist")]
    NoFile {
        /// The time asked for.
        at: Timestamp,
        /// The missing file.
        path: String,
    },
    /// The F values either side of the time are too far apart to interpolate.
    #[error(
        "scalar: no F at {at} in {file}: gap of {length_s:.0} s from {from} to {to} \
         (limit {limit_s:.0} s)"
    )]
    Gap {
        /// The time asked for.
        at: Timestamp,
        /// The file of that day.
        file: String,
        /// The last valid F before.
        from: Timestamp,
        /// The first valid F after.
        to: Timestamp,
        /// The gap's length (s).
        length_s: f64,
        /// The longest gap interpolated across (s).
        limit_s: f64,
    },
    /// No valid F on one side of the time.
    #[error("scalar: no F at {at} in {file}: no valid F {side} it in the files")]
    NoValue {
        /// The time asked for.
        at: Timestamp,
        /// The file of that day.
        file: String,
        /// `"before"` or `"after"`.
        side: &'static str,
    },
    /// The files have no F column.
    #[error("scalar: {file} has no F column (its columns are {columns})")]
    NoColumn {
        /// The file of the day asked for.
        file: String,
        /// The columns it has.
        columns: String,
    },
    /// A file cannot be read.
    #[error("scalar")]
    Files(#[source] VariometerError),
}

/// Returns the error's message followed by those of its sources, joined by ": ", as the
/// operator reads it and the attempts table stores it. A source whose message is already in
/// the text is left out (many errors repeat their source's message in their own), and a source
/// whose message holds the whole text so far and adds to it replaces it.
pub fn describe(error: &(dyn std::error::Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(e) = source {
        let message = e.to_string();
        if message.contains(&text) {
            text = message;
        } else if !text.contains(&message) {
            text.push_str(": ");
            text.push_str(&message);
        }
        source = e.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_formats::file_pattern::FilePattern;

    #[test]
    fn stages_are_named_as_stored() {
        let names: Vec<String> = [
            Stage::Config,
            Stage::PreCheck,
            Stage::Sequence,
            Stage::Scalar,
            Stage::Reduction,
            Stage::Schedule,
        ]
        .iter()
        .map(ToString::to_string)
        .collect();
        assert_eq!(
            names,
            [
                "config",
                "pre-check",
                "sequence",
                "scalar",
                "reduction",
                "schedule"
            ]
        );
    }

    /// An error that repeats its source's message, as the simulator's I/O errors do.
    #[derive(Debug, thiserror::Error)]
    #[error("creating /x: {source}")]
    struct Repeats {
        source: std::io::Error,
    }

    #[test]
    fn a_source_already_in_the_message_is_said_once() {
        let e = Repeats {
            source: std::io::Error::other("no such directory"),
        };
        assert_eq!(describe(&e), "creating /x: no such directory");
    }

    /// The key comes first and the pattern's own reason once after it.
    #[test]
    fn a_bad_pattern_is_described_with_its_key_once() {
        let pattern = FilePattern::parse("%Q").unwrap_err();
        let reason = pattern.to_string();
        let text = describe(&StationError::VariometerPattern(pattern));
        assert_eq!(text, format!("variometer.file_pattern: {reason}"));
        assert_eq!(text.matches("file_pattern").count(), 1, "{text}");
    }
}
