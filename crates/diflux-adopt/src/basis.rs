//! The fitted curves: polynomials and uniform cubic B-splines, both linear in their coefficients.

use crate::calendar::DAY;

/// A curve's shape, without its coefficients: maps a time to a row of the design matrix.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Basis {
    /// Σ c_k x^k with x = (t − center) / half_span, so x ∈ [−1, 1] over the data.
    Polynomial {
        center: f64,
        half_span: f64,
        degree: usize,
    },
    /// Uniform cubic B-spline on [start, start + intervals·spacing] (spacing in seconds).
    Spline {
        start: f64,
        spacing: f64,
        intervals: usize,
    },
}

impl Basis {
    /// Returns the number of coefficients.
    pub(crate) fn len(&self) -> usize {
        match self {
            Basis::Polynomial { degree, .. } => degree + 1,
            Basis::Spline { intervals, .. } => intervals + 3,
        }
    }

    /// Writes the design-matrix row at time `t` (seconds) into `row`, which has `len()`
    /// entries.
    pub(crate) fn row(&self, t: f64, row: &mut [f64]) {
        row.fill(0.0);
        match *self {
            Basis::Polynomial {
                center, half_span, ..
            } => {
                let x = (t - center) / half_span;
                let mut p = 1.0;
                for r in row.iter_mut() {
                    *r = p;
                    p *= x;
                }
            }
            Basis::Spline {
                start,
                spacing,
                intervals,
            } => {
                let (i, s) = spline_cell(t, start, spacing, intervals);
                let b = cubic_weights(s);
                row[i..i + 4].copy_from_slice(&b);
            }
        }
    }

    /// Returns the value at `t` of the curve with coefficients `c`.
    pub(crate) fn eval(&self, c: &[f64], t: f64) -> f64 {
        match *self {
            Basis::Polynomial {
                center, half_span, ..
            } => {
                let x = (t - center) / half_span;
                c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck)
            }
            Basis::Spline {
                start,
                spacing,
                intervals,
            } => {
                let (i, s) = spline_cell(t, start, spacing, intervals);
                let b = cubic_weights(s);
                (0..4).map(|k| b[k] * c[i + k]).sum()
            }
        }
    }

    /// Returns the time derivative (per second) at `t` of the curve with coefficients `c`.
    pub(crate) fn slope(&self, c: &[f64], t: f64) -> f64 {
        match *self {
            Basis::Polynomial {
                center, half_span, ..
            } => {
                let x = (t - center) / half_span;
                let mut d = 0.0;
                for k in (1..c.len()).rev() {
                    d = d * x + k as f64 * c[k];
                }
                d / half_span
            }
            Basis::Spline {
                start,
                spacing,
                intervals,
            } => {
                let (i, s) = spline_cell(t, start, spacing, intervals);
                let b = [
                    -(1.0 - s) * (1.0 - s) / 2.0,
                    (3.0 * s * s - 4.0 * s) / 2.0,
                    (-3.0 * s * s + 2.0 * s + 1.0) / 2.0,
                    s * s / 2.0,
                ];
                (0..4).map(|k| b[k] * c[i + k]).sum::<f64>() / spacing
            }
        }
    }

    /// Returns the roughness penalty matrix (p × p), which penalises the second differences
    /// of the spline coefficients; zero for polynomials.
    pub(crate) fn penalty(&self) -> Vec<Vec<f64>> {
        let p = self.len();
        let mut m = vec![vec![0.0; p]; p];
        if let Basis::Spline { .. } = self {
            // DᵀD with D the (p−2)×p second-difference operator [1, −2, 1].
            let d = [1.0, -2.0, 1.0];
            for r in 0..p.saturating_sub(2) {
                for (a, da) in d.iter().enumerate() {
                    for (b, db) in d.iter().enumerate() {
                        m[r + a][r + b] += da * db;
                    }
                }
            }
        }
        m
    }

    /// Describes the curve in a few words for reports, e.g. "degree 1" or "9 knot intervals
    /// of 30.0 d".
    pub(crate) fn describe(&self) -> String {
        match *self {
            Basis::Polynomial { degree, .. } => format!("degree {degree}"),
            Basis::Spline {
                spacing, intervals, ..
            } => format!("{intervals} knot intervals of {:.1} d", spacing / DAY),
        }
    }
}

/// Returns the index of the knot interval that holds `t` (clamped to the spline's range) and
/// the position 0..=1 of `t` inside it.
fn spline_cell(t: f64, start: f64, spacing: f64, intervals: usize) -> (usize, f64) {
    let u = ((t - start) / spacing).clamp(0.0, intervals as f64);
    let i = (u.floor() as usize).min(intervals - 1);
    (i, u - i as f64)
}

/// Returns the four non-zero uniform cubic B-spline values at position `s` in an interval.
fn cubic_weights(s: f64) -> [f64; 4] {
    let s2 = s * s;
    let s3 = s2 * s;
    [
        (1.0 - s) * (1.0 - s) * (1.0 - s) / 6.0,
        (3.0 * s3 - 6.0 * s2 + 4.0) / 6.0,
        (-3.0 * s3 + 3.0 * s2 + 3.0 * s + 1.0) / 6.0,
        s3 / 6.0,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_weights_partition_unity_and_reproduce_lines() {
        let b = Basis::Spline {
            start: 0.0,
            spacing: 10.0,
            intervals: 5,
        };
        // Coefficients c_j = j − 1 reproduce u itself (B-splines reproduce linear functions).
        let c: Vec<f64> = (0..b.len()).map(|j| j as f64 - 1.0).collect();
        let mut row = vec![0.0; b.len()];
        for k in 0..=50 {
            let t = k as f64;
            b.row(t, &mut row);
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!((b.eval(&c, t) - t / 10.0).abs() < 1e-12);
            assert!((b.slope(&c, t) - 0.1).abs() < 1e-12);
        }
    }

    #[test]
    fn polynomial_eval_and_slope() {
        let b = Basis::Polynomial {
            center: 10.0,
            half_span: 5.0,
            degree: 2,
        };
        let c = [1.0, 2.0, 3.0];
        // x = 0.4 at t = 12
        assert!((b.eval(&c, 12.0) - (1.0 + 0.8 + 3.0 * 0.16)).abs() < 1e-12);
        assert!((b.slope(&c, 12.0) - (2.0 + 6.0 * 0.4) / 5.0).abs() < 1e-12);
        let mut row = [0.0; 3];
        b.row(12.0, &mut row);
        assert_eq!(row, [1.0, 0.4, 0.4 * 0.4]);
    }

    #[test]
    fn penalty_vanishes_on_lines() {
        let b = Basis::Spline {
            start: 0.0,
            spacing: 1.0,
            intervals: 4,
        };
        let p = b.penalty();
        let c: Vec<f64> = (0..b.len()).map(|j| 2.0 * j as f64 + 3.0).collect();
        for row in &p {
            let v: f64 = row.iter().zip(&c).map(|(a, b)| a * b).sum();
            assert!(v.abs() < 1e-12);
        }
    }
}
