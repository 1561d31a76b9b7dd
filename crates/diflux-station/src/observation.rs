//! One observation, start to finish: pre-checks, prediction, the sequence on the instrument,
//! reduction with the station's data, and one transaction in the store. Whatever happens, the
//! store ends with either the whole observation or an explicit failed or aborted record.

use crate::clock::Clock;
use crate::runner::{Progress, RunSettings, axis_travel, run_sequence};
use crate::scalar::ScalarFiles;
use diflux_config::{Config, PositionOrder, ScalarSource};
use diflux_devices::Devices;
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig};
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_tau};
use diflux_model::time::{timestamp, unix_seconds};
use diflux_model::{Field, Position};
use diflux_pipeline::quality::EarlierSet;
use diflux_pipeline::{self as pipeline, ReducedSet, reduce_settings};
use diflux_sequencer::{
    MarkPlan, Observation, Order, Plan, Prediction, SequenceError, Sequencer, Strategy, Travel,
};
use diflux_store::{self as store, Store};
use jiff::Timestamp;
use std::f64::consts::PI;
use std::sync::Mutex;
use tokio::sync::watch;

/// Everything an observation needs from the station.
pub struct Station<'a, C: Clock> {
    /// The configuration it runs with.
    pub config: &'a Config,
    /// The instrument.
    pub devices: &'a Devices,
    /// The database.
    pub store: &'a Store,
    /// The variometer files.
    pub variometer: &'a Mutex<Variometer>,
    /// Instrument time.
    pub clock: &'a C,
    /// Recorded with every observation.
    pub software_version: &'a str,
}

/// Why the observation runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// Schedule, retry, manual...
    pub trigger: store::Trigger,
    /// The scheduled run it serves.
    pub scheduled_at: Option<Timestamp>,
    /// 1 for the first attempt.
    pub attempt: u32,
}

/// How an observation ended.
#[derive(Debug)]
pub enum Outcome {
    /// Stored complete.
    Complete {
        /// Its id.
        id: store::ObservationId,
        /// Its sets and their reductions.
        sets: Vec<ReducedSet>,
        /// Instrument time (s).
        instrument_time_s: f64,
        /// Motor moves.
        moves: usize,
        /// Where the field was predicted.
        prediction: Prediction,
    },
    /// Refused before the instrument moved, or failed during the run; recorded as an attempt.
    Failed {
        /// Where: `pre-check`, `config`, `sequence`, `scalar`...
        stage: String,
        /// Why.
        reason: String,
    },
    /// Stopped on request (shutdown); recorded as aborted.
    Aborted {
        /// Why.
        reason: String,
    },
}

/// A station failure that is not the observation's: the database itself.
pub type StoreResult<T> = Result<T, store::StoreError>;

/// The variometer source a configuration describes.
pub fn variometer_source(config: &Config) -> Result<Variometer, String> {
    let v = &config.variometer;
    let pattern = v
        .pattern()
        .map_err(|e| format!("variometer.file_pattern: {e}"))?;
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

/// Raw circle readings where the mark is expected tonight (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpectedMark {
    /// Upright face.
    pub upright: f64,
    /// Inverted face, when known; otherwise the upright reading + 180° is used.
    pub inverted: Option<f64>,
}

/// Where the instrument parks (raw circle φ, β): the line of sight up, in the azimuth where
/// the upright mark is expected, so that the next observation starts a quarter turn of β
/// away from its first mark-scan stop.
pub fn park_pose(expected: ExpectedMark) -> (f64, f64) {
    (wrap_tau(expected.upright), PI / 2.0)
}

/// The mark plan of a `[mark]` configuration: the fine scan around the expected readings,
/// the wide scan as the fallback.
pub fn mark_plan(mark: &diflux_config::Mark, expected: ExpectedMark) -> MarkPlan {
    MarkPlan {
        azimuth: mark.azimuth_deg * DEG,
        expected_circle: expected.upright,
        expected_inverted: expected.inverted,
        fine_half_width: 0.5 * mark.fine_scan_width_arcmin * ARCMIN,
        fine_steps: mark.fine_scan_steps as usize,
        half_width: 0.5 * mark.scan_width_arcmin * ARCMIN,
        steps: mark.scan_steps as usize,
        // Detector levels are fractions of full scale.
        min_signal: 0.05,
    }
}

impl<C: Clock> Station<'_, C> {
    fn now(&self) -> Timestamp {
        timestamp(self.clock.now())
    }

    fn variometer_at(&self, t: f64) -> Option<[f64; 3]> {
        let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
        v.vector_at(timestamp(t)).ok().map(|x| x.vector)
    }

    async fn fail(&self, stage: &str, reason: String, run: &Run) -> StoreResult<Outcome> {
        tracing::error!(stage, "{reason}");
        self.store
            .record_attempt(&store::Attempt {
                scheduled_at: run.scheduled_at,
                at: self.now(),
                outcome: store::Outcome::Failed,
                stage: stage.into(),
                reason: reason.clone(),
                observation_id: None,
            })
            .await?;
        Ok(Outcome::Failed {
            stage: stage.into(),
            reason,
        })
    }

    /// Devices answer, the instrument is level enough, the variometer record (and the scalar
    /// files, when F comes from them) are fresh.
    async fn pre_check(&self, scalar: Option<&mut ScalarFiles>) -> Result<(), String> {
        let now = self.now();
        let staleness = self.config.variometer.max_staleness_s;
        let latest = {
            let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
            v.latest_sample(now, 2)
                .map_err(|e| format!("variometer: {e}"))?
        };
        match latest {
            None => {
                return Err(format!(
                    "variometer: no data in {} for today or yesterday",
                    self.config.variometer.directory.display()
                ));
            }
            Some(t) if (now - t).as_secs_f64() > staleness => {
                return Err(format!(
                    "variometer: newest sample at {t} is {:.0} s old (limit {staleness} s)",
                    (now - t).as_secs_f64()
                ));
            }
            Some(_) => {}
        }
        if let Some(files) = scalar {
            files.check_fresh(now)?;
        }
        let report = diflux_devices::probe_devices(self.devices).await;
        if !report.ok() {
            let failed: Vec<String> = report.failures().map(|r| r.device.clone()).collect();
            return Err(format!(
                "devices not answering or reporting faults: {}\n{report}",
                failed.join(", ")
            ));
        }
        let tilt = self
            .devices
            .inclinometer
            .read()
            .await
            .map_err(|e| e.to_string())?;
        let limit = self.config.instrument.max_tilt_arcsec * ARCSEC;
        if tilt.along.abs() > limit || tilt.across.abs() > limit {
            return Err(format!(
                "tilt {:.0}″ along, {:.0}″ across exceeds {:.0}″: level the instrument",
                tilt.along / ARCSEC,
                tilt.across / ARCSEC,
                limit / ARCSEC
            ));
        }
        Ok(())
    }

    /// The newest F of the configured scalar source at the DI pier, for pointing the first
    /// night; `None` when the source has none yet.
    fn f_guess(&self, scalar: Option<&mut ScalarFiles>) -> Option<f64> {
        let now = self.now();
        let f = match self.config.scalar.source {
            ScalarSource::Device => self
                .devices
                .scalar
                .as_ref()
                .and_then(|s| s.latest())
                .map(|r| r.field_nt),
            ScalarSource::Files => scalar.and_then(|files| files.latest_f(now).ok().flatten()),
            ScalarSource::Variometer => {
                let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
                v.latest_element('F', now, 2).ok().flatten()
            }
        };
        f.map(|f| f + self.config.pier.delta_f_nt)
    }

    /// The field expected now: last good baseline plus the variometer, else the first night
    /// (F from the scalar source, else a mid-latitude 50 000 nT: F only turns residuals into
    /// angle corrections, and a few percent off makes those a few percent off).
    async fn prediction(
        &self,
        scalar: Option<&mut ScalarFiles>,
    ) -> StoreResult<(Prediction, store::PlanBasis, Vec<EarlierSet>)> {
        let now = self.clock.now();
        let recent = self.recent_sets().await?;
        if let (Some(last), Some(var)) = (recent.last(), self.variometer_at(now)) {
            let field = Field::from_vector(&last.baseline.field_vector(var));
            return Ok((
                Prediction {
                    declination: field.declination,
                    inclination: field.inclination,
                    intensity: field.intensity,
                },
                store::PlanBasis::LastBaseline,
                recent,
            ));
        }
        let first = &self.config.plan.first_night;
        let inclination = first.inclination_deg * DEG;
        Ok((
            Prediction {
                declination: first.declination_deg * DEG,
                inclination,
                intensity: self.f_guess(scalar).unwrap_or(50_000.0),
            },
            store::PlanBasis::Configured,
            recent,
        ))
    }

    /// The fluxgate scale value this observation can reduce with instead of measuring it:
    /// with `plan.scale_interval_days`, the median of what the recent sets measured in that
    /// many days; `None` when scale readings are due.
    fn known_scale(&self, recent: &[EarlierSet]) -> Option<pipeline::RecentScale> {
        let plan = &self.config.plan;
        if plan.scale_interval_days <= 0.0 || plan.scale_offset_arcmin == 0.0 {
            return None;
        }
        let known = pipeline::recent_scale(recent, self.clock.now(), plan.scale_interval_days);
        match known {
            Some(k) => tracing::info!(
                "no scale readings: fluxgate scale value {:.5}, the median of {} set(s) of the last {} days",
                k.value,
                k.sets,
                plan.scale_interval_days
            ),
            None => tracing::info!(
                "scale readings due: no set of the last {} days measured the fluxgate scale value",
                plan.scale_interval_days
            ),
        }
        known
    }

    async fn recent_sets(&self) -> StoreResult<Vec<EarlierSet>> {
        pipeline::recent_sets(self.store, self.now()).await
    }

    /// Where the line of sight met the mark last time, upright and (when stored) inverted,
    /// else the configured upright value.
    async fn expected_mark_circle(&self) -> StoreResult<Option<ExpectedMark>> {
        if let Some(last) = self.store.last_good_result().await?
            && let Some(set) = self.store.sets(last.observation_id).await?.first()
            && let Some(up) = set.readings.iter().find(|r| r.position == "MarkUp")
        {
            let down = set
                .readings
                .iter()
                .find(|r| r.position == "MarkDown")
                .map(|r| r.phi_rad)
                .filter(|phi| phi.is_finite());
            return Ok(Some(ExpectedMark {
                upright: up.phi_rad,
                inverted: down,
            }));
        }
        Ok(self.config.mark.expected_circle_deg.map(|d| ExpectedMark {
            upright: d * DEG,
            inverted: None,
        }))
    }

    fn plan(&self, expected: ExpectedMark, travel: Travel) -> Plan {
        let c = self.config;
        Plan {
            sets: c.plan.sets_per_observation as usize,
            readings_per_position: c.plan.readings_per_position as usize,
            linear_range_nt: c.instrument.fluxgate_linear_range_nt,
            max_repoints: 3,
            scale_offset: c.plan.scale_offset_arcmin * ARCMIN,
            strategy: Strategy::NearZero,
            order: match c.plan.order {
                PositionOrder::Halves => Order::Halves,
                PositionOrder::OneTour => Order::OneTour,
            },
            mark: mark_plan(&c.mark, expected),
            park: park_pose(expected),
            travel,
        }
    }

    fn stored_plan(
        &self,
        plan: &Plan,
        prediction: &Prediction,
        basis: store::PlanBasis,
    ) -> store::Plan {
        let mut positions = Vec::new();
        for set in 0..plan.sets {
            for p in Position::ALL {
                let (phi, beta) = p.nominal(prediction.declination, prediction.inclination);
                positions.push(store::PlannedPosition {
                    set_index: set as u32,
                    position: p.to_string(),
                    phi_rad: wrap_tau(phi),
                    beta_rad: beta,
                });
            }
        }
        store::Plan {
            basis,
            predicted_d_rad: prediction.declination,
            predicted_i_rad: prediction.inclination,
            sets: plan.sets as u32,
            readings_per_position: plan.readings_per_position as u32,
            positions,
        }
    }

    /// Waits until the scalar files hold F at or after the last reading of `observation`, for as
    /// long as it may still arrive (`scalar.max_staleness_s` after that reading): the file of
    /// the current day is written with a delay, one-minute files by up to a minute. False
    /// when a stop was requested meanwhile.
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

    /// Runs one observation. Errors are only the database's; everything else is an outcome.
    pub async fn observe(
        &self,
        run: Run,
        stop: watch::Receiver<bool>,
        progress: impl FnMut(Progress),
    ) -> StoreResult<Outcome> {
        let mut scalar_files = match ScalarFiles::from_config(self.config) {
            Ok(files) => files,
            Err(reason) => return self.fail("config", reason, &run).await,
        };
        if let Err(reason) = self.pre_check(scalar_files.as_mut()).await {
            return self.fail("pre-check", reason, &run).await;
        }
        let travel = match axis_travel(self.devices).await {
            Ok(travel) => travel,
            Err(e) => return self.fail("pre-check", e.to_string(), &run).await,
        };
        let (prediction, basis, recent) = self.prediction(scalar_files.as_mut()).await?;
        let Some(expected_mark) = self.expected_mark_circle().await? else {
            return self
                .fail(
                    "config",
                    "mark.expected_circle_deg is needed for the first observation".into(),
                    &run,
                )
                .await;
        };
        let mut plan = self.plan(expected_mark, travel);
        let mut reduce_settings = reduce_settings(self.config);
        if let Some(known) = self.known_scale(&recent) {
            plan.scale_offset = 0.0;
            reduce_settings.fluxgate_scale = known.value;
        }
        let stored_plan = self.stored_plan(&plan, &prediction, basis);
        let id = self
            .store
            .begin_observation(&store::NewObservation {
                scheduled_at: run.scheduled_at,
                trigger: run.trigger,
                attempt: run.attempt,
                started_at: self.now(),
                station: self.config.station.iaga_code.clone(),
                config_text: self.config.source_text().to_string(),
                software_version: self.software_version.to_string(),
            })
            .await?;
        let sample_rate_hz = 10.0;
        let settings = RunSettings {
            settle_s: self.config.instrument.settle_time_s,
            mark_settle_s: self.config.mark.settle_time_s,
            inclinometer_interval_s: self.config.instrument.inclinometer_interval_s,
            residual_sign: self.config.instrument.residual_sign as f64,
            fluxgate_samples: (self.config.plan.fluxgate_average_s * sample_rate_hz)
                .round()
                .clamp(1.0, 1000.0) as u16,
        };
        let stop_after_sequence = stop.clone();
        let outcome = run_sequence(
            Sequencer::new(plan, prediction),
            self.devices,
            self.clock,
            settings,
            stop,
            progress,
        )
        .await;
        if let Some(error) = outcome.error {
            let reason = error.to_string();
            return match error {
                SequenceError::Stopped(r) if r.starts_with("shutdown") => {
                    self.store
                        .abort_observation(id, self.now(), "sequence", &reason)
                        .await?;
                    Ok(Outcome::Aborted { reason })
                }
                _ => {
                    self.store
                        .fail_observation(id, self.now(), "sequence", &reason)
                        .await?;
                    Ok(Outcome::Failed {
                        stage: "sequence".into(),
                        reason,
                    })
                }
            };
        }
        let mut observation = outcome.observation;
        if let Some(files) = scalar_files.as_mut() {
            if !self
                .await_scalar(files, &observation, stop_after_sequence)
                .await
            {
                let reason = "shutdown requested while waiting for the scalar files".to_string();
                self.store
                    .abort_observation(id, self.now(), "scalar", &reason)
                    .await?;
                return Ok(Outcome::Aborted { reason });
            }
            // Every reading needs its F: a set reduced with some of them missing would store a
            // baseline the station's own record does not support.
            if let Err(reason) = pipeline::scalar_from(&mut observation, &mut |t| files.f_at(t)) {
                tracing::error!(stage = "scalar", "{reason}");
                self.store
                    .fail_observation(id, self.now(), "scalar", &reason)
                    .await?;
                return Ok(Outcome::Failed {
                    stage: "scalar".into(),
                    reason,
                });
            }
        }
        if self.config.scalar.source == ScalarSource::Variometer {
            let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
            for set in &mut observation.sets {
                for r in &mut set.readings {
                    r.measurement.scalar_nt = v.element_at('F', timestamp(r.measurement.time)).ok();
                }
            }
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
        self.store.finish_observation(id, &completed).await?;
        if let Some(e) = sets.iter().find_map(|s| s.exact.as_ref().err()) {
            self.store
                .record_attempt(&store::Attempt {
                    scheduled_at: run.scheduled_at,
                    at: self.now(),
                    outcome: store::Outcome::Failed,
                    stage: "reduction".into(),
                    reason: format!(
                        "a set could not be reduced (raw readings kept for reprocess): {e}"
                    ),
                    observation_id: Some(id),
                })
                .await?;
        }
        Ok(Outcome::Complete {
            id,
            sets,
            instrument_time_s: outcome.instrument_time_s,
            moves: observation.moves,
            prediction,
        })
    }
}
