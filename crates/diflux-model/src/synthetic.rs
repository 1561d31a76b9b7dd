//! Synthetic sets made with the exact forward model. Their field is known exactly, so the
//! tests, the benchmark and `difluxd paper` reduce them and compare with that truth.

use crate::baseline::Baseline;
use crate::field::Field;
use crate::instrument::{InstrumentErrors, Pose, sensor_output};
use crate::positions::Position;
use crate::set::{Limits, Reading, ReadingSet};

/// The errors a synthetic set is made with: how far each position's stop is from its nominal
/// angles, and its tilt (radians, in the order of [`Position::ALL`]), plus the instrument's
/// errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SetErrors {
    /// Stop error of the vertical axis at each position.
    pub dphi: [f64; 8],
    /// Stop error of the horizontal axis at each position.
    pub dbeta: [f64; 8],
    /// Vertical-axis tilt (A, B) at each position.
    pub tilt: [(f64, f64); 8],
    /// The instrument's collimation, offset and the terms the reduction does not model.
    pub instrument: InstrumentErrors,
}

/// Makes one reading of `position` at time `t` in `field`, stopped with the errors of
/// `errors`.
fn reading(position: Position, t: f64, field: &Field, errors: &SetErrors) -> Reading {
    let k = position.index();
    let (phi0, beta0) = position.nominal(field.declination, field.inclination);
    let pose = Pose {
        phi: phi0 + errors.dphi[k],
        beta: beta0 + errors.dbeta[k],
        tilt_a: errors.tilt[k].0,
        tilt_b: errors.tilt[k].1,
    };
    Reading {
        kind: position.kind(),
        position: Some(position),
        time: t,
        pose,
        s_nt: sensor_output(&field.vector(), &pose, &errors.instrument),
        scalar_nt: Some(field.intensity),
        variometer: None,
    }
}

/// Makes a set of eight labelled readings, one per position and one minute apart, with the
/// exact forward model for a constant `field`; every reading carries the scalar F.
pub fn synthetic_set(field: &Field, errors: &SetErrors) -> ReadingSet {
    ReadingSet {
        readings: Position::ALL
            .iter()
            .map(|&p| reading(p, 60.0 * p.index() as f64, field, errors))
            .collect(),
        scale_readings: Vec::new(),
        fluxgate_scale: 1.0,
        orientation: None,
        limits: Limits::default(),
    }
}

/// Makes a set in a field that changes during the set: at time t the field is
/// `baseline.field_vector(variometer(t))`, and every reading carries those variometer values.
/// Each position gets `repeats` readings; the readings are `spacing` seconds apart, from
/// `t0`.
pub fn synthetic_set_with_variometer(
    baseline: &Baseline,
    variometer: impl Fn(f64) -> [f64; 3],
    errors: &SetErrors,
    t0: f64,
    spacing: f64,
    repeats: usize,
) -> ReadingSet {
    let mut readings = Vec::new();
    for &p in &Position::ALL {
        for _ in 0..repeats {
            let t = t0 + spacing * readings.len() as f64;
            let var = variometer(t);
            let field = Field::from_vector(&baseline.field_vector(var));
            let mut r = reading(p, t, &field, errors);
            r.variometer = Some(var);
            readings.push(r);
        }
    }
    ReadingSet {
        readings,
        scale_readings: Vec::new(),
        fluxgate_scale: 1.0,
        orientation: Some(baseline.orientation()),
        limits: Limits::default(),
    }
}

/// Gives the set's probe the scale value `scale` and adds scale readings.
///
/// The field part of every reading's output is multiplied by `scale`; the offset of `errors`
/// stays as it is. Then each `(position, angle)` of `offsets` adds one scale reading: a copy of
/// the first reading of that position, `dt` seconds later, with its working axis (φ for D, β
/// for I) turned by `angle`. Its output comes from the exact model in the field
/// `baseline.field_vector(variometer(t))`, and it carries those variometer values.
pub fn with_scale(
    mut set: ReadingSet,
    scale: f64,
    offsets: &[(Position, f64)],
    dt: f64,
    errors: &SetErrors,
    baseline: &Baseline,
    variometer: impl Fn(f64) -> [f64; 3],
) -> ReadingSet {
    let offset_nt = errors.instrument.offset_nt;
    let rescale = |s: f64| scale * (s - offset_nt) + offset_nt;
    for r in &mut set.readings {
        r.s_nt = rescale(r.s_nt);
    }
    for &(position, angle) in offsets {
        let Some(mut r) = set
            .readings
            .iter()
            .find(|r| r.position == Some(position))
            .cloned()
        else {
            continue;
        };
        match position.kind() {
            crate::positions::Kind::Declination => r.pose.phi += angle,
            crate::positions::Kind::Inclination => r.pose.beta += angle,
        }
        r.time += dt;
        let var = variometer(r.time);
        r.s_nt = rescale(sensor_output(
            &baseline.field_vector(var),
            &r.pose,
            &errors.instrument,
        ));
        r.variometer = Some(var);
        set.scale_readings.push(r);
    }
    set
}
