//! One observation, start to finish: it is planned (pre-checks, prediction, positions), run
//! (the sequence on the instrument, F for every reading, the reduction) and persisted (one
//! transaction in the store). Whatever happens, the store ends with either the whole
//! observation or an explicit failed or aborted record, written from one place.

use crate::clock::Clock;
use crate::error::{ObservationError, Stage, StationError, describe};
use crate::planning::{Failure, Prepared};
use crate::runner::{Progress, RunSettings, run_sequence};
use crate::scalar::ScalarFiles;
use diflux_config::{Config, ScalarSource};
use diflux_devices::Devices;
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig};
use diflux_model::time::{timestamp, unix_seconds};
use diflux_pipeline::{self as pipeline, ReducedSet};
use diflux_protocol::fluxgate::FluxgateProfile;
use diflux_sequencer::{Observation, Prediction, SequenceError, Sequencer};
use diflux_store::{self as store, Store};
use jiff::Timestamp;
use std::sync::Mutex;
use tokio::sync::watch;

pub use crate::planning::{ExpectedMark, mark_plan, park_pose};

/// The station's parts that an observation uses.
pub struct Station<'a, C: Clock> {
    /// The configuration it runs with.
    pub config: &'a Config,
    /// The instrument's devices.
    pub devices: &'a Devices,
    /// The profile of the fluxgate electronics, whose sample rate turns
    /// `plan.fluxgate_average_s` into a sample count.
    pub fluxgate: &'a FluxgateProfile,
    /// The database the observations are stored in.
    pub store: &'a Store,
    /// The variometer's daily files.
    pub variometer: &'a Mutex<Variometer>,
    /// The clock the instrument runs on.
    pub clock: &'a C,
    /// The software version recorded with every observation.
    pub software_version: &'a str,
}

/// The reason an observation runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// What started it: the schedule, a retry, an operator.
    pub trigger: store::Trigger,
    /// The scheduled time it serves, if any.
    pub scheduled_at: Option<Timestamp>,
    /// Which attempt at that time it is, 1 for the first.
    pub attempt: u32,
}

/// How an observation ended.
#[derive(Debug)]
pub enum Outcome {
    /// The observation was stored complete.
    Complete {
        /// Its id in the store.
        id: store::ObservationId,
        /// Its sets and their reductions.
        sets: Vec<ReducedSet>,
        /// The instrument time it took (s).
        instrument_time_s: f64,
        /// How many moves the motors made.
        moves: usize,
        /// Where the field was predicted.
        prediction: Prediction,
    },
    /// The observation was refused before the instrument moved, or failed during the run; it
    /// is recorded as a failed attempt.
    Failed {
        /// Where it failed.
        stage: Stage,
        /// Why it failed.
        error: ObservationError,
    },
    /// The observation was stopped on request (shutdown) and is recorded as aborted.
    Aborted {
        /// Where it was stopped.
        stage: Stage,
        /// Why it was stopped.
        reason: String,
    },
}

/// A result whose only error is the database's: whatever else happens to an observation is
/// its outcome.
pub type StoreResult<T> = Result<T, store::StoreError>;

/// Returns the variometer source a configuration describes.
pub fn variometer_source(config: &Config) -> Result<Variometer, StationError> {
    let v = &config.variometer;
    let pattern = v.pattern().map_err(StationError::VariometerPattern)?;
    Ok(Variometer::new(VariometerConfig {
        dir: v.directory.clone(),
        pattern,
        iaga: config.station.iaga_code.clone(),
        // One-minute variometer files bridge one lost minute, one-second files a few seconds.
        gaps: GapLimits::for_interval(v.cadence.interval().as_secs_f64()),
    })
    // The files' column letters decide which column is which; the configured orientation
    // must agree with them.
    .with_orientation(pipeline::variometer_orientation(config)))
}

/// An observation measured and reduced, ready to be stored.
struct Reduced {
    completed: store::CompletedObservation,
    sets: Vec<ReducedSet>,
    instrument_time_s: f64,
    moves: usize,
    prediction: Prediction,
}

/// How a begun observation ended, before anything about its end is stored.
enum Ended {
    Reduced(Reduced),
    Failed(Failure),
    Aborted { stage: Stage, reason: String },
}

/// What the store is to record of an observation.
enum Record {
    /// The observation was refused before it began, which is recorded as an attempt.
    Refused(Failure),
    /// The observation began as `id` and ended so.
    Ended(store::ObservationId, Ended),
}

impl<C: Clock> Station<'_, C> {
    pub(crate) fn now(&self) -> Timestamp {
        timestamp(self.clock.now())
    }

    pub(crate) fn variometer_at(&self, t: f64) -> Option<[f64; 3]> {
        let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
        v.vector_at(timestamp(t)).ok().map(|x| x.vector)
    }

    /// Waits until the scalar files hold F at or after the last reading of `observation`, for as
    /// long as it may still arrive (`scalar.max_staleness_s` after that reading): the file of
    /// the current day is written with a delay, one-minute files by up to a minute. Returns
    /// false when a stop was requested meanwhile.
    async fn await_scalar(
        &self,
        files: &mut ScalarFiles,
        observation: &Observation,
        stop: watch::Receiver<bool>,
    ) -> bool {
        const POLL_S: f64 = 5.0;
        let Some(last) = observation
            .sets
            .iter()
            .flat_map(|s| &s.readings)
            .map(|r| r.measurement.time)
            .reduce(f64::max)
        else {
            return true;
        };
        let mut told = false;
        loop {
            let now = self.clock.now();
            match files.latest(timestamp(now)) {
                Ok(Some(t)) if unix_seconds(t) >= last => return true,
                // Waiting would not mend a file that does not read; the lookups name it.
                Err(_) => return true,
                _ if !files.may_still_arrive(last, now) => return true,
                _ => {}
            }
            if *stop.borrow() {
                return false;
            }
            if !told {
                tracing::info!(
                    "waiting for the scalar files to reach {} (the last reading)",
                    timestamp(last)
                );
                told = true;
            }
            self.clock.sleep(POLL_S).await;
        }
    }

    /// Runs one observation and stores it, or the reason it failed or was stopped. Errors
    /// are only the database's; everything else is an outcome.
    pub async fn observe(
        &self,
        run: Run,
        stop: watch::Receiver<bool>,
        progress: impl FnMut(Progress),
    ) -> StoreResult<Outcome> {
        let record = match self.prepare().await? {
            Err(refusal) => Record::Refused(refusal),
            Ok(prepared) => {
                let id = self
                    .store
                    .begin_observation(&self.new_observation(&run))
                    .await?;
                Record::Ended(id, self.carry_out(prepared, stop, progress).await)
            }
        };
        self.persist(&run, record).await
    }

    /// Returns the observation's row as it begins.
    fn new_observation(&self, run: &Run) -> store::NewObservation {
        store::NewObservation {
            scheduled_at: run.scheduled_at,
            trigger: run.trigger,
            attempt: run.attempt,
            started_at: self.now(),
            station: self.config.station.iaga_code.clone(),
            config_text: self.config.source_text().to_string(),
            software_version: self.software_version.to_string(),
        }
    }

    /// Runs the planned sequence on the instrument, gives every reading its F and reduces the
    /// sets. Nothing is stored here.
    async fn carry_out(
        &self,
        prepared: Prepared,
        stop: watch::Receiver<bool>,
        progress: impl FnMut(Progress),
    ) -> Ended {
        let Prepared {
            plan,
            prediction,
            stored_plan,
            reduce_settings,
            recent,
            mut scalar_files,
        } = prepared;
        let outcome = run_sequence(
            Sequencer::new(plan, prediction),
            self.devices,
            self.clock,
            RunSettings::from_config(self.config, self.fluxgate),
            stop.clone(),
            progress,
        )
        .await;
        match outcome.error {
            Some(SequenceError::Stopped(reason)) if reason.starts_with("shutdown") => {
                return Ended::Aborted {
                    stage: Stage::Sequence,
                    reason,
                };
            }
            Some(error) => {
                return Ended::Failed(Failure::at(
                    Stage::Sequence,
                    ObservationError::Sequence(error),
                ));
            }
            None => {}
        }
        let mut observation = outcome.observation;
        if let Err(ended) = self
            .attach_scalar(&mut observation, scalar_files.as_mut(), stop)
            .await
        {
            return ended;
        }
        let sets = pipeline::reduce_observation(
            &observation,
            &reduce_settings,
            &|t| self.variometer_at(t),
            &recent,
        );
        let completed = pipeline::completed_observation(
            &observation,
            &sets,
            stored_plan,
            &reduce_settings,
            self.now(),
            outcome.instrument_time_s,
        );
        Ended::Reduced(Reduced {
            completed,
            sets,
            instrument_time_s: outcome.instrument_time_s,
            moves: observation.moves,
            prediction,
        })
    }

    /// Gives every reading the F it is reduced with, when that comes from the scalar files
    /// (once they have caught up with the last reading) or from the variometer's F column; a
    /// scalar magnetometer device gave its F with each reading already.
    async fn attach_scalar(
        &self,
        observation: &mut Observation,
        scalar_files: Option<&mut ScalarFiles>,
        stop: watch::Receiver<bool>,
    ) -> Result<(), Ended> {
        if let Some(files) = scalar_files {
            if !self.await_scalar(files, observation, stop).await {
                return Err(Ended::Aborted {
                    stage: Stage::Scalar,
                    reason: "shutdown requested while waiting for the scalar files".into(),
                });
            }
            // Every reading needs its F: a set reduced with some of them missing would store a
            // baseline the station's own record does not support.
            pipeline::scalar_from(observation, &mut |t| {
                files.f_at(t).map_err(|e| describe(&e))
            })
            .map_err(|reason| {
                Ended::Failed(Failure::at(
                    Stage::Scalar,
                    ObservationError::MissingScalar(reason),
                ))
            })?;
        }
        if self.config.scalar.source == ScalarSource::Variometer {
            let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
            for set in &mut observation.sets {
                for r in &mut set.readings {
                    r.measurement.scalar_nt = v.element_at('F', timestamp(r.measurement.time)).ok();
                }
            }
        }
        Ok(())
    }

    /// Stores how the observation ended, the one place that does, and returns its outcome.
    /// A failure is not logged here: the caller reports the outcome (the daemon with its
    /// retry, `observe` as its error), and the operator reads it once.
    async fn persist(&self, run: &Run, record: Record) -> StoreResult<Outcome> {
        match record {
            Record::Refused(Failure { stage, error }) => {
                let reason = describe(&error);
                let attempt = self.failed_attempt(run, stage, reason, None);
                self.store.record_attempt(&attempt).await?;
                Ok(Outcome::Failed { stage, error })
            }
            Record::Ended(id, Ended::Failed(Failure { stage, error })) => {
                let reason = describe(&error);
                self.store
                    .fail_observation(id, self.now(), stage.as_str(), &reason)
                    .await?;
                Ok(Outcome::Failed { stage, error })
            }
            Record::Ended(id, Ended::Aborted { stage, reason }) => {
                self.store
                    .abort_observation(id, self.now(), stage.as_str(), &reason)
                    .await?;
                Ok(Outcome::Aborted { stage, reason })
            }
            Record::Ended(id, Ended::Reduced(reduced)) => {
                self.store
                    .finish_observation(id, &reduced.completed)
                    .await?;
                if let Some(e) = reduced.sets.iter().find_map(|s| s.exact.as_ref().err()) {
                    let reason = format!(
                        "a set could not be reduced (raw readings kept for reprocess): {e}"
                    );
                    let attempt = self.failed_attempt(run, Stage::Reduction, reason, Some(id));
                    self.store.record_attempt(&attempt).await?;
                }
                Ok(Outcome::Complete {
                    id,
                    sets: reduced.sets,
                    instrument_time_s: reduced.instrument_time_s,
                    moves: reduced.moves,
                    prediction: reduced.prediction,
                })
            }
        }
    }

    /// Returns a failed attempt at `run`, dated now.
    fn failed_attempt(
        &self,
        run: &Run,
        stage: Stage,
        reason: String,
        observation_id: Option<store::ObservationId>,
    ) -> store::Attempt {
        store::Attempt {
            scheduled_at: run.scheduled_at,
            at: self.now(),
            outcome: store::Outcome::Failed,
            stage: stage.as_str().into(),
            reason,
            observation_id,
        }
    }
}
