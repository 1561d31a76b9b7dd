//! F from the station's scalar magnetometer record (`scalar.source = "files"`): daily
//! IAGA-2002 files of their own, read with the same reader as the variometer's, interpolated at
//! each reading's time and checked for freshness before an observation starts.

use diflux_config::{Cadence, Config, ScalarSource};
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig, VariometerError};
use diflux_model::time::timestamp;
use jiff::Timestamp;
use std::path::PathBuf;

/// The scalar magnetometer's daily IAGA-2002 files.
#[derive(Debug)]
pub struct ScalarFiles {
    files: Variometer,
    directory: PathBuf,
    max_staleness_s: f64,
}

/// Longest stretch between valid F values that is interpolated across, by cadence: in
/// one-second files a magnetometer sampling every 5-10 s, or a few lost samples; in one-minute
/// files one lost sample.
fn gap_limit_s(cadence: Cadence) -> f64 {
    GapLimits::for_interval(cadence.interval().as_secs_f64()).scalar_s
}

impl ScalarFiles {
    /// The files `config` names, or `None` when F comes from elsewhere. Reads nothing yet.
    pub fn from_config(config: &Config) -> Result<Option<ScalarFiles>, String> {
        let s = &config.scalar;
        if s.source != ScalarSource::Files {
            return Ok(None);
        }
        let (Some(directory), Some(cadence)) = (&s.directory, s.cadence) else {
            return Err(
                "scalar: scalar.directory and scalar.cadence are needed with scalar.source = \"files\""
                    .into(),
            );
        };
        let pattern = s
            .pattern(cadence)
            .map_err(|e| format!("scalar.file_pattern: {e}"))?;
        let limit = gap_limit_s(cadence);
        let files = Variometer::new(VariometerConfig {
            dir: directory.clone(),
            pattern,
            iaga: config.station.iaga_code.clone(),
            gaps: GapLimits {
                vector_s: limit,
                scalar_s: limit,
            },
        });
        Ok(Some(ScalarFiles {
            files,
            directory: directory.clone(),
            max_staleness_s: s.max_staleness_s,
        }))
    }

    /// The file of the UTC day of `t`, for messages.
    fn path_at(&self, t: Timestamp) -> String {
        let day = jiff::tz::TimeZone::UTC.to_datetime(t).date();
        self.files.path_for(day).display().to_string()
    }

    /// Time of the newest valid F, today's file or yesterday's.
    pub fn latest(&mut self, now: Timestamp) -> Result<Option<Timestamp>, String> {
        self.files
            .latest_element_sample('F', now, 2)
            .map_err(|e| self.describe(e, now))
    }

    /// The newest valid F, today's file or yesterday's.
    pub fn latest_f(&mut self, now: Timestamp) -> Result<Option<f64>, String> {
        self.files
            .latest_element('F', now, 2)
            .map_err(|e| self.describe(e, now))
    }

    /// The pre-check: the newest F is at most `scalar.max_staleness_s` old at `now`.
    pub fn check_fresh(&mut self, now: Timestamp) -> Result<(), String> {
        match self.latest(now)? {
            None => Err(format!(
                "scalar: no F in {} for today or yesterday (today's file would be {})",
                self.directory.display(),
                self.path_at(now)
            )),
            Some(t) if (now - t).as_secs_f64() > self.max_staleness_s => Err(format!(
                "scalar: newest F at {t} in {} is {:.0} s old (limit {} s)",
                self.path_at(t),
                (now - t).as_secs_f64(),
                self.max_staleness_s
            )),
            Some(_) => Ok(()),
        }
    }

    /// Whether F can be waited for at a reading made at `t`: the files may lag by up to
    /// `scalar.max_staleness_s`, so until then a missing value may still arrive.
    pub fn may_still_arrive(&self, t: f64, now: f64) -> bool {
        now - t <= self.max_staleness_s
    }

    /// F at Unix time `t` (interpolated), or why not, naming the file and the time.
    pub fn f_at(&mut self, t: f64) -> Result<f64, String> {
        let at = timestamp(t);
        self.files
            .element_at('F', at)
            .map_err(|e| self.describe(e, at))
    }

    /// The reader's error in the words of scalar files (the reader speaks of a variometer).
    fn describe(&self, e: VariometerError, at: Timestamp) -> String {
        let file = self.path_at(at);
        match e {
            VariometerError::NoFile { path, .. } => {
                format!("scalar: no F at {at}: the file {path} does not exist")
            }
            VariometerError::Gap {
                from,
                to,
                length_s,
                limit_s,
                ..
            } => format!(
                "scalar: no F at {at} in {file}: gap of {length_s:.0} s from {from} to {to} \
                 (limit {limit_s:.0} s)"
            ),
            VariometerError::NoData { side, .. } => {
                format!("scalar: no F at {at} in {file}: no valid F {side} it in the files")
            }
            VariometerError::NoElement { columns, .. } => {
                format!("scalar: {file} has no F column (its columns are {columns})")
            }
            other => format!("scalar: {other}"),
        }
    }
}
