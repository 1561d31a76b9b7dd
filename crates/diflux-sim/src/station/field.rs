//! The true field at the DI pier as a deterministic function of time: mean field, a diurnal
//! variation and a smooth irregular part (a sum of sinusoids with random phases), so the
//! truth can be evaluated at any instant and agrees with every device.

use std::f64::consts::TAU;

use diflux_model::Field;
use diflux_model::angles::DEG;
use nalgebra::Vector3;
use serde::Serialize;

use crate::config::FieldConfig;
use crate::rng::Rng;

/// One sinusoid of the irregular variation.
#[derive(Debug, Clone, Serialize)]
pub struct Wave {
    /// Period (s).
    pub period_s: f64,
    /// Amplitude of X, Y, Z (nT).
    pub amplitude_nt: [f64; 3],
    /// Phase of X, Y, Z (rad).
    pub phase: [f64; 3],
}

/// The field model.
#[derive(Debug, Clone, Serialize)]
pub struct FieldModel {
    /// Mean field X, Y, Z (nT).
    pub mean_xyz_nt: [f64; 3],
    /// Diurnal amplitude of X, Y, Z (nT).
    pub diurnal_amplitude_nt: [f64; 3],
    /// UTC hour of the diurnal extremum.
    pub diurnal_peak_hour_utc: f64,
    /// Irregular variation.
    pub waves: Vec<Wave>,
}

const PERIODS_S: [f64; 6] = [180.0, 420.0, 900.0, 1800.0, 3600.0, 9000.0];

impl FieldModel {
    /// The model of a configuration; the irregular part's phases come from `rng`.
    pub fn new(cfg: &FieldConfig, rng: &mut Rng) -> Self {
        let mean = Field {
            declination: cfg.declination_deg * DEG,
            inclination: cfg.inclination_deg * DEG,
            intensity: cfg.intensity_nt,
        }
        .vector();
        // Each wave carries an equal share of the variance: amplitude √2·rms/√n.
        let amp = cfg.irregular_nt * (2.0 / PERIODS_S.len() as f64).sqrt();
        let waves = PERIODS_S
            .iter()
            .map(|&p| Wave {
                period_s: p,
                amplitude_nt: [amp, amp, amp * 0.6],
                phase: [
                    rng.range(0.0, TAU),
                    rng.range(0.0, TAU),
                    rng.range(0.0, TAU),
                ],
            })
            .collect();
        Self {
            mean_xyz_nt: [mean.x, mean.y, mean.z],
            diurnal_amplitude_nt: cfg.diurnal_amplitude_nt,
            diurnal_peak_hour_utc: cfg.diurnal_peak_hour_utc,
            waves,
        }
    }

    /// The field vector (X north, Y east, Z down; nT) at Unix time `t` (s).
    pub fn vector(&self, t: f64) -> Vector3<f64> {
        let hour = t.rem_euclid(86_400.0) / 3600.0;
        let c = (TAU * (hour - self.diurnal_peak_hour_utc) / 24.0).cos();
        let mut v = [0.0; 3];
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = self.mean_xyz_nt[k] + self.diurnal_amplitude_nt[k] * c;
            for w in &self.waves {
                *vk += w.amplitude_nt[k] * (TAU * t / w.period_s + w.phase[k]).sin();
            }
        }
        Vector3::new(v[0], v[1], v[2])
    }

    /// The field's elements at Unix time `t` (s).
    pub fn field(&self, t: f64) -> Field {
        Field::from_vector(&self.vector(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_field_and_variation() {
        let cfg = FieldConfig::default();
        let m = FieldModel::new(&cfg, &mut Rng::new(1));
        let quiet = FieldModel::new(
            &FieldConfig {
                diurnal_amplitude_nt: [0.0; 3],
                irregular_nt: 0.0,
                ..cfg.clone()
            },
            &mut Rng::new(1),
        );
        let f = quiet.field(1.8e9);
        assert!((f.declination / DEG + 5.0).abs() < 1e-12);
        assert!((f.inclination / DEG - 57.0).abs() < 1e-12);
        assert!((f.intensity - 50_000.0).abs() < 1e-9);
        // The diurnal extremum at 11 UTC: X is 20 nT below the mean there.
        let day = 1_797_033_600.0;
        let q = FieldModel::new(
            &FieldConfig {
                irregular_nt: 0.0,
                ..cfg.clone()
            },
            &mut Rng::new(1),
        );
        let x11 = q.vector(day + 11.0 * 3600.0).x - q.mean_xyz_nt[0];
        assert!((x11 + 20.0).abs() < 1e-9, "{x11}");
        // The irregular part has roughly the configured RMS.
        let n = 20_000;
        let rms = ((0..n)
            .map(|i| {
                let t = 1.8e9 + i as f64 * 37.0;
                (m.vector(t).x - q.vector(t).x).powi(2)
            })
            .sum::<f64>()
            / n as f64)
            .sqrt();
        assert!((rms - 1.5).abs() < 0.3, "{rms}");
    }
}
