//! Finding the mark's circle reading from a laser scan.

/// The peak of a scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkFit {
    /// Circle reading of the peak (radians).
    pub circle: f64,
    /// Signal at the peak.
    pub peak: f64,
}

/// Fits the return-signal peak of `(circle, signal)` points: a least-squares parabola through
/// the logarithm of the points above a tenth of the highest (exact for the Gaussian profile of a
/// laser return, and indifferent to uneven spacing of the stops). `None` when the highest point
/// is at an end of the scan (the mark is outside it), weaker than `min_signal`, or when fewer
/// than three points carry the peak.
pub fn fit_mark_peak(points: &[(f64, f64)], min_signal: f64) -> Option<MarkFit> {
    let mut sorted: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (k, &(x_top, top)) = sorted
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))?;
    if k == 0 || k + 1 == sorted.len() || top < min_signal {
        return None;
    }
    let used: Vec<(f64, f64)> = sorted.iter().copied().filter(|p| p.1 > 0.1 * top).collect();
    if used.len() < 3 {
        return None;
    }
    // ln y = a + b u + c u², u = x − x_top (centred for conditioning), weighted by y² because
    // the logarithm magnifies the noise of weak points.
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for &(x, y) in &used {
        let u = x - x_top;
        let row = [1.0, u, u * u];
        let w = y * y;
        for i in 0..3 {
            atb[i] += w * row[i] * y.ln();
            for j in 0..3 {
                ata[i][j] += w * row[i] * row[j];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| ata[i][j]);
    let coef = m.try_inverse()? * nalgebra::Vector3::from(atb);
    if coef[2] >= 0.0 {
        return None;
    }
    let centre = -coef[1] / (2.0 * coef[2]);
    let (lo, hi) = (used[0].0 - x_top, used[used.len() - 1].0 - x_top);
    Some(MarkFit {
        circle: x_top + centre.clamp(lo, hi),
        peak: top,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_a_sampled_parabola_exactly_and_refuses_edges() {
        let centre = 0.0123;
        let pts: Vec<(f64, f64)> = (0..9)
            .map(|k| {
                let x = -0.04 + 0.01 * k as f64;
                (
                    x,
                    100.0 * (-(x - centre).powi(2) / (2.0 * 0.015f64.powi(2))).exp(),
                )
            })
            .collect();
        let fit = fit_mark_peak(&pts, 10.0).unwrap();
        assert!((fit.circle - centre).abs() < 1e-12);
        // The peak at the end of a scan: the mark is outside it.
        assert!(fit_mark_peak(&pts[..3], 10.0).is_none());
        assert!(fit_mark_peak(&pts, 1000.0).is_none());
    }
}
