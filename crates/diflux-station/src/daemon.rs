//! The long-running service: nightly observations at the configured local times, with the
//! disturbance rule, retries after a failure and the policy for runs missed while down. It
//! stops on request, re-reads its configuration between observations on request, shows a
//! sign of life at every step it takes, and observes each scheduled slot once, whatever the
//! clock does.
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
use std::sync::Mutex;
use std::time::Duration;
use tokio::sync::watch;
use upkeep::Upkeep;

mod upkeep;

/// The daemon's link to its supervisor (systemd) and the status file.
pub trait Supervisor: Send + Sync {
    /// Tells the supervisor that the daemon is up.
    fn ready(&self);
    /// Gives a sign of life: the daemon's loop went round or its observation took a step,
    /// it is now doing `status`, and it shows the next sign within `next_within` unless it
    /// is stuck.
    fn alive(&self, status: &str, next_within: Duration);
    /// Tells the supervisor that the daemon is stopping.
    fn stopping(&self);
    /// An observation has ended and what came of it is stored: the moment to send it on.
    /// Must return at once (the daemon waits for it); by default nothing.
    fn stored(&self) {}
}

/// How often the daemon shows a sign of life while it waits (wall clock).
pub const HEARTBEAT: Duration = Duration::from_secs(15);

/// The longest a round of the daemon's loop may take besides its wait: the database's
/// writes of the status and of a skipped or postponed run, each of which may wait out a
/// lock held by another program (the store's busy timeout) and a slow disk.
pub const LOOP_MARGIN: Duration = Duration::from_secs(30);

/// The longest the reads around one step of an observation may take besides the step's own
/// bound (a move's timeout, a settling time, an averaging): a few device requests, each
/// bounded by its driver's timeout and retries, and a database write.
pub const STEP_MARGIN: Duration = Duration::from_secs(15);

/// What the daemon is asked from outside while it runs.
pub struct Requests {
    /// Turns true when the daemon is to stop; an observation in progress ends safely
    /// (parked, recorded as aborted) first.
    pub stop: watch::Receiver<bool>,
    /// Changes when the daemon is to re-read its configuration: between observations, never
    /// during one.
    pub reload: watch::Receiver<()>,
}

/// How a run of the daemon ended.
#[derive(Debug)]
pub enum Exit {
    /// A stop was requested; the daemon's state says it stopped.
    Stopped,
    /// Re-reading the configuration was requested between observations: the caller reads
    /// it and runs the daemon again, with this to carry over.
    Reload(Resume),
}

/// What a daemon carries over into its next run when it re-reads its configuration: the
/// retry, postponed or caught-up run it was waiting for. A plain scheduled run is not
/// carried: the new schedule decides the next one.
#[derive(Debug)]
pub struct Resume {
    pending: Option<Pending>,
}

impl Resume {
    fn waiting_for(job: &Pending) -> Self {
        Self {
            pending: (job.trigger != store::Trigger::Schedule).then_some(*job),
        }
    }
}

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
    /// Re-reading the configuration was requested.
    Reload,
}

/// What the disturbance rule made of a due run.
enum Screened {
    /// The field is quiet enough: observe.
    Observe,
    /// The run was postponed or skipped; this is the run to work on next, if any.
    Then(Option<Pending>),
}

/// Runs until a stop is requested: observes at every scheduled time. A stop during an
/// observation ends it safely (park, aborted record) before the daemon returns. A reload
/// request returns between observations with what to carry into the next run; `resume` is
/// what an earlier run returned so, `None` at start-up (interrupted observations and runs
/// missed while down are then handled first).
pub async fn run<C: Clock, S: Supervisor>(
    station: &Station<'_, C>,
    supervisor: &S,
    requests: &mut Requests,
    resume: Option<Resume>,
    mut progress: impl FnMut(Progress),
) -> Result<Exit, StationError> {
    let daemon = Daemon::new(station, supervisor)?;
    let mut pending = match resume {
        None => daemon.catch_up().await,
        Some(resume) => daemon.resume(resume).await,
    };
    supervisor.ready();
    loop {
        let Some(job) = pending.or_else(|| daemon.next_scheduled()) else {
            tracing::error!("the schedule never fires again");
            break;
        };
        pending = Some(job);
        match daemon.wait_for(&job, requests).await {
            Waited::Due => {}
            Waited::NotYet => continue,
            Waited::Stop => break,
            Waited::Reload => return Ok(Exit::Reload(Resume::waiting_for(&job))),
        }
        match daemon.screen(&job).await {
            Screened::Observe => {}
            Screened::Then(next) => {
                daemon.handled(&job, next.as_ref());
                pending = next;
                continue;
            }
        }
        pending = daemon.observe(&job, &requests.stop, &mut progress).await;
        daemon.handled(&job, pending.as_ref());
        if *requests.stop.borrow() {
            break;
        }
    }
    supervisor.stopping();
    daemon.set_state("stopped", None, None).await;
    Ok(Exit::Stopped)
}

/// Returns the first slot of `schedule` after `now` that comes after `last_handled` too: a
/// clock stepped backwards must not bring back a slot already observed, skipped or given up.
fn next_slot(
    schedule: &Schedule,
    now: Timestamp,
    last_handled: Option<Timestamp>,
) -> Option<Timestamp> {
    schedule.next_after(last_handled.map_or(now, |last| last.max(now)))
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
    /// The latest scheduled slot that is done with: observed, skipped, or out of retries.
    last_handled: Mutex<Option<Timestamp>>,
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
            last_handled: Mutex::new(None),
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
        self.set_last_handled(last_handled);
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

    /// Continues after a reload with the run the last one was waiting for, if any.
    async fn resume(&self, resume: Resume) -> Option<Pending> {
        match self.station.store.last_handled_schedule().await {
            Ok(last) => self.set_last_handled(last),
            // The slots handled in this process are still known; only older ones could come
            // back, and only if the clock stepped back as well.
            Err(e) => tracing::error!("the last handled run cannot be read ({e})"),
        }
        resume.pending
    }

    /// Returns the next run of the schedule, if it fires again: the first slot after now
    /// that is not handled already.
    fn next_scheduled(&self) -> Option<Pending> {
        let last_handled = *self.last_handled.lock().unwrap_or_else(|p| p.into_inner());
        next_slot(&self.schedule, self.now(), last_handled).map(|at| Pending {
            scheduled: at,
            trigger: store::Trigger::Schedule,
            attempt: 1,
            not_before: at,
        })
    }

    /// Notes that `job` was worked on and `next` (a retry or a postponement of it, if any)
    /// follows: without one, its slot is done with.
    fn handled(&self, job: &Pending, next: Option<&Pending>) {
        if next.is_none_or(|n| n.scheduled != job.scheduled) {
            self.set_last_handled(Some(job.scheduled));
        }
    }

    /// Moves the latest handled slot on to `slot`, never back.
    fn set_last_handled(&self, slot: Option<Timestamp>) {
        let mut last = self.last_handled.lock().unwrap_or_else(|p| p.into_inner());
        *last = (*last).max(slot);
    }

    /// Shows the daemon idle until `job`, then waits for it by at most one heartbeat.
    async fn wait_for(&self, job: &Pending, requests: &mut Requests) -> Waited {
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
        self.supervisor.alive(&status, HEARTBEAT + LOOP_MARGIN);
        if requests.reload.has_changed().unwrap_or(false) {
            requests.reload.mark_unchanged();
            return Waited::Reload;
        }
        let wait = (job.not_before - self.now()).as_secs_f64();
        let mut reload = false;
        if wait > 0.0 {
            let real_step = self.station.clock.real_duration(wait).min(HEARTBEAT);
            tokio::select! {
                _ = tokio::time::sleep(real_step) => {}
                _ = changed(&mut requests.stop) => {}
                _ = changed(&mut requests.reload) => reload = true,
            }
        }
        if *requests.stop.borrow() {
            Waited::Stop
        } else if reload {
            Waited::Reload
        } else if wait > 0.0 {
            Waited::NotYet
        } else {
            Waited::Due
        }
    }

    /// The longest one step of an observation may take (wall clock): the slower axis's move
    /// timeout, then the longest wait the station's clock makes it do (a settling time, the
    /// fluxgate's averaging, a poll of the scalar files), and the reads around them.
    fn step_bound(&self) -> Duration {
        let devices = self.station.devices;
        let config = self.station.config;
        let moves = devices
            .azimuth
            .move_timeout
            .max(devices.elevation.move_timeout);
        let wait_s = [
            config.instrument.settle_time_s,
            config.mark.settle_time_s,
            config.plan.fluxgate_average_s,
            crate::observation::SCALAR_POLL_S,
        ]
        .into_iter()
        .fold(0.0, f64::max);
        moves + self.station.clock.real_duration(wait_s) + STEP_MARGIN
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
        let bound = self.step_bound();
        self.supervisor.alive("observing", bound);
        // A kept observation still `running` in the database would keep the next from
        // beginning; and recovery must be done before this process begins one.
        self.upkeep.replay(self.station.store).await;
        self.upkeep.recover(self.station.store, self.now()).await;
        let run = Run {
            trigger: job.trigger,
            scheduled_at: Some(job.scheduled),
            attempt: job.attempt,
        };
        // Every step of the observation is a sign of life, each promising the next within
        // the bound of one step.
        let alive = |p: Progress| {
            self.supervisor.alive("observing", bound);
            progress(p);
        };
        let outcome = self.station.observe(run, stop.clone(), alive).await;
        self.upkeep.replay(self.station.store).await;
        self.supervisor.stored();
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

/// Waits until `rx` changes; forever once its sender is gone (nobody can ask any more).
async fn changed<T>(rx: &mut watch::Receiver<T>) {
    if rx.changed().await.is_err() {
        std::future::pending::<()>().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(text: &str) -> Timestamp {
        text.parse().unwrap()
    }

    #[test]
    fn a_clock_stepped_back_does_not_bring_back_a_slot_already_handled() {
        let schedule = Schedule::parse(&["01:00", "03:00"], jiff::tz::TimeZone::UTC).unwrap();
        // Observed the 01:00 slot; the clock then went back to 00:50.
        let now = at("2026-12-12T00:50:00Z");
        let next = next_slot(&schedule, now, Some(at("2026-12-12T01:00:00Z")));
        assert_eq!(next, Some(at("2026-12-12T03:00:00Z")));
        // Nothing handled yet, or only earlier slots: the next slot after now.
        assert_eq!(
            next_slot(&schedule, now, None),
            Some(at("2026-12-12T01:00:00Z"))
        );
        assert_eq!(
            next_slot(&schedule, now, Some(at("2026-12-11T03:00:00Z"))),
            Some(at("2026-12-12T01:00:00Z"))
        );
    }
}
