//! The seed paper's first-order four-position compensation (seed eq. 8 and 11, in the form
//! re-derived and checked against the forward model in `docs/reduction.md`).

use crate::angles::wrap_pi;
use crate::baseline::Baseline;
use crate::error::ReduceError;
use crate::field::Field;
use crate::instrument::{InstrumentErrors, alidade_dip, sensor_output};
use crate::linalg::least_squares;
use crate::positions::{Kind, Position};
use crate::prepare::{Prepared, prepare};
use crate::result::{HalfEstimate, Method, Reduction, ScaleValue};
use crate::set::{Reading, ReadingSet};

/// The means over one position's readings of the quantities the formulas need.
#[derive(Debug, Clone, Copy, Default)]
struct PositionMeans {
    n: f64,
    dphi: f64,
    dbeta: f64,
    s: f64,
    dip: f64,
    dip_cos_beta: f64,
    a_sin_beta: f64,
    b_sin_beta: f64,
}

/// A reading's angles moved to the reference time by the variometer's change of D and I.
#[derive(Debug, Clone, Copy)]
struct ReducedPose {
    phi: f64,
    beta: f64,
}

/// Reduces a set with the first-order formulas.
///
/// Repeated readings of a position are averaged. With a variometer, each reading's angles are
/// first moved to the reference time by the variometer's change of D (declination readings) or
/// I (inclination readings), as an observer reduces a manual set.
pub fn reduce_first_order(set: &ReadingSet) -> Result<Reduction, ReduceError> {
    let prep = prepare(set)?;
    let readings = &set.readings;
    let (mut d, mut i, mut f) = (prep.d_est, prep.i_est, prep.f_mean);
    let mut baseline: Option<Baseline> = None;
    let mut poses = Vec::new();
    let (mut scale, mut spread) = (set.fluxgate_scale, None);
    for _pass in 0..3 {
        let changes = field_changes(&prep, readings, baseline.as_ref());
        poses = reduced_poses(readings, &prep.positions, &changes);
        let mut means = [PositionMeans::default(); 8];
        for ((r, &pos), pose) in readings.iter().zip(&prep.positions).zip(&poses) {
            let (dphi, dbeta) = pos.deviation(pose.phi, pose.beta, d, i);
            let dip = alidade_dip(pose.phi, r.pose.tilt_a, r.pose.tilt_b);
            let m = &mut means[pos.index()];
            m.n += 1.0;
            m.dphi += dphi;
            m.dbeta += dbeta;
            m.s += r.s_nt;
            m.dip += dip;
            m.dip_cos_beta += dip * pose.beta.cos();
            m.a_sin_beta += r.pose.tilt_a * pose.beta.sin();
            m.b_sin_beta += r.pose.tilt_b * pose.beta.sin();
        }
        for m in &mut means {
            let n = m.n;
            for v in [
                &mut m.dphi,
                &mut m.dbeta,
                &mut m.s,
                &mut m.dip,
                &mut m.dip_cos_beta,
                &mut m.a_sin_beta,
                &mut m.b_sin_beta,
            ] {
                *v /= n;
            }
        }
        let estimate = Field {
            declination: d,
            inclination: i,
            intensity: f,
        };
        (scale, spread) = match estimate_scale(&prep, baseline.as_ref(), &estimate)? {
            Some(k) => k,
            None => (set.fluxgate_scale, None),
        };
        for m in &mut means {
            m.s /= scale;
        }
        let scalars: Vec<f64> = readings
            .iter()
            .zip(&changes)
            .filter_map(|(r, &(_, _, df))| r.scalar_nt.map(|s| s - df))
            .collect();
        f = scalars.iter().sum::<f64>() / scalars.len() as f64;

        let [d1, d2, d3, d4, i1, i2, i3, i4] = means;
        let (d_pass, i_pass) = (d, i);
        for _ in 0..4 {
            let h = f * i.cos();
            let z = f * i.sin();
            d = d_pass
                + (d1.dphi + d2.dphi + d3.dphi + d4.dphi) / 4.0
                + (d1.s - d2.s + d3.s - d4.s) / (4.0 * h)
                - z * (-d1.dbeta + d2.dbeta + d3.dbeta - d4.dbeta) / (4.0 * h)
                - z * (d1.dip - d2.dip - d3.dip + d4.dip) / (4.0 * h);
            let (sd, cd) = d.sin_cos();
            let tilt_term = |m: &PositionMeans| m.a_sin_beta * cd - m.b_sin_beta * sd;
            i = i_pass + (-i1.dbeta - i2.dbeta + i3.dbeta + i4.dbeta) / 4.0
                - (i1.s - i2.s - i3.s + i4.s) / (4.0 * f)
                + (z * (i1.dip_cos_beta - i2.dip_cos_beta - i3.dip_cos_beta + i4.dip_cos_beta)
                    - h * (tilt_term(&i1) - tilt_term(&i2) - tilt_term(&i3) + tilt_term(&i4)))
                    / (4.0 * f);
        }
        d = wrap_pi(d);
        let field = Field {
            declination: d,
            inclination: i,
            intensity: f,
        };
        baseline = set
            .orientation
            .zip(prep.var_ref)
            .map(|(o, v)| Baseline::from_field(o, &field, v));
    }

    let field = Field {
        declination: d,
        inclination: i,
        intensity: f,
    };
    let terms = instrument_terms(&prep, &poses, &field, scale);
    Ok(Reduction {
        method: Method::FirstOrder,
        reference_time: prep.reference_time,
        field,
        baseline,
        sensor_offset_nt: terms.offset,
        gamma: terms.gamma,
        epsilon: terms.epsilon,
        delta_h_nt: terms.gamma * field.horizontal(),
        epsilon_z_nt: terms.epsilon * field.vertical(),
        fluxgate_scale: ScaleValue {
            value: scale,
            readings: set.scale_readings.len(),
            spread,
        },
        d_half: terms.d_half,
        i_half: terms.i_half,
        positions: prep.positions.clone(),
        residuals_nt: None,
        residual_rms_nt: None,
        uncertainty: None,
        iterations: 0,
    })
}

/// Moves each reading's angles to the reference time, taking out the change of D (in φ) or of
/// I (in β) between the reference time and the reading.
fn reduced_poses(
    readings: &[Reading],
    positions: &[Position],
    changes: &[(f64, f64, f64)],
) -> Vec<ReducedPose> {
    readings
        .iter()
        .zip(positions)
        .zip(changes)
        .map(|((r, &pos), &(dd, di, _))| {
            let beta_shift = match pos {
                Position::I1 | Position::I2 => di,
                Position::I3 | Position::I4 => -di,
                _ => 0.0,
            };
            ReducedPose {
                phi: r.pose.phi - dd,
                beta: r.pose.beta + beta_shift,
            }
        })
        .collect()
}

/// The smallest angle by which a scale reading may be turned from its position's reading:
/// closer, the change of S is too small to measure the scale value.
pub const MIN_SCALE_OFFSET: f64 = 5.0 * crate::angles::ARCMIN;

/// Estimates the scale value from the scale readings; `None` when the set has none.
///
/// Each scale reading is compared with the reading of its position nearest in time: the
/// change of S between the two is set against the change that the forward model of an ideal
/// probe predicts between the two poses (no collimation, the set's tilt, the current field
/// estimate at each reading's own time), and the ratios are combined by least squares. The
/// model is needed because the change is not ∓H·Δφ alone: a tilted vertical axis adds Z/H
/// times the tilt to the slope, a few parts in 10⁴, as much as the scale error itself. With two
/// or more scale readings the spread of their single estimates is returned too.
fn estimate_scale(
    prep: &Prepared<'_>,
    baseline: Option<&Baseline>,
    field: &Field,
) -> Result<Option<(f64, Option<f64>)>, ReduceError> {
    let set = prep.set;
    if set.scale_readings.is_empty() {
        return Ok(None);
    }
    let none = InstrumentErrors::default();
    let field_at = |r: &Reading| match (baseline, r.variometer) {
        (Some(b), Some(v)) => b.field_vector(v),
        _ => field.vector(),
    };
    let ideal = |r: &Reading| sensor_output(&field_at(r), &r.pose, &none);
    let (mut num, mut den) = (0.0, 0.0);
    let mut single = Vec::with_capacity(set.scale_readings.len());
    for (index, (r, &pos)) in set
        .scale_readings
        .iter()
        .zip(&prep.scale_positions)
        .enumerate()
    {
        let Some(null) = set
            .readings
            .iter()
            .zip(&prep.positions)
            .filter(|&(_, &p)| p == pos)
            .map(|(n, _)| n)
            .min_by(|a, b| (a.time - r.time).abs().total_cmp(&(b.time - r.time).abs()))
        else {
            return Err(ReduceError::BadScaleReading {
                index,
                reason: format!("no reading of {pos} to compare it with"),
            });
        };
        let offset = match pos.kind() {
            Kind::Declination => wrap_pi(r.pose.phi - null.pose.phi),
            Kind::Inclination => wrap_pi(r.pose.beta - null.pose.beta),
        };
        if offset.abs() < MIN_SCALE_OFFSET {
            return Err(ReduceError::BadScaleReading {
                index,
                reason: format!(
                    "only {:.2}′ from the reading of {pos}; at least {:.0}′ are needed to measure the scale",
                    offset.abs() / crate::angles::ARCMIN,
                    MIN_SCALE_OFFSET / crate::angles::ARCMIN
                ),
            });
        }
        let a = ideal(r) - ideal(null);
        num += (r.s_nt - null.s_nt) * a;
        den += a * a;
        single.push((r.s_nt - null.s_nt) / a);
    }
    let spread = (single.len() >= 2).then(|| {
        let (lo, hi) = single
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &k| {
                (lo.min(k), hi.max(k))
            });
        hi - lo
    });
    Ok(Some((num / den, spread)))
}

/// Returns the change of (D, I, F) from the reference time to each reading, computed from
/// the variometer and the current baseline; zeros without either.
fn field_changes(
    prep: &Prepared<'_>,
    readings: &[Reading],
    baseline: Option<&Baseline>,
) -> Vec<(f64, f64, f64)> {
    match (baseline, prep.var_ref) {
        (Some(b), Some(var_ref)) => {
            let at_ref = Field::from_vector(&b.field_vector(var_ref));
            readings
                .iter()
                .map(|r| {
                    let at = Field::from_vector(&b.field_vector(r.variometer.unwrap_or(var_ref)));
                    (
                        wrap_pi(at.declination - at_ref.declination),
                        at.inclination - at_ref.inclination,
                        at.intensity - at_ref.intensity,
                    )
                })
                .collect()
        }
        _ => vec![(0.0, 0.0, 0.0); readings.len()],
    }
}

/// The instrument's terms S0, γ and ε fitted with the first-order model, for the whole set
/// and for each half.
struct InstrumentTerms {
    offset: f64,
    gamma: f64,
    epsilon: f64,
    d_half: HalfEstimate,
    i_half: HalfEstimate,
}

fn instrument_terms(
    prep: &Prepared<'_>,
    poses: &[ReducedPose],
    field: &Field,
    scale: f64,
) -> InstrumentTerms {
    let (h, z, d) = (field.horizontal(), field.vertical(), field.declination);
    // Per reading: (kind, ∂S/∂γ, ∂S/∂ε, S minus the model without γ, ε, S0).
    let rows: Vec<(Kind, f64, f64, f64)> = prep
        .set
        .readings
        .iter()
        .zip(poses)
        .map(|(r, pose)| {
            let (a, b) = (r.pose.tilt_a, r.pose.tilt_b);
            let (phi, beta) = (pose.phi, pose.beta);
            let (sb, cb) = beta.sin_cos();
            let dip = alidade_dip(phi, a, b);
            let tilt_d = a * d.cos() - b * d.sin();
            let model = h * cb * (phi - d).cos() - h * sb * tilt_d + z * dip * cb - z * sb;
            let d_gamma = -h * (phi - d).sin() + z * (a * phi.sin() + b * phi.cos());
            let d_eps = -h * sb * (phi - d).cos() - h * cb * tilt_d - z * dip * sb - z * cb;
            (r.kind, d_gamma, d_eps, r.s_nt / scale - model)
        })
        .collect();
    let fit = |kind: Option<Kind>| {
        let eqs: Vec<(Vec<f64>, f64)> = rows
            .iter()
            .filter(|row| kind.is_none_or(|k| row.0 == k))
            .map(|&(_, g, e, y)| (vec![g, e, 1.0], y))
            .collect();
        least_squares(&eqs).unwrap_or_else(|| vec![f64::NAN; 3])
    };
    let joint = fit(None);
    let dh = fit(Some(Kind::Declination));
    // γ is not observable from the inclination half: hold it at the whole set's value.
    let ih_eqs: Vec<(Vec<f64>, f64)> = rows
        .iter()
        .filter(|row| row.0 == Kind::Inclination)
        .map(|&(_, g, e, y)| (vec![e, 1.0], y - joint[0] * g))
        .collect();
    let ih = least_squares(&ih_eqs).unwrap_or_else(|| vec![f64::NAN; 2]);
    // S was divided by the scale: the offsets are the sensor's own again once multiplied back.
    InstrumentTerms {
        offset: joint[2] * scale,
        gamma: joint[0],
        epsilon: joint[1],
        d_half: HalfEstimate {
            sensor_offset_nt: dh[2] * scale,
            epsilon_z_nt: dh[1] * z,
        },
        i_half: HalfEstimate {
            sensor_offset_nt: ih[1] * scale,
            epsilon_z_nt: ih[0] * z,
        },
    }
}
