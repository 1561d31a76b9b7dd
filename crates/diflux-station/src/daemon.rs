//! The long-running service: nightly observations at the configured local times, with the
//! disturbance rule, retries after a failure and the policy for runs missed while down.
//!
//! The daemon outlives its database's refusals (another program holding the write lock, a
//! full disk): it logs the first refusal and the return, keeps its schedule, shows the
//! trouble to its supervisor, and what it could not write waits in the store's journal,
//! which it stores at start-up, before and after each observation and at each heartbeat.

use crate::clock::Clock;
use crate::error::{Stage, StationError, describe};
use crate::observation::{Outcome, Run, Station, StoreResult};
use crate::runner::Progress;
use diflux_model::time::timestamp;
use diflux_schedule::{
    Decision, DisturbancePolicy, MissedRunPolicy, RetryPolicy, Schedule, decide, missed_runs,
};
use diflux_store::{self as store, DaemonState};
use jiff::{SignedDuration, Timestamp};
use tokio::sync::watch;
use upkeep::Upkeep;

mod upkeep;

/// The daemon's link to its supervisor (systemd) and the status file.
pub trait Supervisor: Send + Sync {
    /// Tells the supervisor that the daemon is up.
    fn ready(&self);
    /// Gives a sign of life, at least once every watchdog interval.
    fn alive(&self, status: &str);
    /// Tells the supervisor that the daemon is stopping.
    fn stopping(&self);
}

/// How often the daemon shows a sign of life while it waits (wall clock).
pub const HEARTBEAT: std::time::Duration = std::time::Duration::from_secs(15);

/// One scheduled run the daemon is working on.
#[derive(Debug, Clone, Copy)]
struct Pending {
    scheduled: Timestamp,
    trigger: store::Trigger,
    attempt: u32,
    /// Not before this instant (retries and postponements).
    not_before: Timestamp,
}

/// What the wait for a run came to.
enum Waited {
    /// The run is due now.
    Due,
    /// A heartbeat went by; the run is still ahead.
    NotYet,
    /// A stop was requested.
    Stop,
}

/// What the disturbance rule made of a due run.
enum Screened {
    /// The field is quiet enough: observe.
    Observe,
    /// The run was postponed or skipped; this is the run to work on next, if any.
    Then(Option<Pending>),
}

/// Runs until `stop` turns true: observes at every scheduled time. A SIGTERM during an
/// observation ends it safely (park, aborted record) before the daemon returns.
pub async fn run<C: Clock, S: Supervisor>(
    station: &Station<'_, C>,
    supervisor: &S,
    mut stop: watch::Receiver<bool>,
    mut progress: impl FnMut(Progress),
) -> Result<(), StationError> {
    let daemon = Daemon::new(station, supervisor)?;
    let mut pending = daemon.catch_up().await;
    supervisor.ready();
    loop {
        let Some(job) = pending.or_else(|| daemon.next_scheduled()) else {
            tracing::error!("the schedule never fires again");
            break;
        };
        pending = Some(job);
        match daemon.wait_for(&job, &mut stop).await {
            Waited::Due => {}
            Waited::NotYet => continue,
            Waited::Stop => break,
        }
        match daemon.screen(&job).await {
            Screened::Observe => {}
            Screened::Then(next) => {
                pending = next;
                continue;
            }
        }
        pending = daemon.observe(&job, &stop, &mut progress).await;
        if *stop.borrow() {
            break;
        }
    }
    supervisor.stopping();
    daemon.set_state("stopped", None, None).await;
    Ok(())
}

/// The daemon's station, supervisor and policies, read once from the configuration.
struct Daemon<'s, 'a, C: Clock, S: Supervisor> {
    station: &'s Station<'a, C>,
    supervisor: &'s S,
    schedule: Schedule,
    retry: RetryPolicy,
    missed: (MissedRunPolicy, SignedDuration),
    disturbance: (DisturbancePolicy, SignedDuration),
    started_at: Timestamp,
    upkeep: Upkeep,
}

impl<'s, 'a, C: Clock, S: Supervisor> Daemon<'s, 'a, C, S> {
    fn new(station: &'s Station<'a, C>, supervisor: &'s S) -> Result<Self, StationError> {
        let config = station.config;
        Ok(Self {
            station,
            supervisor,
            schedule: config.schedule().map_err(StationError::Schedule)?,
            retry: config.retry_policy(),
            missed: config.missed_policy(),
            disturbance: config.disturbance_policy(),
            started_at: Timestamp::now(),
            upkeep: Upkeep::default(),
        })
    }

    fn now(&self) -> Timestamp {
        timestamp(self.station.clock.now())
    }

    /// Writes the daemon's state to the status table; a refusal is noted, not fatal.
    async fn set_state(&self, state: &str, detail: Option<String>, next_run_at: Option<Timestamp>) {
        let written = self.write_state(state, detail, next_run_at).await;
        self.upkeep.note_state_write(written);
    }

    async fn write_state(
        &self,
        state: &str,
        detail: Option<String>,
        next_run_at: Option<Timestamp>,
    ) -> StoreResult<()> {
        self.station
            .store
            .set_daemon_state(&DaemonState {
                pid: std::process::id(),
                software_version: self.station.software_version.to_string(),
                started_at: self.started_at,
                heartbeat_at: Timestamp::now(),
                state: state.to_string(),
                detail,
                next_run_at,
            })
            .await
    }

    /// Records, as at `at`, a run that was not observed at `stage` (skipped or postponed by
    /// the schedule, or failed before it began).
    async fn record_unobserved(
        &self,
        scheduled_at: Timestamp,
        at: Timestamp,
        outcome: store::Outcome,
        stage: Stage,
        reason: String,
    ) {
        let attempt = store::Attempt {
            scheduled_at: Some(scheduled_at),
            at,
            outcome,
            stage: stage.as_str().into(),
            reason,
            observation_id: None,
        };
        self.station.save(store::Entry::Attempt { attempt }).await;
    }

    /// Records the observations a killed daemon left open as aborted, and the runs missed
    /// while it was down as skipped; returns the missed run to catch up on, if the policy
    /// keeps one.
    async fn catch_up(&self) -> Option<Pending> {
        // The journal first: an observation it completes is not one recovery must abort.
        self.upkeep.replay(self.station.store).await;
        self.upkeep.recover(self.station.store, self.now()).await;
        let now = self.now();
        let last_handled = match self.station.store.last_handled_schedule().await {
            Ok(last) => last,
            Err(e) => {
                tracing::error!(
                    "the runs missed while the daemon was down cannot be found ({e}): none is \
                     caught up"
                );
                return None;
            }
        };
        let (policy, window) = self.missed;
        let missed = missed_runs(&self.schedule, last_handled, now, policy, window);
        for at in &missed.skipped {
            let reason = "missed while the daemon was down".to_string();
            self.record_unobserved(*at, now, store::Outcome::Skipped, Stage::Schedule, reason)
                .await;
        }
        missed.run.map(|scheduled| Pending {
            scheduled,
            trigger: store::Trigger::CatchUp,
            attempt: 1,
            not_before: now,
        })
    }

    /// Returns the next run of the schedule, if it fires again.
    fn next_scheduled(&self) -> Option<Pending> {
        self.schedule.next_after(self.now()).map(|at| Pending {
            scheduled: at,
            trigger: store::Trigger::Schedule,
            attempt: 1,
            not_before: at,
        })
    }

    /// Shows the daemon idle until `job`, then waits for it by at most one heartbeat.
    async fn wait_for(&self, job: &Pending, stop: &mut watch::Receiver<bool>) -> Waited {
        let mut status = format!(
            "idle; next observation {} ({:?})",
            job.not_before, job.trigger
        );
        self.set_state("idle", Some(status.clone()), Some(job.not_before))
            .await;
        self.upkeep.replay(self.station.store).await;
        if let Some(refusal) = self.upkeep.refusal() {
            status = format!("{status}; the database refuses writes: {refusal}");
        }
        self.supervisor.alive(&status);
        let wait = (job.not_before - self.now()).as_secs_f64();
        if wait > 0.0 {
            let real_step = self.station.clock.real_duration(wait).min(HEARTBEAT);
            tokio::select! {
                _ = tokio::time::sleep(real_step) => {}
                _ = stop.changed() => {}
            }
        }
        if *stop.borrow() {
            Waited::Stop
        } else if wait > 0.0 {
            Waited::NotYet
        } else {
            Waited::Due
        }
    }

    /// Applies the disturbance rule to the due `job`: a disturbed field postpones or skips it.
    async fn screen(&self, job: &Pending) -> Screened {
        let now = self.now();
        let (rule, window) = &self.disturbance;
        let activity = {
            let variometer = self.station.variometer;
            let mut v = variometer.lock().unwrap_or_else(|p| p.into_inner());
            v.activity(now - *window, now)
                .ok()
                .map(|a| a.range.iter().copied().fold(0.0, f64::max))
        };
        match decide(rule, activity, job.scheduled, now) {
            Decision::Run => Screened::Observe,
            Decision::Postpone { until, activity_nt } => {
                tracing::info!("field disturbed ({activity_nt:.1} nT): postponed to {until}");
                let reason = format!("field disturbed: {activity_nt:.1} nT range");
                let outcome = store::Outcome::Postponed;
                self.record_unobserved(job.scheduled, now, outcome, Stage::Schedule, reason)
                    .await;
                Screened::Then(Some(Pending {
                    trigger: store::Trigger::Postponed,
                    not_before: until,
                    ..*job
                }))
            }
            Decision::Skip { activity_nt, .. } => {
                tracing::info!(
                    "field disturbed ({activity_nt:.1} nT): run of {} skipped",
                    job.scheduled
                );
                let reason = format!("field disturbed: {activity_nt:.1} nT range");
                let outcome = store::Outcome::Skipped;
                self.record_unobserved(job.scheduled, now, outcome, Stage::Schedule, reason)
                    .await;
                Screened::Then(None)
            }
        }
    }

    /// Observes `job`; returns the retry to work on next after a failure, if one is left.
    async fn observe(
        &self,
        job: &Pending,
        stop: &watch::Receiver<bool>,
        progress: &mut impl FnMut(Progress),
    ) -> Option<Pending> {
        let detail = format!("scheduled {}", job.scheduled);
        self.set_state("observing", Some(detail), None).await;
        self.supervisor.alive("observing");
        // A kept observation still `running` in the database would keep the next from
        // beginning; and recovery must be done before this process begins one.
        self.upkeep.replay(self.station.store).await;
        self.upkeep.recover(self.station.store, self.now()).await;
        let run = Run {
            trigger: job.trigger,
            scheduled_at: Some(job.scheduled),
            attempt: job.attempt,
        };
        let outcome = self.station.observe(run, stop.clone(), progress).await;
        self.upkeep.replay(self.station.store).await;
        match outcome {
            Ok(Outcome::Complete { id, .. }) => {
                tracing::info!("observation {id} complete");
                None
            }
            Ok(Outcome::Aborted { reason, .. }) => {
                tracing::warn!("observation aborted: {reason}");
                None
            }
            Ok(Outcome::Failed { stage, error }) => self.retry(job, stage, &describe(&error)),
            Err(e) => {
                // Nothing was measured: the database refused the observation's start.
                let reason = format!("the database refused to begin the observation: {e}");
                let (scheduled, now) = (job.scheduled, self.now());
                let outcome = store::Outcome::Failed;
                self.record_unobserved(scheduled, now, outcome, Stage::Store, reason.clone())
                    .await;
                self.retry(job, Stage::Store, &reason)
            }
        }
    }

    /// Returns the retry of `job`, which failed at `stage` for `reason`, if one is left.
    fn retry(&self, job: &Pending, stage: Stage, reason: &str) -> Option<Pending> {
        let next = self.schedule.next_after(job.scheduled);
        match self
            .retry
            .next_retry(job.scheduled, job.attempt, self.now(), next)
        {
            Some(at) => {
                tracing::warn!("failed at {stage}: {reason}; retry at {at}");
                Some(Pending {
                    trigger: store::Trigger::Retry,
                    attempt: job.attempt + 1,
                    not_before: at,
                    ..*job
                })
            }
            None => {
                tracing::error!("failed at {stage}: {reason}; no retry left");
                None
            }
        }
    }
}
