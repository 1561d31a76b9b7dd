//! Planning an observation before the instrument moves: the pre-checks, the field predicted
//! from the last baseline, where the mark is expected, the positions, and whether the
//! fluxgate's scale value is measured tonight or known from recent sets.

use crate::clock::Clock;
use crate::error::{ObservationError, Stage};
use crate::observation::{Station, StoreResult};
use crate::runner::axis_travel;
use crate::scalar::ScalarFiles;
use diflux_config::{PositionOrder, ScalarSource};
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_tau};
use diflux_model::{Field, Position};
use diflux_pipeline::quality::EarlierSet;
use diflux_pipeline::{self as pipeline, ReduceSettings, reduce_settings};
use diflux_sequencer::{MarkPlan, Order, Plan, Prediction, Strategy, Travel};
use diflux_store as store;
use std::f64::consts::PI;

/// How many times the pre-check probes the devices before it calls those still failing
/// down. A garbled reply, a busy exception or a late reply now and then is common on a
/// shared RS-485 bus and must not cost the night; a device that fails three probes in a row
/// is not answering.
pub(crate) const PROBE_ATTEMPTS: u32 = 3;

/// The pause between two probes of the pre-check, in instrument seconds: long enough for a
/// bus to fall quiet after a late reply and for a busy device to finish what it was doing.
pub(crate) const PROBE_PAUSE_S: f64 = 2.0;

/// An observation's failure with the stage it happened at.
#[derive(Debug)]
pub(crate) struct Failure {
    pub(crate) stage: Stage,
    pub(crate) error: ObservationError,
}

impl Failure {
    pub(crate) fn at(stage: Stage, error: impl Into<ObservationError>) -> Self {
        Self {
            stage,
            error: error.into(),
        }
    }
}

/// What an observation will do, decided before the instrument moves.
pub(crate) struct Prepared {
    /// What the sequencer is to do.
    pub(crate) plan: Plan,
    /// The field it points by.
    pub(crate) prediction: Prediction,
    /// The plan as the store records it.
    pub(crate) stored_plan: store::Plan,
    /// How the sets will be reduced.
    pub(crate) reduce_settings: ReduceSettings,
    /// The recent sets the quality checks compare with.
    pub(crate) recent: Vec<EarlierSet>,
    /// The scalar files, when F comes from them.
    pub(crate) scalar_files: Option<ScalarFiles>,
}

/// The raw circle readings at which the mark is expected tonight (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpectedMark {
    /// The reading in the upright face.
    pub upright: f64,
    /// The reading in the inverted face, when known; otherwise the upright reading + 180° is
    /// used.
    pub inverted: Option<f64>,
}

/// Returns where the instrument parks (raw circle φ, β): the line of sight up, in the azimuth
/// where the upright mark is expected, so that the next observation starts a quarter turn of
/// β away from its first mark-scan stop.
pub fn park_pose(expected: ExpectedMark) -> (f64, f64) {
    (wrap_tau(expected.upright), PI / 2.0)
}

/// Returns the mark plan of a `[mark]` configuration: the fine scan around the expected
/// readings, with the wide scan as the fallback.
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
    /// Plans the observation: the pre-checks, the prediction, the mark scan and the positions,
    /// and whether the fluxgate's scale value is measured or known. A refusal names its stage.
    pub(crate) async fn prepare(&self) -> StoreResult<Result<Prepared, Failure>> {
        let mut scalar_files = match ScalarFiles::from_config(self.config) {
            Ok(files) => files,
            Err(e) => return Ok(Err(Failure::at(Stage::Config, e))),
        };
        let travel = match self.pre_check(scalar_files.as_mut()).await {
            Ok(travel) => travel,
            Err(e) => return Ok(Err(Failure::at(Stage::PreCheck, e))),
        };
        let (prediction, basis, recent) = self.prediction(scalar_files.as_mut()).await?;
        let Some(expected_mark) = self.expected_mark_circle().await? else {
            return Ok(Err(Failure::at(
                Stage::Config,
                ObservationError::NoExpectedMark,
            )));
        };
        let mut plan = self.plan(expected_mark, travel);
        let mut reduce_settings = reduce_settings(self.config);
        if let Some(known) = self.known_scale(&recent) {
            plan.scale_offset = 0.0;
            reduce_settings.fluxgate_scale = known.value;
        }
        let stored_plan = self.stored_plan(&plan, &prediction, basis);
        Ok(Ok(Prepared {
            plan,
            prediction,
            stored_plan,
            reduce_settings,
            recent,
            scalar_files,
        }))
    }

    /// Checks that the variometer record (and the scalar files, when F comes from them) is
    /// fresh, that every device answers and that the instrument is level enough, then reads
    /// where the axes' travel ends.
    async fn pre_check(
        &self,
        scalar: Option<&mut ScalarFiles>,
    ) -> Result<Travel, ObservationError> {
        let now = self.now();
        let limit_s = self.config.variometer.max_staleness_s;
        let latest = {
            let mut v = self.variometer.lock().unwrap_or_else(|p| p.into_inner());
            v.latest_sample(now, 2)
                .map_err(ObservationError::Variometer)?
        };
        match latest {
            None => {
                return Err(ObservationError::NoVariometerData {
                    directory: self.config.variometer.directory.clone(),
                });
            }
            Some(at) if (now - at).as_secs_f64() > limit_s => {
                return Err(ObservationError::StaleVariometer {
                    at,
                    age_s: (now - at).as_secs_f64(),
                    limit_s,
                });
            }
            Some(_) => {}
        }
        if let Some(files) = scalar {
            files.check_fresh(now)?;
        }
        self.devices_answering().await?;
        let tilt = self.devices.inclinometer.read().await?;
        let limit = self.config.instrument.max_tilt_arcsec * ARCSEC;
        if tilt.along.abs() > limit || tilt.across.abs() > limit {
            return Err(ObservationError::Tilted {
                along_arcsec: tilt.along / ARCSEC,
                across_arcsec: tilt.across / ARCSEC,
                limit_arcsec: limit / ARCSEC,
            });
        }
        Ok(axis_travel(self.devices).await?)
    }

    /// Probes every device until all answer without a fault, at most [`PROBE_ATTEMPTS`]
    /// times [`PROBE_PAUSE_S`] of instrument time apart, and fails with the last probe's
    /// report when some device failed every one of them.
    async fn devices_answering(&self) -> Result<(), ObservationError> {
        let mut attempt = 1;
        loop {
            let report = diflux_devices::probe_devices(self.devices).await;
            if report.ok() {
                if attempt > 1 {
                    tracing::info!("pre-check: every device answered at probe {attempt}");
                }
                return Ok(());
            }
            if attempt == PROBE_ATTEMPTS {
                return Err(ObservationError::DevicesFailing { report });
            }
            let failing: Vec<&str> = report.failures().map(|r| r.device.as_str()).collect();
            tracing::info!(
                "pre-check: {} did not answer or reported a fault; probing again in \
                 {PROBE_PAUSE_S} s (probe {attempt} of {PROBE_ATTEMPTS})",
                failing.join(", ")
            );
            self.clock.sleep(PROBE_PAUSE_S).await;
            attempt += 1;
        }
    }

    /// Returns the newest F of the configured scalar source at the DI pier, for pointing the
    /// first night, or `None` when the source has none yet.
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

    /// Predicts the field now from the last good baseline and the variometer, or else from the
    /// first night's configured values (F from the scalar source, else a mid-latitude 50 000 nT: F only turns residuals into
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

    /// Returns the fluxgate scale value this observation can reduce with instead of measuring
    /// it: with `plan.scale_interval_days`, the median of what the recent sets measured in that
    /// many days, or `None` when scale readings are due.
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

    /// Returns where the line of sight met the mark last time, upright and (when stored)
    /// inverted, or else the configured upright value.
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
}
