//! Checks a set, finds the field's approximate direction and assigns each reading a position.
//! Both reduction methods start here, so that they refuse exactly the same sets.

use crate::angles::{circular_mean, wrap_pi};
use crate::error::ReduceError;
use crate::instrument::{InstrumentErrors, frame_without_collimation};
use crate::linalg::least_squares;
use crate::positions::{Kind, Position};
use crate::set::{Reading, ReadingSet};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// A checked set with a position for every reading.
#[derive(Debug, Clone)]
pub(crate) struct Prepared<'a> {
    /// The set as given.
    pub set: &'a ReadingSet,
    /// The position of each reading, in the order of `set.readings`.
    pub positions: Vec<Position>,
    /// The position each scale reading is offset from, in the order of `set.scale_readings`.
    pub scale_positions: Vec<Position>,
    /// Approximate declination used to assign positions (radians).
    pub d_est: f64,
    /// Approximate inclination used to assign positions (radians).
    pub i_est: f64,
    /// Mean of the scalar F values of the readings that carry one (nT).
    pub f_mean: f64,
    /// The time the results refer to: that of the reading nearest the readings' mean time
    /// (the earlier of two equally near).
    pub reference_time: f64,
    /// The variometer values of the reading at the reference time, as measured (not
    /// interpolated); `None` without a variometer.
    pub var_ref: Option<[f64; 3]>,
}

fn check_finite(index: usize, r: &Reading) -> Result<(), ReduceError> {
    let mut values = vec![
        ("time", r.time),
        ("phi", r.pose.phi),
        ("beta", r.pose.beta),
        ("tilt A", r.pose.tilt_a),
        ("tilt B", r.pose.tilt_b),
        ("fluxgate S", r.s_nt),
    ];
    if let Some(f) = r.scalar_nt {
        values.push(("scalar F", f));
    }
    if let Some(v) = r.variometer {
        values.extend([
            ("variometer 1", v[0]),
            ("variometer 2", v[1]),
            ("variometer 3", v[2]),
        ]);
    }
    match values.into_iter().find(|(_, v)| !v.is_finite()) {
        Some((quantity, _)) => Err(ReduceError::NotFinite { index, quantity }),
        None => Ok(()),
    }
}

/// Checks the set, assigns each reading its position and picks the reference time.
pub(crate) fn prepare(set: &ReadingSet) -> Result<Prepared<'_>, ReduceError> {
    for (index, r) in set.readings.iter().enumerate() {
        check_finite(index, r)?;
        if set.orientation.is_some() && r.variometer.is_none() {
            return Err(ReduceError::MissingVariometer { index });
        }
    }
    let scalars: Vec<f64> = set.readings.iter().filter_map(|r| r.scalar_nt).collect();
    if scalars.is_empty() {
        return Err(ReduceError::NoScalar);
    }
    let f_mean = scalars.iter().sum::<f64>() / scalars.len() as f64;
    for kind in [Kind::Declination, Kind::Inclination] {
        if !set.readings.iter().any(|r| r.kind == kind) {
            let position = if kind == Kind::Declination {
                Position::D1
            } else {
                Position::I1
            };
            return Err(ReduceError::MissingPosition {
                position,
                description: position.describe(),
            });
        }
    }

    let (d_est, i_est) = if set.readings.iter().all(|r| r.position.is_some()) {
        direction_from_labels(set)
    } else {
        direction_from_geometry(set, f_mean)?
    };

    let mut positions = Vec::with_capacity(set.readings.len());
    for (index, r) in set.readings.iter().enumerate() {
        let position = r
            .position
            .unwrap_or_else(|| Position::nearest(r.kind, r.pose.phi, r.pose.beta, d_est, i_est));
        let (dp, db) = position.deviation(r.pose.phi, r.pose.beta, d_est, i_est);
        let deviation = dp.abs().max(db.abs());
        if deviation > set.limits.max_stop_deviation || position.kind() != r.kind {
            return Err(ReduceError::OffPosition {
                index,
                position,
                deviation_deg: deviation.to_degrees(),
                limit_deg: set.limits.max_stop_deviation.to_degrees(),
            });
        }
        positions.push(position);
    }
    for position in Position::ALL {
        if !positions.contains(&position) {
            return Err(ReduceError::MissingPosition {
                position,
                description: position.describe(),
            });
        }
    }

    let scale_positions = scale_positions(set, d_est, i_est)?;

    // The results refer to the reading nearest the middle of the set (the earlier of two
    // equally near), whose variometer values are measured, not interpolated: between readings
    // minutes apart the field varies irregularly by tenths of a nT, and an interpolated
    // reference would put that error into D, I and F (the baselines are not affected).
    let mean_time = set.readings.iter().map(|r| r.time).sum::<f64>() / set.readings.len() as f64;
    let middle = set
        .readings
        .iter()
        .min_by(|a, b| {
            (a.time - mean_time)
                .abs()
                .total_cmp(&(b.time - mean_time).abs())
                .then(a.time.total_cmp(&b.time))
        })
        .expect("the set has readings");
    let reference_time = middle.time;
    let var_ref = set.orientation.and(middle.variometer);
    Ok(Prepared {
        set,
        positions,
        scale_positions,
        d_est,
        i_est,
        f_mean,
        reference_time,
        var_ref,
    })
}

/// Checks the scale readings and finds the position each one is offset from.
fn scale_positions(set: &ReadingSet, d_est: f64, i_est: f64) -> Result<Vec<Position>, ReduceError> {
    let bad = |index: usize, reason: String| ReduceError::BadScaleReading { index, reason };
    if !(set.fluxgate_scale.is_finite() && set.fluxgate_scale > 0.0) {
        return Err(ReduceError::BadAssumedScale {
            value: set.fluxgate_scale,
        });
    }
    let mut out = Vec::with_capacity(set.scale_readings.len());
    for (index, r) in set.scale_readings.iter().enumerate() {
        if let Err(ReduceError::NotFinite { quantity, .. }) = check_finite(index, r) {
            return Err(bad(index, format!("{quantity} is not a finite number")));
        }
        if set.orientation.is_some() && r.variometer.is_none() {
            return Err(bad(
                index,
                "no variometer values although the set has a variometer".into(),
            ));
        }
        let position = r
            .position
            .unwrap_or_else(|| Position::nearest(r.kind, r.pose.phi, r.pose.beta, d_est, i_est));
        let (dp, db) = position.deviation(r.pose.phi, r.pose.beta, d_est, i_est);
        let deviation = dp.abs().max(db.abs());
        if position.kind() != r.kind || deviation > set.limits.max_stop_deviation {
            return Err(bad(
                index,
                format!(
                    "{:.3}° from {position}'s nominal angles (limit {:.3}°)",
                    deviation.to_degrees(),
                    set.limits.max_stop_deviation.to_degrees()
                ),
            ));
        }
        out.push(position);
    }
    Ok(out)
}

/// Estimates D and I from the labelled readings: each reading's angles against its
/// position's nominal angles.
fn direction_from_labels(set: &ReadingSet) -> (f64, f64) {
    let d = circular_mean(set.readings.iter().filter_map(|r| {
        let p = r.position?;
        (p.kind() == Kind::Declination).then(|| r.pose.phi - p.nominal(0.0, 0.0).0)
    }));
    let d = if set.readings.iter().any(|r| r.kind == Kind::Declination) {
        d
    } else {
        0.0
    };
    // I from each I reading: its nominal β is a function of I alone (given φ in its face).
    let i = circular_mean(set.readings.iter().filter_map(|r| {
        let p = r.position?;
        let beta = r.pose.beta;
        match p {
            Position::I1 => Some(std::f64::consts::FRAC_PI_2 - beta),
            Position::I2 => Some(3.0 * std::f64::consts::FRAC_PI_2 - beta),
            Position::I3 => Some(beta + std::f64::consts::FRAC_PI_2),
            Position::I4 => Some(beta - std::f64::consts::FRAC_PI_2),
            _ => None,
        }
    }));
    (wrap_pi(d), wrap_pi(i))
}

/// Estimates D and I of unlabelled readings: the field's direction is the axis most nearly
/// perpendicular to every sensor axis, and its sense (north or south) the one whose fit
/// leaves the smaller fluxgate residuals.
fn direction_from_geometry(set: &ReadingSet, f_mean: f64) -> Result<(f64, f64), ReduceError> {
    let none = InstrumentErrors::default();
    let frames: Vec<Matrix3<f64>> = set
        .readings
        .iter()
        .map(|r| frame_without_collimation(&r.pose, &none))
        .collect();
    let axes: Vec<Vector3<f64>> = frames.iter().map(|f| f.row(0).transpose()).collect();
    let m: Matrix3<f64> = axes.iter().map(|u| u * u.transpose()).sum();
    let eig = SymmetricEigen::new(m);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let w = eig.eigenvectors.column(order[0]).into_owned();
    let n = eig.eigenvectors.column(order[1]).into_owned();
    let p = eig.eigenvectors.column(order[2]).into_owned();

    // Fit S = u·(σ F w + a n + b p) + S0 + collimation terms, linearised, for σ = ±1, and keep
    // the sense that fits. Columns: u·n, u·p, 1, and the first-order effect of γ and ε
    // (rows 1 and 2 of each reading's frame against w); σ F u·w moves to the left side.
    let rss = |sigma: f64| -> f64 {
        let rows: Vec<(Vec<f64>, f64)> = set
            .readings
            .iter()
            .zip(&axes)
            .zip(&frames)
            .map(|((r, u), frame)| {
                let r1 = frame.row(1).transpose();
                let r2 = frame.row(2).transpose();
                (
                    vec![
                        u.dot(&n),
                        u.dot(&p),
                        1.0,
                        f_mean * r1.dot(&w),
                        f_mean * r2.dot(&w),
                    ],
                    r.s_nt - sigma * f_mean * u.dot(&w),
                )
            })
            .collect();
        match least_squares(&rows) {
            Some(x) => rows
                .iter()
                .map(|(a, y)| (y - a.iter().zip(&x).map(|(c, v)| c * v).sum::<f64>()).powi(2))
                .sum(),
            None => 0.0,
        }
    };
    let (plus, minus) = (rss(1.0), rss(-1.0));
    let (best, worst, sigma) = if plus <= minus {
        (plus, minus, 1.0)
    } else {
        (minus, plus, -1.0)
    };
    let floor = set.readings.len() as f64 * 0.5_f64.powi(2);
    if worst < 10.0 * best || worst < floor {
        return Err(ReduceError::AmbiguousSense);
    }
    let dir = w * sigma;
    Ok((dir.y.atan2(dir.x), dir.z.atan2(dir.x.hypot(dir.y))))
}
