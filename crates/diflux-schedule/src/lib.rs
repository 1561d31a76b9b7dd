//! When the station observes: cron-like expressions in the station's local time zone, retries
//! after a failure, runs missed while the daemon was down, and the decision to skip or
//! postpone an observation during a magnetic disturbance.
//!
//! Everything here is a pure function of its arguments (instants are passed in, never read
//! from a clock), so the daemon's behaviour across daylight-saving changes and restarts can be
//! tested exhaustively.
//!
//! # Daylight saving
//!
//! Expressions are evaluated in local wall-clock time, then resolved with [`resolve_local`]:
//! a local time skipped by a spring-forward gap fires later by the gap's length (02:30 on the
//! night Europe/Berlin jumps from 02:00 to 03:00 fires at 03:30 CEST); a local time that occurs
//! twice in an autumn fold fires once, at its first occurrence. No instant is ever returned
//! twice, even when a gap pushes a time onto another one of the same schedule.

mod cron;
pub mod disturbance;
mod policy;

pub use cron::{CronError, CronExpr, resolve_local};
pub use disturbance::{Decision, DisturbanceAction, DisturbancePolicy, activity_figure, decide};
pub use policy::{MISSED_LISTED, MissedRunPolicy, MissedRuns, RetryPolicy, missed_runs};

use jiff::Timestamp;
use jiff::tz::TimeZone;

/// A station's observation schedule: one or more expressions in one time zone.
#[derive(Debug, Clone)]
pub struct Schedule {
    exprs: Vec<CronExpr>,
    tz: TimeZone,
}

impl Schedule {
    /// Creates a schedule that fires whenever any of `exprs` fires, evaluated in `tz`.
    pub fn new(exprs: Vec<CronExpr>, tz: TimeZone) -> Self {
        Schedule { exprs, tz }
    }

    /// Parses every expression; an error names the first bad one by its index.
    pub fn parse<S: AsRef<str>>(exprs: &[S], tz: TimeZone) -> Result<Self, (usize, CronError)> {
        let exprs = exprs
            .iter()
            .enumerate()
            .map(|(i, e)| CronExpr::parse(e.as_ref()).map_err(|err| (i, err)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Schedule { exprs, tz })
    }

    /// Returns the expressions, in configuration order.
    pub fn exprs(&self) -> &[CronExpr] {
        &self.exprs
    }

    /// Returns the time zone the expressions are evaluated in.
    pub fn time_zone(&self) -> &TimeZone {
        &self.tz
    }

    /// Returns the first scheduled instant strictly after `after`; `None` for an empty
    /// schedule or one that never fires again.
    pub fn next_after(&self, after: Timestamp) -> Option<Timestamp> {
        self.exprs
            .iter()
            .filter_map(|e| e.next_after(&self.tz, after))
            .min()
    }

    /// Returns the last scheduled instant at or before `at`; `None` if there is none.
    pub fn prev_at_or_before(&self, at: Timestamp) -> Option<Timestamp> {
        self.exprs
            .iter()
            .filter_map(|e| e.prev_at_or_before(&self.tz, at))
            .max()
    }

    /// Returns the scheduled instants in `(after, until]`, ascending, at most `limit` of them.
    pub fn runs_between(&self, after: Timestamp, until: Timestamp, limit: usize) -> Vec<Timestamp> {
        let mut out = Vec::new();
        let mut t = after;
        while out.len() < limit {
            match self.next_after(t) {
                Some(n) if n <= until => {
                    out.push(n);
                    t = n;
                }
                _ => break,
            }
        }
        out
    }
}
