//! The variometer: what it records of the true field, given its baselines and their drift.

use diflux_model::angles::{ARCSEC, DEG};
use nalgebra::Vector3;
use serde::Serialize;

use crate::config::{Orientation, VariometerConfig};

/// The variometer's baselines at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Baseline {
    /// HEZ: N0 (nT), D0 (radians), Z0 (nT).
    Hez {
        /// N0 (nT).
        n0_nt: f64,
        /// D0 (radians).
        d0_rad: f64,
        /// Z0 (nT).
        z0_nt: f64,
    },
    /// XYZ: X0, Y0, Z0 (nT).
    Xyz {
        /// X0 (nT).
        x0_nt: f64,
        /// Y0 (nT).
        y0_nt: f64,
        /// Z0 (nT).
        z0_nt: f64,
    },
}

/// The variometer model.
#[derive(Debug, Clone, Serialize)]
pub struct Variometer {
    /// Configuration (baselines at `t0`, drifts, noise).
    pub config: VariometerConfig,
    /// Reference time of the configured baselines (Unix s).
    pub t0: f64,
}

impl Variometer {
    /// The variometer of `config` with baselines as configured at `t0`.
    pub fn new(config: VariometerConfig, t0: f64) -> Self {
        Self { config, t0 }
    }

    /// The baselines at Unix time `t`.
    pub fn baseline(&self, t: f64) -> Baseline {
        let days = (t - self.t0) / 86_400.0;
        let c = &self.config;
        let z0_nt = c.z0_nt + c.drift_z_nt_per_day * days;
        match c.orientation {
            Orientation::Hez => Baseline::Hez {
                n0_nt: c.n0_nt + c.drift1_nt_per_day * days,
                d0_rad: c.d0_deg * DEG + c.drift2_per_day * days * ARCSEC,
                z0_nt,
            },
            Orientation::Xyz => Baseline::Xyz {
                x0_nt: c.x0_nt + c.drift1_nt_per_day * days,
                y0_nt: c.y0_nt + c.drift2_per_day * days,
                z0_nt,
            },
        }
    }

    /// The noise-free record (h, e, z or x, y, z; nT) of field `v` at time `t`.
    pub fn record(&self, v: &Vector3<f64>, t: f64) -> [f64; 3] {
        match self.baseline(t) {
            Baseline::Hez {
                n0_nt,
                d0_rad,
                z0_nt,
            } => {
                let (s, c) = d0_rad.sin_cos();
                let n = v.x * c + v.y * s;
                let e = -v.x * s + v.y * c;
                [n - n0_nt, e, v.z - z0_nt]
            }
            Baseline::Xyz {
                x0_nt,
                y0_nt,
                z0_nt,
            } => [v.x - x0_nt, v.y - y0_nt, v.z - z0_nt],
        }
    }
}

impl From<Baseline> for diflux_model::Baseline {
    /// The model's baseline (the reduction's units) of the truth's baseline.
    fn from(b: Baseline) -> Self {
        match b {
            Baseline::Hez {
                n0_nt,
                d0_rad,
                z0_nt,
            } => Self::Hez {
                n0: n0_nt,
                d0: d0_rad,
                z0: z0_nt,
            },
            Baseline::Xyz {
                x0_nt,
                y0_nt,
                z0_nt,
            } => Self::Xyz {
                x0: x0_nt,
                y0: y0_nt,
                z0: z0_nt,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_model::Field;

    #[test]
    fn hez_record_inverts_with_the_practice_formulas() {
        let var = Variometer::new(VariometerConfig::default(), 0.0);
        let f = Field {
            declination: -5.0 * DEG,
            inclination: 57.0 * DEG,
            intensity: 50_000.0,
        };
        let t = 3.0 * 86_400.0;
        let [h, e, z] = var.record(&f.vector(), t);
        let Baseline::Hez {
            n0_nt,
            d0_rad,
            z0_nt,
        } = var.baseline(t)
        else {
            panic!()
        };
        assert!((n0_nt - (27_100.0 + 1.2)).abs() < 1e-9);
        let d = d0_rad + (e / (n0_nt + h)).atan();
        let hh = ((n0_nt + h).powi(2) + e * e).sqrt();
        assert!((d - f.declination).abs() < 1e-12);
        assert!((hh - f.horizontal()).abs() < 1e-9);
        assert!((z0_nt + z - f.vertical()).abs() < 1e-9);
    }

    #[test]
    fn xyz_record() {
        let cfg = VariometerConfig {
            orientation: Orientation::Xyz,
            ..VariometerConfig::default()
        };
        let var = Variometer::new(cfg, 0.0);
        let v = Vector3::new(27_000.0, -2_000.0, 42_000.0);
        let r = var.record(&v, 86_400.0);
        assert!((r[0] - (27_000.0 - 27_000.4)).abs() < 1e-9);
        assert!((r[1] - (-2_000.0 + 2_300.0 - 0.5)).abs() < 1e-9);
        assert!((r[2] - (42_000.0 - 41_799.7)).abs() < 1e-9);
    }
}
