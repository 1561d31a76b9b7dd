//! Retries after a failed attempt, and runs missed while the daemon was not running.

use jiff::{SignedDuration, Timestamp};
use serde::{Deserialize, Serialize};

use crate::Schedule;

/// When to try again after a failed attempt at a scheduled run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetryPolicy {
    /// How long to wait between the end of a failed attempt and the next try.
    pub interval: SignedDuration,
    /// How long after the scheduled time a retry may still start.
    pub window: SignedDuration,
    /// How many attempts a scheduled run gets in all, the first one included.
    pub max_attempts: u32,
}

impl RetryPolicy {
    /// When to retry the run scheduled at `scheduled`, after `attempts` attempts of which the
    /// last failed at `failed_at`; `None` means give up on this run.
    ///
    /// A retry is given up when the attempts are used up, when it would start after the
    /// retry window closes, or when it would start at or after the next scheduled run
    /// (`next_scheduled`), which then takes over.
    pub fn next_retry(
        &self,
        scheduled: Timestamp,
        attempts: u32,
        failed_at: Timestamp,
        next_scheduled: Option<Timestamp>,
    ) -> Option<Timestamp> {
        if attempts >= self.max_attempts {
            return None;
        }
        let at = failed_at.checked_add(self.interval).ok()?;
        let closes = scheduled.checked_add(self.window).ok()?;
        if at > closes {
            return None;
        }
        if next_scheduled.is_some_and(|n| at >= n) {
            return None;
        }
        Some(at)
    }
}

/// What to do with scheduled runs that fell while the daemon was not running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissedRunPolicy {
    /// Never catch up: every missed run is recorded as skipped.
    Skip,
    /// Run the most recent missed run at once if it is still within the catch-up window;
    /// all older missed runs are skipped.
    RunLatest,
}

/// The missed runs found at start-up and what to do about them.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct MissedRuns {
    /// The scheduled time of the one missed run to start now, if any.
    pub run: Option<Timestamp>,
    /// Missed runs to record as skipped, oldest first (at most [`MISSED_LISTED`]).
    pub skipped: Vec<Timestamp>,
    /// Whether more runs were skipped than `skipped` lists.
    pub more_skipped: bool,
}

/// How many skipped runs [`missed_runs`] lists at most (a daemon down for months with a
/// frequent schedule would otherwise produce thousands).
pub const MISSED_LISTED: usize = 100;

/// Finds the runs of `schedule` missed in `(last_handled, now]` and decides, under `policy`,
/// which one to start and which to record as skipped.
///
/// `last_handled` is the latest scheduled time the daemon dealt with in any way (completed,
/// failed, aborted or skipped, as recorded in the database); with no history (`None`)
/// nothing counts as missed, so a fresh installation waits for its first scheduled run.
/// With [`MissedRunPolicy::RunLatest`] the latest missed run is started if `now` is no more
/// than `window` after it; every other missed run is skipped.
pub fn missed_runs(
    schedule: &Schedule,
    last_handled: Option<Timestamp>,
    now: Timestamp,
    policy: MissedRunPolicy,
    window: SignedDuration,
) -> MissedRuns {
    let Some(last) = last_handled else {
        return MissedRuns::default();
    };
    let Some(latest) = schedule.prev_at_or_before(now) else {
        return MissedRuns::default();
    };
    if latest <= last {
        return MissedRuns::default();
    }
    let in_window = now.duration_since(latest) <= window;
    let run = (policy == MissedRunPolicy::RunLatest && in_window).then_some(latest);
    let until = if run.is_some() {
        // Everything strictly before the run that will be started.
        latest
            .checked_sub(SignedDuration::from_nanos(1))
            .unwrap_or(latest)
    } else {
        latest
    };
    let mut skipped = schedule.runs_between(last, until, MISSED_LISTED + 1);
    let more_skipped = skipped.len() > MISSED_LISTED;
    skipped.truncate(MISSED_LISTED);
    MissedRuns {
        run,
        skipped,
        more_skipped,
    }
}
