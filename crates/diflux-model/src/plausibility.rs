//! The check both reductions make of their answer against the readings: with the field, the
//! sensor offset, the collimations and the scale value a method found, the rigid-body model
//! must give every reading's S, every scale reading's S and every scalar F within the set's
//! limit (for the first-order method, plus the second-order terms it neglects). A set one reading of which is far off (an S wrong by thousands of nT) is refused
//! by either method, with the same message, instead of giving a first-order D half a turn
//! away.

use crate::error::ReduceError;
use crate::exact::Problem;
use crate::prepare::Prepared;
use crate::result::Reduction;

/// Whether a residual is within the limit; a NaN residual (a fit gone wrong) is not.
fn within(residual: f64, limit: f64) -> bool {
    residual.abs() <= limit
}

/// A method's answer as the joint model's unknowns `[field × 3, S0, γ, ε]`, with the fluxgate
/// scale value it used.
pub(crate) type Answer = ([f64; 6], f64);

/// Refuses a reduction whose `residuals` (fitted minus observed, nT, as [`Problem`] orders
/// them: readings, scale readings, then scalar values) exceed `limit`.
///
/// One wrong value (a fluxgate S, or a variometer value that shifts both a reading's S and its
/// F) pulls the fit towards itself, and the largest residual may then sit on a good reading.
/// So the reading blamed is the one whose leaving out lets every other observation fit (see
/// [`one_reading_to_blame`]), with its residual from the others' fit; when no single reading
/// explains the misfit, the worst reading is reported, then each scale reading and scalar
/// value in turn.
pub(crate) fn check_residuals(
    prep: &Prepared<'_>,
    problem: &Problem,
    residuals: &[f64],
    answer: Answer,
    limit: f64,
) -> Result<(), ReduceError> {
    if residuals.iter().all(|&r| within(r, limit)) {
        return Ok(());
    }
    if let Some(blamed) = one_reading_to_blame(prep, problem, answer, limit) {
        return Err(blamed);
    }
    worst_first(prep, problem, residuals, limit)
}

/// Refits without each reading in turn (leave-one-out) and returns the refusal naming the one
/// reading whose leaving out brings every other residual within `limit`, or the one of those
/// that does so best; none when no single reading does.
fn one_reading_to_blame(
    prep: &Prepared<'_>,
    problem: &Problem,
    (start, scale): Answer,
    limit: f64,
) -> Option<ReduceError> {
    let n = prep.set.readings.len();
    let mut best: Option<(usize, f64, Vec<f64>)> = None;
    for k in 0..n {
        let Some(residuals) = problem.residuals_without(k, start, scale) else {
            continue;
        };
        let left_out = problem.slots_of_reading(k);
        let others = residuals
            .iter()
            .enumerate()
            .filter(|(slot, _)| !left_out.contains(slot))
            // A NaN residual is as bad as any.
            .map(|(_, r)| if r.is_nan() { f64::INFINITY } else { r.abs() })
            .fold(0.0, f64::max);
        if others <= limit && best.as_ref().is_none_or(|(_, worst, _)| others < *worst) {
            best = Some((k, others, residuals));
        }
    }
    let (k, _, residuals) = best?;
    if !within(residuals[k], limit) {
        return Some(ReduceError::ReadingDoesNotFit {
            index: k,
            position: prep.positions[k],
            residual_nt: -residuals[k],
            limit_nt: limit,
        });
    }
    problem
        .scalar_readings()
        .find(|&(reading, slot)| reading == k && !within(residuals[slot], limit))
        .map(|(_, slot)| ReduceError::ScalarDoesNotFit {
            index: k,
            residual_nt: -residuals[slot],
            limit_nt: limit,
        })
}

/// Refuses the residuals beyond `limit` in a fixed order: the reading with the largest
/// residual first, then each scale reading and scalar value in turn.
fn worst_first(
    prep: &Prepared<'_>,
    problem: &Problem,
    residuals: &[f64],
    limit: f64,
) -> Result<(), ReduceError> {
    let set = prep.set;
    let n = set.readings.len();
    let worst = (0..n).max_by(|&a, &b| residuals[a].abs().total_cmp(&residuals[b].abs()));
    if let Some(k) = worst
        && !within(residuals[k], limit)
    {
        return Err(ReduceError::ReadingDoesNotFit {
            index: k,
            position: prep.positions[k],
            residual_nt: -residuals[k],
            limit_nt: limit,
        });
    }
    for (j, &position) in prep.scale_positions.iter().enumerate() {
        let r = residuals[n + j];
        if !within(r, limit) {
            return Err(ReduceError::BadScaleReading {
                index: j,
                reason: format!(
                    "({position}) does not fit the others: fluxgate residual {:.2} nT (limit {limit:.2} nT)",
                    -r
                ),
            });
        }
    }
    for (k, slot) in problem.scalar_readings() {
        let r = residuals[slot];
        if !within(r, limit) {
            return Err(ReduceError::ScalarDoesNotFit {
                index: k,
                residual_nt: -r,
                limit_nt: limit,
            });
        }
    }
    Ok(())
}

/// Refuses the first-order `result` when the readings of the prepared set do not fit the
/// model with its field, offset, collimations and scale value, within the set's limit plus
/// what the method neglects ([`second_order_allowance`]).
pub(crate) fn check_result(prep: &Prepared<'_>, result: &Reduction) -> Result<(), ReduceError> {
    let problem = Problem::of(prep.set);
    let field = match result.baseline {
        Some(b) => b.params(),
        None => [
            result.field.declination,
            result.field.inclination,
            result.field.intensity,
        ],
    };
    // Terms a method could not estimate (a degenerate geometry) are taken as zero, as the
    // exact fit starts from them.
    let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
    let unknowns = [
        field[0],
        field[1],
        field[2],
        finite_or_zero(result.sensor_offset_nt),
        finite_or_zero(result.gamma),
        finite_or_zero(result.epsilon),
    ];
    let scale = result.fluxgate_scale.value;
    let residuals = problem.joint_residuals(field, unknowns[3], unknowns[4], unknowns[5], scale);
    debug_assert_eq!(
        residuals.len(),
        problem.fluxgate_count() + problem.scalar_readings().count()
    );
    let limit = prep.set.limits.max_residual_nt + second_order_allowance(prep, result);
    check_residuals(prep, &problem, &residuals, (unknowns, scale), limit)
}

/// The most the first-order method's own approximation may add to a residual (nT): it drops
/// the terms of second order in the instrument's angular errors, which reach F·δ² with δ the
/// largest of them (a reading's deviation from its position's nominal angles or its tilt,
/// plus the collimations). About 15 nT for errors of 1°, a fraction of a nanotesla for the
/// usual arcminutes: a reading wrong by thousands of nanotesla stays far above it. The
/// deviations are taken from the set's own estimate of D and I, not from the answer being
/// checked (an answer half a turn away would excuse itself), and δ never exceeds the
/// deviation the set's limits accept.
fn second_order_allowance(prep: &Prepared<'_>, result: &Reduction) -> f64 {
    let (d, i) = (prep.d_est, prep.i_est);
    let set = prep.set;
    let angles = set
        .readings
        .iter()
        .zip(&prep.positions)
        .chain(set.scale_readings.iter().zip(&prep.scale_positions))
        .map(|(r, position)| {
            let (dp, db) = position.deviation(r.pose.phi, r.pose.beta, d, i);
            [dp, db, r.pose.tilt_a, r.pose.tilt_b]
                .into_iter()
                .map(f64::abs)
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    let collimation = [result.gamma, result.epsilon]
        .into_iter()
        .filter(|v| v.is_finite())
        .map(f64::abs)
        .sum::<f64>();
    let delta = (angles + collimation).min(set.limits.max_stop_deviation);
    prep.f_mean.abs() * delta * delta
}
