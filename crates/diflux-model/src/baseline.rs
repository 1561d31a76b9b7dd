//! Baselines: the values that, added to a variometer's relative components, give the
//! absolute field.

use crate::field::Field;
use crate::set::Orientation;
use nalgebra::Vector3;

/// The baseline values of one set, in the variometer's orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Baseline {
    /// HEZ variometer: N0 (nT), D0 (radians), Z0 (nT).
    Hez {
        /// Baseline of the magnetic-north component (nT).
        n0: f64,
        /// Declination baseline (radians).
        d0: f64,
        /// Baseline of the vertical component (nT).
        z0: f64,
    },
    /// XYZ variometer: X0, Y0, Z0 (nT).
    Xyz {
        /// Baseline of the north component (nT).
        x0: f64,
        /// Baseline of the east component (nT).
        y0: f64,
        /// Baseline of the vertical component (nT).
        z0: f64,
    },
}

impl Baseline {
    /// Builds a baseline of `orientation` from its three parameters in order.
    pub fn from_params(orientation: Orientation, p: [f64; 3]) -> Self {
        match orientation {
            Orientation::Hez => Baseline::Hez {
                n0: p[0],
                d0: p[1],
                z0: p[2],
            },
            Orientation::Xyz => Baseline::Xyz {
                x0: p[0],
                y0: p[1],
                z0: p[2],
            },
        }
    }

    /// Returns the three parameters in order: (N0, D0, Z0) or (X0, Y0, Z0).
    pub fn params(&self) -> [f64; 3] {
        match *self {
            Baseline::Hez { n0, d0, z0 } => [n0, d0, z0],
            Baseline::Xyz { x0, y0, z0 } => [x0, y0, z0],
        }
    }

    /// Returns the variometer orientation this baseline belongs to.
    pub fn orientation(&self) -> Orientation {
        match self {
            Baseline::Hez { .. } => Orientation::Hez,
            Baseline::Xyz { .. } => Orientation::Xyz,
        }
    }

    /// Returns the absolute field vector (base frame, nT) for variometer values `var`.
    ///
    /// HEZ: H = √((N0 + h)² + e²), D = D0 + atan(e / (N0 + h)), Z = Z0 + z. XYZ: the
    /// baselines are added component by component.
    pub fn field_vector(&self, var: [f64; 3]) -> Vector3<f64> {
        match *self {
            Baseline::Hez { n0, d0, z0 } => {
                let north = n0 + var[0];
                let h = north.hypot(var[1]);
                let d = d0 + var[1].atan2(north);
                Vector3::new(h * d.cos(), h * d.sin(), z0 + var[2])
            }
            Baseline::Xyz { x0, y0, z0 } => Vector3::new(x0 + var[0], y0 + var[1], z0 + var[2]),
        }
    }

    /// Returns the baseline with which variometer values `var` give the absolute `field`.
    pub fn from_field(orientation: Orientation, field: &Field, var: [f64; 3]) -> Self {
        let h = field.horizontal();
        let z = field.vertical();
        match orientation {
            Orientation::Hez => {
                let north = (h * h - var[1] * var[1]).max(0.0).sqrt();
                Baseline::Hez {
                    n0: north - var[0],
                    d0: field.declination - var[1].atan2(north),
                    z0: z - var[2],
                }
            }
            Orientation::Xyz => Baseline::Xyz {
                x0: h * field.declination.cos() - var[0],
                y0: h * field.declination.sin() - var[1],
                z0: z - var[2],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angles::DEG;

    #[test]
    fn baseline_round_trips_through_the_field() {
        let field = Field {
            declination: -5.3 * DEG,
            inclination: 55.2 * DEG,
            intensity: 53154.6,
        };
        let var = [12.1, -3.2, 4.5];
        for o in [Orientation::Hez, Orientation::Xyz] {
            let b = Baseline::from_field(o, &field, var);
            let back = Field::from_vector(&b.field_vector(var));
            assert!((back.declination - field.declination).abs() < 1e-13);
            assert!((back.inclination - field.inclination).abs() < 1e-13);
            assert!((back.intensity - field.intensity).abs() < 1e-9);
        }
    }
}
