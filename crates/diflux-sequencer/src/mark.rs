//! Finds the mark's circle reading in a laser scan by fitting the return signal's peak.

/// The peak fitted to a mark scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkFit {
    /// Circle reading of the peak (radians).
    pub circle: f64,
    /// The strongest return signal of the scan (detector units).
    pub peak: f64,
}

/// The reasons a scan gave no peak.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MarkFitError {
    /// The scan has fewer than three usable points.
    #[error("too few scan points")]
    TooFewPoints,
    /// The strongest return is at an end of the scan, so the mark is at or beyond that end.
    #[error("strongest return at an end of the scan, so the mark is beyond it")]
    PeakAtEnd,
    /// The strongest return is weaker than the accepted minimum.
    #[error("strongest return {peak:.3} is below {min_signal}")]
    TooWeak {
        /// The strongest return.
        peak: f64,
        /// Weakest return accepted as the mark.
        min_signal: f64,
    },
    /// The peak's neighbours carry no signal above the background, or the points do not
    /// form a peak; the stops are too coarse for the beam.
    #[error("no peak shape around the strongest return (stops too coarse for the beam)")]
    NoPeakShape,
}

/// Fits the peak of the return signal in a scan's `(circle, signal)` points.
///
/// The background, the mean of the lowest quarter of the signal levels, is removed first.
/// Then a parabola is fitted by weighted least squares to the logarithm of the highest point,
/// its two neighbours and every other point above a tenth of the peak. This is exact for the
/// Gaussian profile of a laser return, and uneven spacing of the stops does not matter.
///
/// Returns `None` when there are fewer than three points, or when the highest point is at an
/// end of the scan (the mark is outside it), is weaker than `min_signal`, or has neighbours
/// with no signal above the background (the scan is too coarse for the beam);
/// [`try_fit_mark_peak`] says which.
pub fn fit_mark_peak(points: &[(f64, f64)], min_signal: f64) -> Option<MarkFit> {
    try_fit_mark_peak(points, min_signal).ok()
}

/// Fits the peak as [`fit_mark_peak`] does, and says why when there is none.
pub fn try_fit_mark_peak(points: &[(f64, f64)], min_signal: f64) -> Result<MarkFit, MarkFitError> {
    let mut sorted: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    if sorted.len() < 3 {
        return Err(MarkFitError::TooFewPoints);
    }
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (k, &(x_top, top)) = sorted
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .ok_or(MarkFitError::TooFewPoints)?;
    if top < min_signal {
        return Err(MarkFitError::TooWeak {
            peak: top,
            min_signal,
        });
    }
    if k == 0 || k + 1 == sorted.len() {
        return Err(MarkFitError::PeakAtEnd);
    }
    // The lowest quarter, not the median: a fine scan spans only a few beam widths, so most of
    // its stops see the beam and the median level would be part of the peak.
    let mut levels: Vec<f64> = sorted.iter().map(|p| p.1).collect();
    levels.sort_by(f64::total_cmp);
    let lowest = (levels.len() / 4).max(1);
    let background = levels[..lowest].iter().sum::<f64>() / lowest as f64;
    let height = top - background;
    let used: Vec<(f64, f64)> = sorted
        .iter()
        .enumerate()
        .filter(|&(j, p)| j + 1 >= k && j <= k + 1 || p.1 - background > 0.1 * height)
        .map(|(_, p)| (p.0, p.1 - background))
        .filter(|p| p.1 > 0.0)
        .collect();
    if used.len() < 3 {
        return Err(MarkFitError::NoPeakShape);
    }
    // ln y = a + b u + c u², u = x − x_top (centred for conditioning), weighted by y² because
    // the logarithm magnifies the noise of weak points.
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &(x, y) in &used {
        let u = x - x_top;
        let row = nalgebra::Vector3::new(1.0, u, u * u);
        ata += row * row.transpose() * (y * y);
        atb += row * (y * y * y.ln());
    }
    let coef = ata.try_inverse().ok_or(MarkFitError::NoPeakShape)? * atb;
    if coef[2] >= 0.0 {
        return Err(MarkFitError::NoPeakShape);
    }
    let centre = -coef[1] / (2.0 * coef[2]);
    let (lo, hi) = (used[0].0 - x_top, used[used.len() - 1].0 - x_top);
    Ok(MarkFit {
        circle: x_top + centre.clamp(lo, hi),
        peak: top,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(centre: f64, sigma: f64, step: f64, n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|k| {
                let x = step * (k as f64 - (n / 2) as f64);
                (
                    x,
                    7.0 + 100.0 * (-(x - centre).powi(2) / (2.0 * sigma * sigma)).exp(),
                )
            })
            .collect()
    }

    #[test]
    fn fits_a_gaussian_return_on_a_background() {
        // Step half the beam width: exact.
        let fit = fit_mark_peak(&scan(0.0123, 0.01, 0.005, 41), 50.0).unwrap();
        assert!((fit.circle - 0.0123).abs() < 1e-9, "{fit:?}");
        // Step 2.4 beam widths, as a coarse scan: still within a tenth of the width.
        let fit = fit_mark_peak(&scan(0.0123, 0.01, 0.024, 21), 50.0).unwrap();
        assert!((fit.circle - 0.0123).abs() < 1e-3, "{fit:?}");
    }

    #[test]
    fn fits_a_fine_scan_that_sees_the_beam_at_most_stops() {
        // ±3 beam widths in 13 stops, the mark a third of a width off centre: the median level
        // is on the beam's flank, so taking it as the background would shift the peak by
        // 3·10⁻³ widths; the lowest quarter is close to the background.
        let fit = fit_mark_peak(&scan(0.0033, 0.01, 0.005, 13), 50.0).unwrap();
        assert!((fit.circle - 0.0033).abs() < 1e-5, "{fit:?}");
    }

    /// RMS error (in beam σ) and failures of the fit over `trials` scans of `n` stops `step`
    /// σ apart, centred on the expected reading, with the mark up to 1.5 σ off it and the
    /// simulated detector's noise (5 counts on a 3500-count peak over a 60-count background).
    fn noisy_fit_error(n: usize, step: f64, trials: usize) -> (f64, usize) {
        let mut rng = diflux_model::paper::SplitMix64::new(0x2545_f491_4f6c_dd1d);
        let mut uniform = move || rng.next_f64();
        let (mut sum2, mut fits) = (0.0, 0);
        for _ in 0..trials {
            let centre = 3.0 * (uniform() - 0.5);
            let points: Vec<(f64, f64)> = scan(centre, 1.0, step, n)
                .into_iter()
                .map(|(x, y)| {
                    let (u1, u2) = (uniform().max(1e-12), uniform());
                    let gauss = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    (x, 60.0 + 35.0 * (y - 7.0) + 5.0 * gauss)
                })
                .collect();
            if let Ok(fit) = try_fit_mark_peak(&points, 500.0) {
                sum2 += (fit.circle - centre).powi(2);
                fits += 1;
            }
        }
        ((sum2 / fits as f64).sqrt(), trials - fits)
    }

    #[test]
    fn one_stop_per_beam_width_fits_nearly_as_well_as_two() {
        // The default fine scan (7 stops over ±3 σ) against 13 over the same window: the
        // noise moves the peak by 1.6·10⁻³ σ against 1.1·10⁻³ σ RMS (0.10″ and 0.07″ for a
        // 60″ beam), and no scan fails.
        let (two, failed_two) = noisy_fit_error(13, 0.5, 2000);
        let (one, failed_one) = noisy_fit_error(7, 1.0, 2000);
        assert_eq!((failed_two, failed_one), (0, 0));
        assert!(
            one < 2e-3 && one < 1.6 * two,
            "7 stops {one:.2e} σ, 13 stops {two:.2e} σ"
        );
    }

    #[test]
    fn refuses_a_peak_outside_the_scan_or_too_weak() {
        let pts = scan(0.0123, 0.01, 0.005, 41);
        // The peak at the end of a scan: the mark is outside it.
        assert!(fit_mark_peak(&pts[..20], 50.0).is_none());
        assert!(fit_mark_peak(&pts, 1000.0).is_none());
        // The reasons, as the operator is told them.
        assert_eq!(
            try_fit_mark_peak(&pts[..20], 10.0),
            Err(MarkFitError::PeakAtEnd)
        );
        assert!(matches!(
            try_fit_mark_peak(&pts, 1000.0),
            Err(MarkFitError::TooWeak { .. })
        ));
        assert_eq!(
            try_fit_mark_peak(&pts[..2], 50.0),
            Err(MarkFitError::TooFewPoints)
        );
        // Stops ten beam widths apart: the neighbours of the peak see only background.
        assert_eq!(
            try_fit_mark_peak(&scan(0.0, 0.01, 0.1, 7), 50.0),
            Err(MarkFitError::NoPeakShape)
        );
    }
}
