//! F from the station's scalar magnetometer record (`scalar.source = "files"`): daily
//! IAGA-2002 files of their own, read with the same reader as the variometer's, interpolated at
//! each reading's time and checked for freshness before an observation starts.

use crate::error::ScalarFilesError;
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

/// Returns the longest stretch between valid F values that is interpolated across, by
/// cadence: in one-second files a magnetometer sampling every 5-10 s, or a few lost samples;
/// in one-minute files one lost sample.
fn gap_limit_s(cadence: Cadence) -> f64 {
    GapLimits::for_interval(cadence.interval().as_secs_f64()).scalar_s
}

impl ScalarFiles {
    /// Returns the files `config` names, or `None` when F comes from elsewhere. Reads nothing
    /// yet.
    pub fn from_config(config: &Config) -> Result<Option<ScalarFiles>, ScalarFilesError> {
        let s = &config.scalar;
        if s.source != ScalarSource::Files {
            return Ok(None);
        }
        let (Some(directory), Some(cadence)) = (&s.directory, s.cadence) else {
            return Err(ScalarFilesError::NotConfigured);
        };
        let pattern = s.pattern(cadence).map_err(ScalarFilesError::Pattern)?;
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

    /// Returns the file of the UTC day of `t`, for messages.
    fn path_at(&self, t: Timestamp) -> String {
        let day = jiff::tz::TimeZone::UTC.to_datetime(t).date();
        self.files.path_for(day).display().to_string()
    }

    /// Returns the time of the newest valid F in today's file or yesterday's.
    pub fn latest(&mut self, now: Timestamp) -> Result<Option<Timestamp>, ScalarFilesError> {
        self.files
            .latest_element_sample('F', now, 2)
            .map_err(|e| self.describe(e, now))
    }

    /// Returns the newest valid F in today's file or yesterday's.
    pub fn latest_f(&mut self, now: Timestamp) -> Result<Option<f64>, ScalarFilesError> {
        self.files
            .latest_element('F', now, 2)
            .map_err(|e| self.describe(e, now))
    }

    /// Checks before an observation that the newest F is at most `scalar.max_staleness_s`
    /// old at `now`.
    pub fn check_fresh(&mut self, now: Timestamp) -> Result<(), ScalarFilesError> {
        match self.latest(now)? {
            None => Err(ScalarFilesError::NoData {
                directory: self.directory.clone(),
                today: self.path_at(now),
            }),
            Some(t) if (now - t).as_secs_f64() > self.max_staleness_s => {
                Err(ScalarFilesError::Stale {
                    at: t,
                    file: self.path_at(t),
                    age_s: (now - t).as_secs_f64(),
                    limit_s: self.max_staleness_s,
                })
            }
            Some(_) => Ok(()),
        }
    }

    /// Tells whether F for a reading made at `t` may still arrive at `now`: the files may lag by
    /// up to `scalar.max_staleness_s`.
    pub fn may_still_arrive(&self, t: f64, now: f64) -> bool {
        now - t <= self.max_staleness_s
    }

    /// Returns F at Unix time `t` (interpolated), or why not, naming the file and the time.
    pub fn f_at(&mut self, t: f64) -> Result<f64, ScalarFilesError> {
        let at = timestamp(t);
        self.files
            .element_at('F', at)
            .map_err(|e| self.describe(e, at))
    }

    /// Restates the reader's error for the scalar files.
    fn describe(&self, e: VariometerError, at: Timestamp) -> ScalarFilesError {
        let file = self.path_at(at);
        match e {
            VariometerError::NoFile { path, .. } => ScalarFilesError::NoFile { at, path },
            VariometerError::Gap {
                from,
                to,
                length_s,
                limit_s,
                ..
            } => ScalarFilesError::Gap {
                at,
                file,
                from,
                to,
                length_s,
                limit_s,
            },
            VariometerError::NoData { side, .. } => ScalarFilesError::NoValue { at, file, side },
            VariometerError::NoElement { columns, .. } => {
                ScalarFilesError::NoColumn { file, columns }
            }
            other => ScalarFilesError::Files(other),
        }
    }
}
