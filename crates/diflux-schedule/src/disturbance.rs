//! Whether to observe now, given how disturbed the field is.
//!
//! A DI set takes minutes, and the reduction corrects each reading with the variometer at
//! its own time; in a strong storm the field moves faster than that correction can follow
//! (timing errors, variometer non-linearity), so stations often prefer to skip or wait.

use jiff::{SignedDuration, Timestamp};
use serde::{Deserialize, Serialize};

/// What to do when the field is more disturbed than the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceAction {
    /// Ignore the field's activity: always observe.
    Off,
    /// Skip the scheduled run (recorded as skipped).
    Skip,
    /// Wait and look again, until the postponement limit; then skip.
    Postpone,
}

/// The configured disturbance rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbancePolicy {
    /// What to do above the threshold.
    pub action: DisturbanceAction,
    /// The activity figure (nT, see [`activity_figure`]) above which the field counts as
    /// disturbed.
    pub threshold_nt: f64,
    /// How long each postponement waits before looking again.
    pub postpone_step: SignedDuration,
    /// How late after its scheduled time a postponed run may still start.
    pub postpone_max: SignedDuration,
}

/// The outcome of [`decide`]: run now, look again later, or skip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Observe now.
    Run,
    /// Wait, and decide again at `until`.
    Postpone {
        /// When to decide again.
        until: Timestamp,
        /// The activity figure that caused it (nT).
        activity_nt: f64,
    },
    /// Do not observe for this scheduled run.
    Skip {
        /// The activity figure that caused it (nT).
        activity_nt: f64,
        /// Whether the skip comes after postponing up to the limit.
        postponed_too_long: bool,
    },
}

/// Returns the activity figure of a window of variometer samples: the largest peak-to-peak
/// range (max − min, nT) of any of the three components.
///
/// Non-finite values and the IAGA-2002 markers 99999.00 (missing) and 88888.00 (not observed)
/// are ignored. `None` when no component has two valid samples.
pub fn activity_figure(samples: &[[f64; 3]]) -> Option<f64> {
    let mut figure: Option<f64> = None;
    for c in 0..3 {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut n = 0usize;
        for s in samples {
            let v = s[c];
            if v.is_finite() && v.abs() < 88888.0 {
                lo = lo.min(v);
                hi = hi.max(v);
                n += 1;
            }
        }
        if n >= 2 {
            let r = hi - lo;
            figure = Some(figure.map_or(r, |f: f64| f.max(r)));
        }
    }
    figure
}

/// Decides whether the run scheduled at `scheduled` starts `now`, given the activity figure.
///
/// With no figure (`None`: no recent variometer data) the decision is [`Decision::Run`]: the
/// disturbance rule cannot judge, and the sequencer's own variometer freshness check is what
/// fails the attempt with a clear reason.
pub fn decide(
    policy: &DisturbancePolicy,
    activity_nt: Option<f64>,
    scheduled: Timestamp,
    now: Timestamp,
) -> Decision {
    let Some(activity_nt) = activity_nt else {
        return Decision::Run;
    };
    if policy.action == DisturbanceAction::Off || activity_nt <= policy.threshold_nt {
        return Decision::Run;
    }
    match policy.action {
        DisturbanceAction::Off => Decision::Run,
        DisturbanceAction::Skip => Decision::Skip {
            activity_nt,
            postponed_too_long: false,
        },
        DisturbanceAction::Postpone => {
            let until = now.checked_add(policy.postpone_step).ok();
            let limit = scheduled.checked_add(policy.postpone_max).ok();
            match (until, limit) {
                (Some(until), Some(limit)) if until <= limit => {
                    Decision::Postpone { until, activity_nt }
                }
                _ => Decision::Skip {
                    activity_nt,
                    postponed_too_long: true,
                },
            }
        }
    }
}
