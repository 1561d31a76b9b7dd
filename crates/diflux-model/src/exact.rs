//! The exact reduction: fits the full forward model to every reading of a set by nonlinear
//! least squares, starting from the first-order answer.
//!
//! Unknowns: the field (D, I, F) or, with a variometer, the three baselines; the sensor offset
//! S0; the collimations γ and ε; the fluxgate's scale value when the set has scale readings.
//! Observations: every fluxgate reading (S, nT) and every scalar value (F, nT), both in nT so
//! that they weigh alike. Each reading's field comes from its own variometer values, and its
//! sensor axis from its own angles and tilt, with exact rotations.

use crate::angles::wrap_pi;
use crate::baseline::Baseline;
use crate::error::ReduceError;
use crate::field::Field;
use crate::first_order::first_order_start;
use crate::instrument::{InstrumentErrors, collimation, frame_without_collimation};
use crate::lm::{Fit, jacobian, solve};
use crate::plausibility::check_residuals;
use crate::positions::Kind;
use crate::prepare::prepare;
use crate::result::{HalfEstimate, Method, Reduction, ScaleValue, Uncertainty};
use crate::set::{Orientation, ReadingSet};
use nalgebra::{Matrix3, Vector3};

const ANGLE_STEP: f64 = 1e-7;
const NT_STEP: f64 = 1e-3;
const SCALE_STEP: f64 = 1e-7;

/// Says whether a fit holds the fluxgate scale value or fits it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scale {
    /// Held at this value.
    Fixed(f64),
    /// The unknown at this index of the parameter vector.
    Fitted(usize),
}

impl Scale {
    fn value(self, p: &[f64]) -> f64 {
        match self {
            Scale::Fixed(k) => k,
            Scale::Fitted(i) => p[i],
        }
    }
}

/// The layout of the fit's unknowns in the parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// `[field × 3, S0, γ, ε]`.
    Joint,
    /// `[field × 3, S0_D, γ, ε_D, S0_I, ε_I]`: each half its own offset and elevation.
    Halves,
}

/// The part of the fitting problem that does not depend on the unknowns, computed once.
/// The fluxgate observations are the set's readings followed by its scale readings.
pub(crate) struct Problem {
    /// For each fluxgate observation, the rotation from the base frame to the
    /// horizontal-axis frame, without collimation.
    frames: Vec<Matrix3<f64>>,
    kinds: Vec<Kind>,
    observed: Vec<f64>,
    variometer: Vec<[f64; 3]>,
    /// (reading index, F at the DI pier).
    scalars: Vec<(usize, f64)>,
    orientation: Option<Orientation>,
}

impl Problem {
    /// The problem of fitting `set`.
    pub(crate) fn of(set: &ReadingSet) -> Self {
        let none = InstrumentErrors::default();
        let fluxgate = || set.readings.iter().chain(&set.scale_readings);
        Problem {
            frames: fluxgate()
                .map(|r| frame_without_collimation(&r.pose, &none))
                .collect(),
            kinds: fluxgate().map(|r| r.kind).collect(),
            observed: fluxgate().map(|r| r.s_nt).collect(),
            variometer: fluxgate()
                .map(|r| r.variometer.unwrap_or([0.0; 3]))
                .collect(),
            scalars: set
                .readings
                .iter()
                .enumerate()
                .filter_map(|(k, r)| Some((k, r.scalar_nt?)))
                .collect(),
            orientation: set.orientation,
        }
    }

    /// The fluxgate observations' count: the readings, then the scale readings.
    pub(crate) fn fluxgate_count(&self) -> usize {
        self.observed.len()
    }

    /// The readings that carry a scalar value, each with the index of its residual.
    pub(crate) fn scalar_readings(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let n = self.observed.len();
        self.scalars
            .iter()
            .enumerate()
            .map(move |(j, &(k, _))| (k, n + j))
    }

    /// Returns the residuals, fitted minus observed (nT), of the joint model with the field
    /// or baselines `field` (as the fit's first three unknowns), offset `s0`, collimations
    /// `gamma` and `epsilon`, and the fluxgate scale value `scale`.
    pub(crate) fn joint_residuals(
        &self,
        field: [f64; 3],
        s0: f64,
        gamma: f64,
        epsilon: f64,
        scale: f64,
    ) -> Vec<f64> {
        let p = [field[0], field[1], field[2], s0, gamma, epsilon];
        let mut out = vec![0.0; self.residual_count()];
        self.residuals(Layout::Joint, Scale::Fixed(scale), &p, &mut out);
        out
    }

    fn residual_count(&self) -> usize {
        self.observed.len() + self.scalars.len()
    }

    /// Returns the residual slots of reading `k`: its fluxgate observation and, when it has
    /// one, its scalar value.
    pub(crate) fn slots_of_reading(&self, k: usize) -> Vec<usize> {
        let n = self.observed.len();
        std::iter::once(k)
            .chain(
                self.scalars
                    .iter()
                    .enumerate()
                    .filter(|(_, (reading, _))| *reading == k)
                    .map(|(j, _)| n + j),
            )
            .collect()
    }

    /// Returns every residual, fitted minus observed (nT, ordered as
    /// [`Problem::joint_residuals`]), of the joint model fitted to all observations but those
    /// of reading `k` (its fluxgate reading and its scalar value), from the unknowns `start`
    /// (`[field × 3, S0, γ, ε]`) with the fluxgate scale value held at `scale`. The left-out
    /// reading's own residuals say how far it is from what the others predict. None when that
    /// fit does not converge.
    pub(crate) fn residuals_without(
        &self,
        k: usize,
        start: [f64; 6],
        scale: f64,
    ) -> Option<Vec<f64>> {
        let left_out = self.slots_of_reading(k);
        let m = self.residual_count();
        let fit = solve(
            |p: &[f64], r: &mut [f64]| {
                self.residuals(Layout::Joint, Scale::Fixed(scale), p, r);
                for &slot in &left_out {
                    r[slot] = 0.0;
                }
            },
            &start,
            &steps(self.orientation, Layout::Joint),
            m,
        )
        .ok()?;
        let mut all = vec![0.0; m];
        self.residuals(Layout::Joint, Scale::Fixed(scale), &fit.params, &mut all);
        Some(all)
    }

    fn field_vector(&self, p: &[f64], k: usize) -> Vector3<f64> {
        match self.orientation {
            None => Field {
                declination: p[0],
                inclination: p[1],
                intensity: p[2],
            }
            .vector(),
            Some(o) => {
                Baseline::from_params(o, [p[0], p[1], p[2]]).field_vector(self.variometer[k])
            }
        }
    }

    /// Writes the residuals, fitted minus observed (nT), into `out`: fluxgate observations
    /// first, then scalar values.
    fn residuals(&self, layout: Layout, scale: Scale, p: &[f64], out: &mut [f64]) {
        let k_scale = scale.value(p);
        let (s0_d, eps_d, s0_i, eps_i) = match layout {
            Layout::Joint => (p[3], p[5], p[3], p[5]),
            Layout::Halves => (p[3], p[5], p[6], p[7]),
        };
        let gamma = p[4];
        let axis_d: Vector3<f64> = collimation(gamma, eps_d).row(0).transpose();
        let axis_i: Vector3<f64> = if layout == Layout::Joint {
            axis_d
        } else {
            collimation(gamma, eps_i).row(0).transpose()
        };
        let n = self.observed.len();
        for (k, slot) in out[..n].iter_mut().enumerate() {
            let (c, s0) = match self.kinds[k] {
                Kind::Declination => (&axis_d, s0_d),
                Kind::Inclination => (&axis_i, s0_i),
            };
            let u = self.frames[k].transpose() * c;
            *slot = k_scale * u.dot(&self.field_vector(p, k)) + s0 - self.observed[k];
        }
        for (j, &(k, f)) in self.scalars.iter().enumerate() {
            out[n + j] = self.field_vector(p, k).norm() - f;
        }
    }
}

fn steps(orientation: Option<Orientation>, layout: Layout) -> Vec<f64> {
    let mut s = match orientation {
        None => vec![ANGLE_STEP, ANGLE_STEP, NT_STEP],
        Some(Orientation::Hez) => vec![NT_STEP, ANGLE_STEP, NT_STEP],
        Some(Orientation::Xyz) => vec![NT_STEP, NT_STEP, NT_STEP],
    };
    s.extend([NT_STEP, ANGLE_STEP, ANGLE_STEP]);
    if layout == Layout::Halves {
        s.extend([NT_STEP, ANGLE_STEP]);
    }
    s
}

/// Reduces a set with the exact forward model.
pub fn reduce_exact(set: &ReadingSet) -> Result<Reduction, ReduceError> {
    let prep = prepare(set)?;
    let start = first_order_start(&prep)?;
    let problem = Problem::of(set);
    let m = problem.residual_count();
    let field_start = match start.baseline {
        Some(b) => b.params(),
        None => [
            start.field.declination,
            start.field.inclination,
            start.field.intensity,
        ],
    };
    let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
    let mut x0 = vec![
        field_start[0],
        field_start[1],
        field_start[2],
        finite_or_zero(start.sensor_offset_nt),
        finite_or_zero(start.gamma),
        finite_or_zero(start.epsilon),
    ];
    let mut joint_steps = steps(set.orientation, Layout::Joint);
    let scale = if set.scale_readings.is_empty() {
        Scale::Fixed(set.fluxgate_scale)
    } else {
        x0.push(start.fluxgate_scale.value);
        joint_steps.push(SCALE_STEP);
        Scale::Fitted(x0.len() - 1)
    };
    let fit = solve(
        |p: &[f64], r: &mut [f64]| problem.residuals(Layout::Joint, scale, p, r),
        &x0,
        &joint_steps,
        m,
    )
    .map_err(|e| ReduceError::NoConvergence {
        iterations: e.iterations,
    })?;

    // The joint unknowns, without the scale value.
    let fitted: [f64; 6] = std::array::from_fn(|i| fit.params[i]);
    check_residuals(
        &prep,
        &problem,
        &fit.residuals,
        (fitted, scale.value(&fit.params)),
        set.limits.max_residual_nt,
    )?;

    let var_ref = prep.var_ref;
    let derived = |p: &[f64], out: &mut [f64]| {
        let field = field_at_reference(set.orientation, p, var_ref);
        out[0] = field.declination;
        out[1] = field.inclination;
        out[2] = field.intensity;
        out[3] = field.horizontal();
        out[4] = field.vertical();
        out[5] = p[3];
        out[6] = p[4] * field.horizontal();
        out[7] = p[5] * field.vertical();
        out[8] = p[0];
        out[9] = p[1];
        out[10] = p[2];
        out[11] = scale.value(p);
    };
    let mut values = [0.0; DERIVED];
    derived(&fit.params, &mut values);
    let field = field_at_reference(set.orientation, &fit.params, var_ref);
    let uncertainty = uncertainty(
        &fit,
        problem.observed.len(),
        &joint_steps,
        &derived,
        set.orientation.is_some(),
    );

    let scale_value = scale.value(&fit.params);
    let halves = fit_halves(&problem, set.orientation, &fit.params, scale_value);
    let z_ref = field.vertical();
    let (d_half, i_half) = match halves {
        Some(p) => (
            HalfEstimate {
                sensor_offset_nt: p[3],
                epsilon_z_nt: p[5] * z_ref,
            },
            HalfEstimate {
                sensor_offset_nt: p[6],
                epsilon_z_nt: p[7] * z_ref,
            },
        ),
        None => (start.d_half, start.i_half),
    };
    let n = set.readings.len();
    let residuals: Vec<f64> = fit.residuals[..n].iter().map(|r| -r).collect();
    let rms = (residuals.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
    Ok(Reduction {
        method: Method::Exact,
        reference_time: prep.reference_time,
        field,
        baseline: set.orientation.map(|o| {
            let mut p = [fit.params[0], fit.params[1], fit.params[2]];
            if o == Orientation::Hez {
                p[1] = wrap_pi(p[1]);
            }
            Baseline::from_params(o, p)
        }),
        sensor_offset_nt: values[5],
        gamma: fit.params[4],
        epsilon: fit.params[5],
        delta_h_nt: values[6],
        epsilon_z_nt: values[7],
        fluxgate_scale: ScaleValue {
            value: scale_value,
            readings: set.scale_readings.len(),
            spread: start.fluxgate_scale.spread,
        },
        d_half,
        i_half,
        positions: prep.positions,
        residuals_nt: Some(residuals),
        residual_rms_nt: Some(rms),
        uncertainty,
        iterations: fit.iterations,
    })
}

fn field_at_reference(
    orientation: Option<Orientation>,
    p: &[f64],
    var_ref: Option<[f64; 3]>,
) -> Field {
    let mut field = match orientation {
        None => Field {
            declination: p[0],
            inclination: p[1],
            intensity: p[2],
        },
        Some(o) => Field::from_vector(
            &Baseline::from_params(o, [p[0], p[1], p[2]]).field_vector(var_ref.unwrap_or([0.0; 3])),
        ),
    };
    field.declination = wrap_pi(field.declination);
    field
}

/// Returns the one-sigma uncertainties of the derived quantities, when the set has redundant
/// fluxgate readings.
///
/// The fit weighs fluxgate and scalar residuals alike, but their noise differs (a fluxgate
/// reads to tenths of a nT, an Overhauser to hundredths), so each group gets its own variance.
/// The fluxgate's comes from its residuals, with every unknown but the field's intensity spent
/// on them: five (two for the field's direction, S0, γ, ε), six with a fitted scale value.
/// The scalar's comes from its residuals with one unknown (the intensity) spent, and is
/// floored at [`SCALAR_NOISE_FLOOR_NT`]. The covariance is the sandwich form for an
/// unweighted fit.
fn uncertainty<G>(
    fit: &Fit,
    n_fluxgate: usize,
    steps: &[f64],
    derived: &G,
    with_baseline: bool,
) -> Option<Uncertainty>
where
    G: Fn(&[f64], &mut [f64]),
{
    let (m, n) = fit.jacobian.shape();
    // Every unknown but the field's intensity is spent on the fluxgate readings.
    let spent = n - 1;
    if n_fluxgate <= spent {
        return None;
    }
    let rss = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let fluxgate_var = rss(&fit.residuals[..n_fluxgate]) / (n_fluxgate - spent) as f64;
    let n_scalar = m - n_fluxgate;
    let scalar_var = if n_scalar > 1 {
        rss(&fit.residuals[n_fluxgate..]) / (n_scalar - 1) as f64
    } else {
        0.0
    }
    .max(SCALAR_NOISE_FLOOR_NT * SCALAR_NOISE_FLOOR_NT);
    let jt = fit.jacobian.transpose();
    let bread = (&jt * &fit.jacobian).try_inverse()?;
    let mut meat = nalgebra::DMatrix::<f64>::zeros(n, n);
    for i in 0..m {
        let w = if i < n_fluxgate {
            fluxgate_var
        } else {
            scalar_var
        };
        let row = fit.jacobian.row(i);
        meat += row.transpose() * row * w;
    }
    let cov = &bread * meat * &bread;
    let g = jacobian(derived, &fit.params, steps, DERIVED);
    let cov_g = &g * cov * g.transpose();
    let sigma = |i: usize| cov_g[(i, i)].max(0.0).sqrt();
    Some(Uncertainty {
        declination: sigma(0),
        inclination: sigma(1),
        intensity_nt: sigma(2),
        horizontal_nt: sigma(3),
        vertical_nt: sigma(4),
        sensor_offset_nt: sigma(5),
        delta_h_nt: sigma(6),
        epsilon_z_nt: sigma(7),
        baseline: with_baseline.then(|| [sigma(8), sigma(9), sigma(10)]),
        fluxgate_scale: sigma(11),
    })
}

/// How many quantities are derived from the fit's parameters for the result and its
/// uncertainties.
const DERIVED: usize = 12;

/// The smallest standard deviation assumed for a scalar value (nT): an Overhauser
/// magnetometer's resolution.
pub const SCALAR_NOISE_FLOOR_NT: f64 = 0.01;

/// Refits with a separate offset and elevation collimation for each half. This is the
/// observers' check that S0 and ε·Z agree between the D and the I readings.
fn fit_halves(
    problem: &Problem,
    orientation: Option<Orientation>,
    joint: &[f64],
    scale: f64,
) -> Option<Vec<f64>> {
    let mut x0 = joint[..6].to_vec();
    x0.extend([joint[3], joint[5]]);
    let steps = steps(orientation, Layout::Halves);
    solve(
        |p: &[f64], r: &mut [f64]| problem.residuals(Layout::Halves, Scale::Fixed(scale), p, r),
        &x0,
        &steps,
        problem.residual_count(),
    )
    .ok()
    .map(|fit| fit.params)
}
