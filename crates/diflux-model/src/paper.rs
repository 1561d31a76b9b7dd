//! The seed paper's simulation experiments (Table 5, Figs. 4 and 5), run on synthetic sets
//! made with the exact forward model, for `difluxd paper`, the tests and the benchmark.

use crate::angles::{ARCMIN, to_arcsec, wrap_pi};
use crate::error::ReduceError;
use crate::field::Field;
use crate::instrument::InstrumentErrors;
pub use crate::random::SplitMix64;
use crate::result::Method;
use crate::set::ReadingSet;
pub use crate::synthetic::{SetErrors, synthetic_set};

/// Returns the field of the seed's Table 3 (Shexian station, 2017-12-01).
pub fn table3_field() -> Field {
    Field {
        declination: -322.070 * ARCMIN,
        inclination: 3312.850 * ARCMIN,
        intensity: 53154.6,
    }
}

/// Returns the errors of the seed's Table 5: the stop errors and tilts of the D and the I
/// set.
pub fn table5_errors() -> SetErrors {
    let m = ARCMIN;
    let d_tilt = (6.32 * m, 8.86 * m);
    let i_tilt = (-7.55 * m, 1.57 * m);
    SetErrors {
        dphi: [5.32, -6.19, 2.24, -6.67, 2.85, 2.85, 4.51, 4.51].map(|v| v * m),
        dbeta: [0.0, 0.0, 0.0, 0.0, 6.13, 2.34, -7.96, 1.05].map(|v| v * m),
        tilt: [
            d_tilt, d_tilt, d_tilt, d_tilt, i_tilt, i_tilt, i_tilt, i_tilt,
        ],
        instrument: InstrumentErrors::default(),
    }
}

/// Reduces `set` with `method` and returns the errors of its D and I against `truth`, in
/// seconds of arc.
pub fn errors_arcsec(
    set: &ReadingSet,
    truth: &Field,
    method: Method,
) -> Result<(f64, f64), ReduceError> {
    let r = crate::reduce(set, method)?;
    Ok((
        to_arcsec(wrap_pi(r.field.declination - truth.declination)),
        to_arcsec(r.field.inclination - truth.inclination),
    ))
}

/// Names the two stops a sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweptStops {
    /// Δφ1 and Δφ2 (seed Fig. 4): the error of D.
    DeclinationPhi12,
    /// Δβ1 and Δβ2 of the inclination set (seed Fig. 5): the error of I.
    InclinationBeta12,
}

/// The largest absolute errors (arcsec) over one sweep, for each way of reducing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepResult {
    /// Without compensation (seed eq. 12 or 13: the mean of the angles alone).
    pub uncompensated: f64,
    /// With the first-order compensation.
    pub first_order: f64,
    /// With the exact reduction.
    pub exact: f64,
}

/// Varies two stops over ±`range` on a `steps` × `steps` grid, with every other error zero,
/// and returns the largest errors of each way of reducing.
pub fn sweep_two_stops(
    which: SweptStops,
    range: f64,
    steps: usize,
) -> Result<SweepResult, ReduceError> {
    let truth = table3_field();
    let mut out = SweepResult {
        uncompensated: 0.0,
        first_order: 0.0,
        exact: 0.0,
    };
    for a in 0..steps {
        for b in 0..steps {
            let x = -range + 2.0 * range * a as f64 / (steps - 1) as f64;
            let y = -range + 2.0 * range * b as f64 / (steps - 1) as f64;
            let mut e = SetErrors::default();
            let pick = |(d, i): (f64, f64)| match which {
                SweptStops::DeclinationPhi12 => d,
                SweptStops::InclinationBeta12 => i,
            };
            match which {
                SweptStops::DeclinationPhi12 => {
                    e.dphi[0] = x;
                    e.dphi[1] = y;
                    // Eq. 12 takes D as the mean of the four φ minus 180°.
                    out.uncompensated = out.uncompensated.max(to_arcsec((x + y) / 4.0).abs());
                }
                SweptStops::InclinationBeta12 => {
                    e.dbeta[4] = x;
                    e.dbeta[5] = y;
                    // Eq. 13 takes I from the four β alone.
                    out.uncompensated = out.uncompensated.max(to_arcsec((x + y) / 4.0).abs());
                }
            }
            let set = synthetic_set(&truth, &e);
            out.first_order = out
                .first_order
                .max(pick(errors_arcsec(&set, &truth, Method::FirstOrder)?).abs());
            out.exact = out
                .exact
                .max(pick(errors_arcsec(&set, &truth, Method::Exact)?).abs());
        }
    }
    Ok(out)
}

/// Random errors: every stop, tilt and collimation within ±`bound`, offset within ±50 nT.
pub fn random_errors(rng: &mut SplitMix64, bound: f64) -> SetErrors {
    let mut e = SetErrors::default();
    for k in 0..8 {
        e.dphi[k] = rng.symmetric(bound);
        e.dbeta[k] = rng.symmetric(bound);
    }
    // One tilt per half, as an instrument re-levelled between the halves would have.
    let d_tilt = (rng.symmetric(bound), rng.symmetric(bound));
    let i_tilt = (rng.symmetric(bound), rng.symmetric(bound));
    for k in 0..8 {
        e.tilt[k] = if k < 4 { d_tilt } else { i_tilt };
    }
    e.instrument = InstrumentErrors::collimation(
        rng.symmetric(bound),
        rng.symmetric(bound),
        rng.symmetric(50.0),
    );
    e
}

/// The largest absolute errors (arcsec) of D and I over a run of random sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomSweepResult {
    /// The bound on every error (radians).
    pub bound: f64,
    /// The number of sets reduced.
    pub sets: usize,
    /// The largest |ΔD| and |ΔI| of the first-order method.
    pub first_order: (f64, f64),
    /// The largest |ΔD| and |ΔI| of the exact method.
    pub exact: (f64, f64),
}

/// Reduces `sets` random sets, with all errors within ±`bound`, by both methods and returns
/// the largest errors of each; `seed` makes the run reproducible.
pub fn random_sweep(bound: f64, sets: usize, seed: u64) -> Result<RandomSweepResult, ReduceError> {
    let truth = table3_field();
    let mut rng = SplitMix64::new(seed);
    let mut out = RandomSweepResult {
        bound,
        sets,
        first_order: (0.0, 0.0),
        exact: (0.0, 0.0),
    };
    for _ in 0..sets {
        let set = synthetic_set(&truth, &random_errors(&mut rng, bound));
        let (d, i) = errors_arcsec(&set, &truth, Method::FirstOrder)?;
        out.first_order = (
            out.first_order.0.max(d.abs()),
            out.first_order.1.max(i.abs()),
        );
        let (d, i) = errors_arcsec(&set, &truth, Method::Exact)?;
        out.exact = (out.exact.0.max(d.abs()), out.exact.1.max(i.abs()));
    }
    Ok(out)
}
