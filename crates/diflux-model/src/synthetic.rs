//! Synthetic sets made with the exact forward model: the truth the tests, the benchmark and
//! `difluxd paper` reduce against.

use crate::baseline::Baseline;
use crate::field::Field;
use crate::instrument::{InstrumentErrors, Pose, sensor_output};
use crate::positions::Position;
use crate::set::{Limits, Reading, ReadingSet};

/// Deviations of one synthetic set from its nominal positions (radians), in the order of
/// [`Position::ALL`], plus the instrument's errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SetErrors {
    /// Stop error of the vertical axis at each position.
    pub dphi: [f64; 8],
    /// Stop error of the horizontal axis at each position.
    pub dbeta: [f64; 8],
    /// Vertical-axis tilt (A, B) at each position.
    pub tilt: [(f64, f64); 8],
    /// Collimation, offset and the unmodelled terms.
    pub instrument: InstrumentErrors,
}

/// One reading of `position` at time `t` in field `field`, stopped with the errors of `errors`.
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

/// A set of eight labelled readings, one per position, made with the exact forward model for a
/// constant `field`, with scalar F on every reading and readings one minute apart.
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

/// A set in a field that changes during the set: at time t the field is
/// `baseline.field_vector(variometer(t))`, and every reading carries those variometer values.
/// `repeats` readings are taken in each position, `spacing` seconds apart, from `t0`.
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

/// Makes the set's probe have scale value `scale` (its output's field part multiplied by it,
/// the offset of `errors` unchanged), and adds one scale reading per entry of `offsets`: a copy
/// of the first reading of that position with its working axis (φ for D, β for I) turned by
/// the given angle and `dt` seconds later, its output from the exact model in the field
/// `baseline.field_vector(variometer(t))`, carrying those variometer values.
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
