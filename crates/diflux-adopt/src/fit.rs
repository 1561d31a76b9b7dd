//! Robust (iteratively reweighted) penalised least squares of one segment.

use nalgebra::{DMatrix, DVector};

use crate::AdoptError;
use crate::basis::Basis;
use crate::config::{AdoptConfig, Smoothing};

/// Smallest relative spline penalty actually applied (see `Smoothing::Fixed`).
const MIN_SMOOTHING: f64 = 1e-6;

/// The factor that turns the median absolute deviation into the standard deviation of a
/// normal distribution.
const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;

/// The outcome of the robust fit of one segment's usable observations.
#[derive(Debug, Clone)]
pub(crate) struct RobustFit {
    pub coefficients: Vec<f64>,
    /// For each usable observation, whether it is still used (true) or was rejected (false).
    pub kept: Vec<bool>,
    /// Robust sigma (1.4826 × median |residual|), corrected for the fitted parameters.
    pub robust_sigma: f64,
    /// Effective number of fitted parameters (trace of the hat matrix).
    pub effective_parameters: f64,
    /// Penalty weight λ in effect (spline; 0 for polynomials).
    pub smoothing: f64,
    pub iterations: u32,
    pub converged: bool,
}

/// Fits `basis` to (times, values) robustly; `segment` only names the segment in errors.
pub(crate) fn robust_fit(
    basis: &Basis,
    times: &[f64],
    values: &[f64],
    config: &AdoptConfig,
    segment: usize,
) -> Result<RobustFit, AdoptError> {
    let n = times.len();
    let p = basis.len();
    let mut x = DMatrix::<f64>::zeros(n, p);
    let mut row = vec![0.0; p];
    for (i, &t) in times.iter().enumerate() {
        basis.row(t, &mut row);
        for (j, &r) in row.iter().enumerate() {
            x[(i, j)] = r;
        }
    }
    let y = DVector::from_column_slice(values);
    let penalty = {
        let rows = basis.penalty();
        DMatrix::from_fn(p, p, |i, j| rows[i][j])
    };
    let has_penalty = penalty.iter().any(|&v| v != 0.0);
    // λ is relative: scaled by tr(XᵀX)/tr(P) so its meaning does not depend on how many
    // observations the segment holds.
    let lambda_unit = if has_penalty {
        let xtx_trace: f64 = (0..p).map(|j| x.column(j).norm_squared()).sum();
        xtx_trace / penalty.trace()
    } else {
        0.0
    };
    let y_scale = 1.0 + values.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let c = config.tuning_constant();

    let mut robust_w = vec![1.0; n];
    let mut kept = vec![true; n];
    let mut beta = DVector::<f64>::zeros(p);
    let mut sigma = 0.0;
    let mut edf = p as f64;
    let mut lambda = 0.0;
    let mut converged = false;
    let mut iterations = 0;
    for iter in 1..=config.max_iterations {
        iterations = iter;
        let w: Vec<f64> = (0..n)
            .map(|i| if kept[i] { robust_w[i] } else { 0.0 })
            .collect();
        let (new_beta, new_edf, new_lambda) = if has_penalty {
            match config.smoothing {
                Smoothing::Fixed(l) => {
                    // A floor of 1e-6 keeps knot intervals without data solvable: there the
                    // penalty alone decides, and it bridges them with a straight line.
                    let l_eff = l.max(MIN_SMOOTHING);
                    let (b, e) = solve(&x, &y, &w, &penalty, l_eff * lambda_unit, segment)?;
                    (b, e, l)
                }
                Smoothing::Auto(_) => gcv(&x, &y, &w, &penalty, lambda_unit, segment)?,
            }
        } else {
            let (b, e) = solve(&x, &y, &w, &penalty, 0.0, segment)?;
            (b, e, 0.0)
        };
        let change = (&new_beta - &beta).amax();
        let size = new_beta.amax();
        beta = new_beta;
        edf = new_edf;
        lambda = new_lambda;

        let resid: Vec<f64> = (y.clone() - &x * &beta).iter().copied().collect();
        let dof = n as f64 - edf;
        if dof < 1.0 - 1e-9 {
            // No redundancy: nothing to judge residuals against.
            sigma = 0.0;
            converged = true;
            break;
        }
        // Scale about zero, not about the residuals' median: residuals sharing an offset
        // (an early fit pulled by outliers) must not look like a perfect fit.
        sigma = MAD_TO_SIGMA * median_abs(&resid) * (n as f64 / dof).sqrt();
        let s = sigma.max(1e-9 * y_scale);
        let new_kept: Vec<bool> = resid
            .iter()
            .map(|r| r.abs() <= config.reject_sigma * s)
            .collect();
        // Never reject so many that the curve is no longer determined.
        let new_kept = if new_kept.iter().filter(|&&k| k).count() as f64 >= edf.ceil() + 1.0 {
            new_kept
        } else {
            vec![true; n]
        };
        let mut new_w: Vec<f64> = resid
            .iter()
            .map(|r| config.weight.weight(r / s, c))
            .collect();
        if new_w.iter().zip(&new_kept).all(|(w, k)| !k || *w == 0.0) {
            // Every kept point beyond Tukey's c: start over from least squares.
            new_w.fill(1.0);
        }
        let stable = new_kept == kept && change <= 1e-10 * (1.0 + size);
        kept = new_kept;
        robust_w = new_w;
        if stable && iter > 1 {
            converged = true;
            break;
        }
    }
    Ok(RobustFit {
        coefficients: beta.iter().copied().collect(),
        kept,
        robust_sigma: sigma,
        effective_parameters: edf,
        smoothing: lambda,
        iterations,
        converged,
    })
}

/// Solves (XᵀWX + λP)β = XᵀWy; returns β and the effective parameter count tr((XᵀWX+λP)⁻¹XᵀWX).
fn solve(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    w: &[f64],
    penalty: &DMatrix<f64>,
    lambda: f64,
    segment: usize,
) -> Result<(DVector<f64>, f64), AdoptError> {
    let p = x.ncols();
    let mut xtwx = DMatrix::<f64>::zeros(p, p);
    let mut xtwy = DVector::<f64>::zeros(p);
    for (i, &wi) in w.iter().enumerate() {
        if wi == 0.0 {
            continue;
        }
        let r = x.row(i);
        for a in 0..p {
            let ra = r[a] * wi;
            if ra == 0.0 {
                continue;
            }
            xtwy[a] += ra * y[i];
            for b in 0..p {
                xtwx[(a, b)] += ra * r[b];
            }
        }
    }
    let a = &xtwx + penalty * lambda;
    let chol = a.cholesky().ok_or(AdoptError::Singular { segment })?;
    let beta = chol.solve(&xtwy);
    let hat = chol.solve(&xtwx);
    Ok((beta, hat.trace()))
}

/// Chooses λ by generalised cross-validation over 10⁻⁴ … 10⁴ in quarter decades; returns β,
/// the effective number of parameters and the relative λ.
fn gcv(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    w: &[f64],
    penalty: &DMatrix<f64>,
    lambda_unit: f64,
    segment: usize,
) -> Result<(DVector<f64>, f64, f64), AdoptError> {
    let n_eff = w.iter().filter(|&&wi| wi > 0.0).count() as f64;
    let mut best: Option<(f64, DVector<f64>, f64, f64)> = None;
    for k in -16..=16 {
        let rel = 10f64.powf(k as f64 / 4.0);
        let (beta, edf) = solve(x, y, w, penalty, rel * lambda_unit, segment)?;
        let r = y - x * &beta;
        let rss: f64 = r.iter().zip(w).map(|(ri, wi)| wi * ri * ri).sum();
        let denom = n_eff - edf;
        if denom <= 0.5 {
            continue;
        }
        let score = n_eff * rss / (denom * denom);
        if best.as_ref().is_none_or(|b| score < b.0) {
            best = Some((score, beta, edf, rel));
        }
    }
    match best {
        Some((_, beta, edf, rel)) => Ok((beta, edf, rel)),
        // Too few points for any λ to leave residual freedom: the smoothest curve.
        None => {
            let (beta, edf) = solve(x, y, w, penalty, 1e4 * lambda_unit, segment)?;
            Ok((beta, edf, 1e4))
        }
    }
}

/// Returns the median of a non-empty slice.
pub(crate) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Returns the median of the absolute values (0 for an empty slice).
pub(crate) fn median_abs(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let a: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    median(&a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_mad() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median_abs(&[-3.0, 1.0, 2.0, -100.0, 0.5]), 2.0);
        assert_eq!(median_abs(&[]), 0.0);
    }
}
