//! Turns a recorded set into the reduction's input: true azimuth from the mark, tilt from the
//! inclinometer dips, and the variometer and scalar values at each reading's own time.

use crate::record::SetRecord;
use diflux_model::angles::wrap_tau;
use diflux_model::instrument::tilt_from_dips;
use diflux_model::{Limits, Orientation, Pose, Reading, ReadingSet};

/// Why a recorded set cannot be turned into the reduction's input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// The variometer has no value at a reading's time.
    #[error("no variometer value at {time} (reading {index})")]
    NoVariometer {
        /// Reading index.
        index: usize,
        /// Its Unix time (seconds).
        time: f64,
    },
    /// The inclinometer dips cannot separate the tilt from the inclinometer's zero offsets.
    #[error("the inclinometer dips of the set do not determine the tilt")]
    TiltUndetermined,
}

/// How a recorded set is completed for the reduction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputOptions {
    /// The circle offset (radians): true azimuth = raw circle + offset.
    pub circle_offset: f64,
    /// Variometer orientation; `None` reduces with a constant field.
    pub orientation: Option<Orientation>,
    /// The pier difference F(DI pier) − F(scalar pier) (nT), added to every scalar value.
    pub delta_f_nt: f64,
    /// The limits beyond which the reduction refuses the set.
    pub limits: Limits,
    /// The fluxgate's scale value assumed when the set has no scale readings.
    pub fluxgate_scale: f64,
}

/// Builds the reduction's set from a recorded one; `variometer(t)` gives the variometer's
/// components at Unix time t.
///
/// The tilt is one (A, B) for the whole set, fitted together with the inclinometer's zero
/// offsets to every reading's dips (each D and I pair is 180° apart, which separates them).
/// Scale readings go into the set's scale readings.
pub fn reading_set(
    record: &SetRecord,
    options: &InputOptions,
    variometer: impl Fn(f64) -> Option<[f64; 3]>,
) -> Result<ReadingSet, InputError> {
    let dips: Vec<(f64, f64, f64)> = record
        .readings
        .iter()
        .map(|r| {
            let m = &r.measurement;
            (m.phi + options.circle_offset, m.dip_along, m.dip_across)
        })
        .collect();
    let ((a, b), _offsets) = tilt_from_dips(&dips).ok_or(InputError::TiltUndetermined)?;
    let mut readings = Vec::with_capacity(record.readings.len());
    let mut scale_readings = Vec::new();
    for (index, r) in record.readings.iter().enumerate() {
        let m = &r.measurement;
        let var = match options.orientation {
            None => None,
            Some(_) => Some(variometer(m.time).ok_or(InputError::NoVariometer {
                index,
                time: m.time,
            })?),
        };
        let target = if r.scale {
            &mut scale_readings
        } else {
            &mut readings
        };
        target.push(Reading {
            kind: r.position.kind(),
            position: Some(r.position),
            time: m.time,
            pose: Pose {
                phi: wrap_tau(m.phi + options.circle_offset),
                beta: m.beta,
                tilt_a: a,
                tilt_b: b,
            },
            s_nt: m.s_nt,
            scalar_nt: m.scalar_nt.map(|f| f + options.delta_f_nt),
            variometer: var,
        });
    }
    Ok(ReadingSet {
        readings,
        scale_readings,
        fluxgate_scale: options.fluxgate_scale,
        orientation: options.orientation,
        limits: options.limits,
    })
}
