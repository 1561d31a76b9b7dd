//! The long-running service: nightly observations at the configured local times, with the
//! disturbance rule, retries after a failure and the policy for runs missed while down.

use crate::clock::Clock;
use crate::observation::{Outcome, Run, Station};
use crate::runner::Progress;
use diflux_pipeline::timestamp;
use diflux_schedule::{Decision, decide, missed_runs};
use diflux_store::{self as store, DaemonState};
use jiff::Timestamp;
use tokio::sync::watch;

/// What the daemon tells its supervisor (systemd) and the status file.
pub trait Supervisor: Send + Sync {
    /// The daemon is up.
    fn ready(&self);
    /// A sign of life, at least every watchdog interval.
    fn alive(&self, status: &str);
    /// The daemon is stopping.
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

/// Runs until `stop` turns true: observes at every scheduled time. A SIGTERM during an
/// observation ends it safely (park, aborted record) before the daemon returns.
pub async fn run<C: Clock, S: Supervisor>(
    station: &Station<'_, C>,
    supervisor: &S,
    mut stop: watch::Receiver<bool>,
    mut progress: impl FnMut(Progress),
) -> Result<(), store::StoreError> {
    let config = station.config;
    let schedule = config
        .schedule()
        .map_err(|e| store::StoreError::Corrupt(e.to_string()))?;
    let retry = config.retry_policy();
    let (missed_policy, missed_window) = config.missed_policy();
    let (disturbance, disturbance_window) = config.disturbance_policy();
    let started_at = Timestamp::now();
    let pid = std::process::id();
    let state = |s: &str, detail: Option<String>, next: Option<Timestamp>| DaemonState {
        pid,
        software_version: station.software_version.to_string(),
        started_at,
        heartbeat_at: Timestamp::now(),
        state: s.to_string(),
        detail,
        next_run_at: next,
    };

    let now = timestamp(station.clock.now());
    let recovered = station.store.recover(now).await?;
    for id in &recovered {
        tracing::warn!("observation {id} was interrupted (daemon killed?): recorded as aborted");
    }
    let missed = missed_runs(
        &schedule,
        station.store.last_handled_schedule().await?,
        now,
        missed_policy,
        missed_window,
    );
    for at in &missed.skipped {
        station
            .store
            .record_attempt(&store::Attempt {
                scheduled_at: Some(*at),
                at: now,
                outcome: store::Outcome::Skipped,
                stage: "schedule".into(),
                reason: "missed while the daemon was down".into(),
                observation_id: None,
            })
            .await?;
    }
    let mut pending = missed.run.map(|scheduled| Pending {
        scheduled,
        trigger: store::Trigger::CatchUp,
        attempt: 1,
        not_before: now,
    });
    supervisor.ready();

    loop {
        let now = timestamp(station.clock.now());
        let job = match pending {
            Some(p) => p,
            None => match schedule.next_after(now) {
                Some(at) => Pending {
                    scheduled: at,
                    trigger: store::Trigger::Schedule,
                    attempt: 1,
                    not_before: at,
                },
                None => {
                    tracing::error!("the schedule never fires again");
                    break;
                }
            },
        };
        pending = Some(job);
        // Wait for the run, with signs of life.
        let status = format!(
            "idle; next observation {} ({:?})",
            job.not_before, job.trigger
        );
        station
            .store
            .set_daemon_state(&state("idle", Some(status.clone()), Some(job.not_before)))
            .await?;
        supervisor.alive(&status);
        let wait = (job.not_before - timestamp(station.clock.now())).as_secs_f64();
        if wait > 0.0 {
            let real_step = station.clock.real_duration(wait).min(HEARTBEAT);
            tokio::select! {
                _ = tokio::time::sleep(real_step) => {}
                _ = stop.changed() => {}
            }
            if *stop.borrow() {
                break;
            }
            continue;
        }
        if *stop.borrow() {
            break;
        }
        // The disturbance rule.
        let activity = {
            let mut v = station.variometer.lock().unwrap_or_else(|p| p.into_inner());
            v.activity(now - disturbance_window, now)
                .ok()
                .map(|a| a.range.iter().copied().fold(0.0, f64::max))
        };
        match decide(&disturbance, activity, job.scheduled, now) {
            Decision::Run => {}
            Decision::Postpone { until, activity_nt } => {
                tracing::info!("field disturbed ({activity_nt:.1} nT): postponed to {until}");
                station
                    .store
                    .record_attempt(&store::Attempt {
                        scheduled_at: Some(job.scheduled),
                        at: now,
                        outcome: store::Outcome::Postponed,
                        stage: "schedule".into(),
                        reason: format!("field disturbed: {activity_nt:.1} nT range"),
                        observation_id: None,
                    })
                    .await?;
                pending = Some(Pending {
                    trigger: store::Trigger::Postponed,
                    not_before: until,
                    ..job
                });
                continue;
            }
            Decision::Skip { activity_nt, .. } => {
                tracing::info!(
                    "field disturbed ({activity_nt:.1} nT): run of {} skipped",
                    job.scheduled
                );
                station
                    .store
                    .record_attempt(&store::Attempt {
                        scheduled_at: Some(job.scheduled),
                        at: now,
                        outcome: store::Outcome::Skipped,
                        stage: "schedule".into(),
                        reason: format!("field disturbed: {activity_nt:.1} nT range"),
                        observation_id: None,
                    })
                    .await?;
                pending = None;
                continue;
            }
        }
        station
            .store
            .set_daemon_state(&state(
                "observing",
                Some(format!("scheduled {}", job.scheduled)),
                None,
            ))
            .await?;
        supervisor.alive("observing");
        let run = Run {
            trigger: job.trigger,
            scheduled_at: Some(job.scheduled),
            attempt: job.attempt,
        };
        let outcome = station.observe(run, stop.clone(), &mut progress).await?;
        supervisor.stored();
        let now = timestamp(station.clock.now());
        pending = match outcome {
            Outcome::Complete { id, .. } => {
                tracing::info!("observation {id} complete");
                None
            }
            Outcome::Aborted { reason } => {
                tracing::warn!("observation aborted: {reason}");
                None
            }
            Outcome::Failed { stage, reason } => {
                let next = schedule.next_after(job.scheduled);
                match retry.next_retry(job.scheduled, job.attempt, now, next) {
                    Some(at) => {
                        tracing::warn!("failed at {stage}: {reason}; retry at {at}");
                        Some(Pending {
                            trigger: store::Trigger::Retry,
                            attempt: job.attempt + 1,
                            not_before: at,
                            ..job
                        })
                    }
                    None => {
                        tracing::error!("failed at {stage}: {reason}; no retry left");
                        None
                    }
                }
            }
        };
        if *stop.borrow() {
            break;
        }
    }
    supervisor.stopping();
    station
        .store
        .set_daemon_state(&state("stopped", None, None))
        .await?;
    Ok(())
}
