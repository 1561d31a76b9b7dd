//! A small Levenberg–Marquardt solver for the exact reduction (a handful of unknowns, tens of
//! residuals), with a central-difference Jacobian.

use nalgebra::{DMatrix, DVector};

/// The result of a converged fit.
#[derive(Debug, Clone)]
pub(crate) struct Fit {
    /// The parameters at the minimum.
    pub params: Vec<f64>,
    /// Residuals at the solution.
    pub residuals: Vec<f64>,
    /// Jacobian of the residuals at the solution.
    pub jacobian: DMatrix<f64>,
    /// Iterations taken.
    pub iterations: usize,
}

/// Says that the solver stopped without converging, after how many iterations.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NotConverged {
    pub iterations: usize,
}

/// Returns the central-difference Jacobian of `f` (m residuals) at `x`, with step `steps[j]`
/// for parameter j.
pub(crate) fn jacobian<F>(f: &F, x: &[f64], steps: &[f64], m: usize) -> DMatrix<f64>
where
    F: Fn(&[f64], &mut [f64]),
{
    let n = x.len();
    let mut jac = DMatrix::zeros(m, n);
    let mut xp = x.to_vec();
    let mut rp = vec![0.0; m];
    let mut rm = vec![0.0; m];
    for j in 0..n {
        let h = steps[j];
        xp[j] = x[j] + h;
        f(&xp, &mut rp);
        xp[j] = x[j] - h;
        f(&xp, &mut rm);
        xp[j] = x[j];
        for i in 0..m {
            jac[(i, j)] = (rp[i] - rm[i]) / (2.0 * h);
        }
    }
    jac
}

/// Minimises the sum of squares of the m residuals `f(x)`, starting from `x0`.
///
/// `steps` are the finite-difference steps of the Jacobian. They also set when the fit has
/// converged: when no parameter changes by more than `1e-6` times its step.
pub(crate) fn solve<F>(f: F, x0: &[f64], steps: &[f64], m: usize) -> Result<Fit, NotConverged>
where
    F: Fn(&[f64], &mut [f64]),
{
    const MAX_ITERATIONS: usize = 100;
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut r = vec![0.0; m];
    f(&x, &mut r);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut lambda = 1e-6;
    let mut trial = vec![0.0; n];
    let mut r_trial = vec![0.0; m];
    for iteration in 1..=MAX_ITERATIONS {
        let jac = jacobian(&f, &x, steps, m);
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * DVector::from_column_slice(&r);
        let mut accepted = false;
        let mut converged = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for j in 0..n {
                a[(j, j)] += lambda * jtj[(j, j)].max(1e-30);
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            for j in 0..n {
                trial[j] = x[j] + step[j];
            }
            f(&trial, &mut r_trial);
            let trial_cost: f64 = r_trial.iter().map(|v| v * v).sum();
            if trial_cost.is_finite() && trial_cost <= cost {
                converged = (0..n).all(|j| step[j].abs() <= steps[j] * 1e-6);
                x.copy_from_slice(&trial);
                r.copy_from_slice(&r_trial);
                cost = trial_cost;
                lambda = (lambda * 0.1).max(1e-12);
                accepted = true;
                break;
            }
            lambda *= 10.0;
        }
        // No downhill step at any damping: we are at the minimum to machine precision.
        if converged || !accepted {
            let jacobian = jacobian(&f, &x, steps, m);
            return Ok(Fit {
                params: x,
                residuals: r,
                jacobian,
                iterations: iteration,
            });
        }
    }
    Err(NotConverged {
        iterations: MAX_ITERATIONS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_a_nonlinear_curve() {
        // y = a exp(b t), exact data.
        let ts: Vec<f64> = (0..10).map(|k| k as f64 * 0.3).collect();
        let ys: Vec<f64> = ts.iter().map(|t| 2.5 * (0.7 * t).exp()).collect();
        let f = |p: &[f64], r: &mut [f64]| {
            for (k, t) in ts.iter().enumerate() {
                r[k] = p[0] * (p[1] * t).exp() - ys[k];
            }
        };
        let fit = solve(f, &[1.0, 0.1], &[1e-7, 1e-7], ts.len()).unwrap();
        assert!((fit.params[0] - 2.5).abs() < 1e-9, "{:?}", fit.params);
        assert!((fit.params[1] - 0.7).abs() < 1e-9, "{:?}", fit.params);
    }
}
