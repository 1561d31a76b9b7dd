//! The long-running service: nightly observations at the configured local times, with the
//! disturbance rule, retries after a failure and the policy for runs missed while down.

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

/// The daemon's link to its supervisor (systemd) and the status file.
pub trait Supervisor: Send + Sync {
    /// Tells the supervisor that the daemon is up.
    fn ready(&self);
    /// Gives a sign of life, at least once every watchdog interval.
    fn alive(&self, status: &str);
    /// Tells the supervisor that the daemon is stopping.
    fn stopping(&self);
    /// An observation has ended and what came of it is stored: the moment to send it on.
    /// Must return at once (the daemon waits for it); by default nothing.
    fn stored(&self) {}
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
    let mut pending = daemon.catch_up().await?;
    supervisor.ready();
    loop {
        let Some(job) = pending.or_else(|| daemon.next_scheduled()) else {
            tracing::error!("the schedule never fires again");
            break;
        };
        pending = Some(job);
        match daemon.wait_for(&job, &mut stop).await? {
            Waited::Due => {}
            Waited::NotYet => continue,
            Waited::Stop => break,
        }
        match daemon.screen(&job).await? {
            Screened::Observe => {}
            Screened::Then(next) => {
                pending = next;
                continue;
            }
        }
        pending = daemon.observe(&job, &stop, &mut progress).await?;
        if *stop.borrow() {
            break;
        }
    }
    supervisor.stopping();
    daemon.set_state("stopped", None, None).await?;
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
        })
    }

    fn now(&self) -> Timestamp {
        timestamp(self.station.clock.now())
    }

    /// Writes the daemon's state to the status table.
    async fn set_state(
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

    /// Records, as at `at`, a run the schedule did not observe (skipped or postponed).
    async fn record_unobserved(
        &self,
        scheduled_at: Timestamp,
        at: Timestamp,
        outcome: store::Outcome,
        reason: String,
    ) -> StoreResult<()> {
        self.station
            .store
            .record_attempt(&store::Attempt {
                scheduled_at: Some(scheduled_at),
                at,
                outcome,
                stage: Stage::Schedule.as_str().into(),
                reason,
                observation_id: None,
            })
            .await
            .map(|_| ())
    }

    /// Records the observations a killed daemon left open as aborted, and the runs missed
    /// while it was down as skipped; returns the missed run to catch up on, if the policy
    /// keeps one.
    async fn catch_up(&self) -> StoreResult<Option<Pending>> {
        let now = self.now();
        let store = self.station.store;
        for id in store.recover(now).await? {
            tracing::warn!(
                "observation {id} was interrupted (daemon killed?): recorded as aborted"
            );
        }
        let (policy, window) = self.missed;
        let missed = missed_runs(
            &self.schedule,
            store.last_handled_schedule().await?,
            now,
            policy,
            window,
        );
        for at in &missed.skipped {
            let reason = "missed while the daemon was down".to_string();
            self.record_unobserved(*at, now, store::Outcome::Skipped, reason)
                .await?;
        }
        Ok(missed.run.map(|scheduled| Pending {
            scheduled,
            trigger: store::Trigger::CatchUp,
            attempt: 1,
            not_before: now,
        }))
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
    async fn wait_for(
        &self,
        job: &Pending,
        stop: &mut watch::Receiver<bool>,
    ) -> StoreResult<Waited> {
        let status = format!(
            "idle; next observation {} ({:?})",
            job.not_before, job.trigger
        );
        self.set_state("idle", Some(status.clone()), Some(job.not_before))
            .await?;
        self.supervisor.alive(&status);
        let wait = (job.not_before - self.now()).as_secs_f64();
        if wait > 0.0 {
            let real_step = self.station.clock.real_duration(wait).min(HEARTBEAT);
            tokio::select! {
                _ = tokio::time::sleep(real_step) => {}
                _ = stop.changed() => {}
            }
        }
        Ok(if *stop.borrow() {
            Waited::Stop
        } else if wait > 0.0 {
            Waited::NotYet
        } else {
            Waited::Due
        })
    }

    /// Applies the disturbance rule to the due `job`: a disturbed field postpones or skips it.
    async fn screen(&self, job: &Pending) -> StoreResult<Screened> {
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
            Decision::Run => Ok(Screened::Observe),
            Decision::Postpone { until, activity_nt } => {
                tracing::info!("field disturbed ({activity_nt:.1} nT): postponed to {until}");
                let reason = format!("field disturbed: {activity_nt:.1} nT range");
                self.record_unobserved(job.scheduled, now, store::Outcome::Postponed, reason)
                    .await?;
                Ok(Screened::Then(Some(Pending {
                    trigger: store::Trigger::Postponed,
                    not_before: until,
                    ..*job
                })))
            }
            Decision::Skip { activity_nt, .. } => {
                tracing::info!(
                    "field disturbed ({activity_nt:.1} nT): run of {} skipped",
                    job.scheduled
                );
                let reason = format!("field disturbed: {activity_nt:.1} nT range");
                self.record_unobserved(job.scheduled, now, store::Outcome::Skipped, reason)
                    .await?;
                Ok(Screened::Then(None))
            }
        }
    }

    /// Observes `job`; returns the retry to work on next after a failure, if one is left.
    async fn observe(
        &self,
        job: &Pending,
        stop: &watch::Receiver<bool>,
        progress: &mut impl FnMut(Progress),
    ) -> StoreResult<Option<Pending>> {
        let detail = format!("scheduled {}", job.scheduled);
        self.set_state("observing", Some(detail), None).await?;
        self.supervisor.alive("observing");
        let run = Run {
            trigger: job.trigger,
            scheduled_at: Some(job.scheduled),
            attempt: job.attempt,
        };
        let outcome = self.station.observe(run, stop.clone(), progress).await?;
        self.supervisor.stored();
        Ok(match outcome {
            Outcome::Complete { id, .. } => {
                tracing::info!("observation {id} complete");
                None
            }
            Outcome::Aborted { reason, .. } => {
                tracing::warn!("observation aborted: {reason}");
                None
            }
            Outcome::Failed { stage, error } => {
                let reason = describe(&error);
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
        })
    }
}
