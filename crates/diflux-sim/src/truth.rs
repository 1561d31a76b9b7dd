//! The simulator's truth, queryable in-process and written to `truth.json`.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use diflux_model::Field;
use diflux_model::angles::{ARCSEC, DEG};
use diflux_model::instrument::{InstrumentErrors, Pose};
use nalgebra::Vector3;
use serde::Serialize;

use crate::config::SimConfig;
use crate::station::field::FieldModel;
use crate::station::variometer::{Baseline, Variometer};
use crate::world::{ReadingTruth, World};

/// In-process access to the simulator's truth (times are Unix seconds of instrument time).
#[derive(Clone)]
pub struct Truth {
    pub(crate) world: Arc<Mutex<World>>,
    pub(crate) path: PathBuf,
}

/// The instrument's error terms at start, in arcsec and nT.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorsArcsec {
    /// Collimation γ.
    pub gamma: f64,
    /// Collimation ε.
    pub epsilon: f64,
    /// Wobble E.
    pub wobble_e: f64,
    /// Wobble F.
    pub wobble_f: f64,
    /// Encoder error K.
    pub encoder_k: f64,
    /// Axis tilt M.
    pub axis_tilt_m: f64,
    /// Encoder error G.
    pub encoder_g: f64,
    /// Fluxgate offset S0 at start (nT).
    pub offset_nt: f64,
}

#[derive(Serialize)]
struct TruthFile<'a> {
    start_unix_s: f64,
    written_unix_s: f64,
    config: &'a SimConfig,
    errors_arcsec: ErrorsArcsec,
    tilt_a_arcsec: f64,
    tilt_b_arcsec: f64,
    azimuth_zero_deg: f64,
    elevation_zero_arcsec: f64,
    mark_azimuth_deg: f64,
    fluxgate_scale: f64,
    pier_difference_nt: f64,
    field_model: &'a FieldModel,
    variometer: &'a Variometer,
    baseline_now: Baseline,
    field_now: FieldOut,
    readings: &'a [ReadingTruth],
}

#[derive(Serialize)]
struct FieldOut {
    declination_deg: f64,
    inclination_deg: f64,
    intensity_nt: f64,
}

impl Truth {
    fn world(&self) -> std::sync::MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The true field at the DI pier at time t.
    pub fn field_at(&self, t: f64) -> Field {
        self.world().field.field(t)
    }

    /// The true field vector (X, Y, Z nT) at the DI pier at time t.
    pub fn field_vector_at(&self, t: f64) -> Vector3<f64> {
        self.world().field.vector(t)
    }

    /// The noise-free scalar magnetometer value at its pier at time t (nT).
    pub fn scalar_at(&self, t: f64) -> f64 {
        self.world().scalar_true(t)
    }

    /// The pier difference ΔF = F(DI pier) − F(scalar pier) (nT).
    pub fn pier_difference_nt(&self) -> f64 {
        self.world().cfg.scalar.pier_difference_nt
    }

    /// The variometer's baselines at time t.
    pub fn baseline_at(&self, t: f64) -> Baseline {
        self.world().vario.baseline(t)
    }

    /// The noise-free variometer record at time t (h, e, z or x, y, z; nT).
    pub fn variometer_at(&self, t: f64) -> [f64; 3] {
        let w = self.world();
        w.vario.record(&w.field.vector(t), t)
    }

    /// The instrument errors at time t (S0 with its drift).
    pub fn errors_at(&self, t: f64) -> InstrumentErrors {
        self.world().errors_at(t)
    }

    /// The fluxgate's scale factor.
    pub fn fluxgate_scale(&self) -> f64 {
        self.world().cfg.fluxgate.scale
    }

    /// The true pose (azimuth, β, tilt) at time t (within the last hour).
    pub fn pose_at(&self, t: f64) -> Pose {
        self.world().pose_at(t)
    }

    /// True azimuth (radians) at azimuth encoder count 0.
    pub fn azimuth_zero(&self) -> f64 {
        self.world().cfg.instrument.azimuth_zero_deg * DEG
    }

    /// True β (radians) at elevation encoder count 0.
    pub fn elevation_zero(&self) -> f64 {
        self.world().cfg.instrument.elevation_zero_arcsec * ARCSEC
    }

    /// True azimuth of the mark (radians).
    pub fn mark_azimuth(&self) -> f64 {
        self.world().cfg.mark.azimuth_deg * DEG
    }

    /// Inclinometer zero offsets (x, y) in radians.
    pub fn inclinometer_offsets(&self) -> (f64, f64) {
        let w = self.world();
        (
            w.cfg.inclinometer.offset_x_arcsec * ARCSEC,
            w.cfg.inclinometer.offset_y_arcsec * ARCSEC,
        )
    }

    /// Every fluxgate reading served so far, with its true pose and field.
    pub fn readings(&self) -> Vec<ReadingTruth> {
        self.world().readings.clone()
    }

    /// The path of `truth.json`.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `truth.json` as of time `now`.
    pub fn write(&self, now: f64) -> std::io::Result<()> {
        let json = {
            let w = self.world();
            let c = &w.cfg;
            let f = w.field.field(now);
            let file = TruthFile {
                start_unix_s: w.t_start,
                written_unix_s: now,
                config: c,
                errors_arcsec: ErrorsArcsec {
                    gamma: c.instrument.gamma_arcsec,
                    epsilon: c.instrument.epsilon_arcsec,
                    wobble_e: c.instrument.wobble_e_arcsec,
                    wobble_f: c.instrument.wobble_f_arcsec,
                    encoder_k: c.instrument.encoder_k_arcsec,
                    axis_tilt_m: c.instrument.axis_tilt_m_arcsec,
                    encoder_g: c.instrument.encoder_g_arcsec,
                    offset_nt: c.fluxgate.offset_nt,
                },
                tilt_a_arcsec: c.instrument.tilt_a_arcsec,
                tilt_b_arcsec: c.instrument.tilt_b_arcsec,
                azimuth_zero_deg: c.instrument.azimuth_zero_deg,
                elevation_zero_arcsec: c.instrument.elevation_zero_arcsec,
                mark_azimuth_deg: c.mark.azimuth_deg,
                fluxgate_scale: c.fluxgate.scale,
                pier_difference_nt: c.scalar.pier_difference_nt,
                field_model: &w.field,
                variometer: &w.vario,
                baseline_now: w.vario.baseline(now),
                field_now: FieldOut {
                    declination_deg: f.declination / DEG,
                    inclination_deg: f.inclination / DEG,
                    intensity_nt: f.intensity,
                },
                readings: &w.readings,
            };
            serde_json::to_string_pretty(&file).map_err(std::io::Error::other)?
        };
        let tmp = self.path.with_extension("json.tmp");
        std::fs::write(&tmp, json)?;
        std::fs::rename(&tmp, &self.path)
    }
}
