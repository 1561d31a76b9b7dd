//! The azimuth mark, whose known azimuth turns raw horizontal-circle readings into true
//! azimuth.

use crate::angles::{DEG, circular_mean, wrap_pi};
use crate::error::ReduceError;
use std::f64::consts::PI;

/// Farthest a mark reading may be from the mean of the mark readings (radians), once the
/// inverted face's 180° has been taken out: 0.5°.
pub const MAX_MARK_SPREAD: f64 = 0.5 * DEG;

/// Returns the circle offset: the angle to add to a raw circle reading φ to get true azimuth.
///
/// Each mark reading is a pair (`phi`, `beta`): the circle reading at which the line of sight
/// points at the mark, and the β it had there, near 0 or 180°. In the inverted face the line
/// of sight points at φ + 180°. Averaging both faces cancels the line of sight's collimation.
/// The readings are refused when there are none, or when one is not a finite number, has a
/// β more than 10° from both faces, or lies more than [`MAX_MARK_SPREAD`] from their mean.
pub fn circle_offset(mark_azimuth: f64, readings: &[(f64, f64)]) -> Result<f64, ReduceError> {
    if readings.is_empty() {
        return Err(ReduceError::Mark("no mark readings".into()));
    }
    let mut directions = Vec::with_capacity(readings.len());
    for (k, &(phi, beta)) in readings.iter().enumerate() {
        if !phi.is_finite() || !beta.is_finite() {
            return Err(ReduceError::Mark(format!(
                "reading {k} is not a finite number"
            )));
        }
        let inverted = wrap_pi(beta - PI).abs() < wrap_pi(beta).abs();
        let face_error = if inverted {
            wrap_pi(beta - PI)
        } else {
            wrap_pi(beta)
        };
        if face_error.abs() > 10.0 * DEG {
            return Err(ReduceError::Mark(format!(
                "reading {k}: beta {:.3}° is in neither face (0° or 180°)",
                beta.to_degrees()
            )));
        }
        directions.push(if inverted { phi + PI } else { phi });
    }
    let mean = circular_mean(directions.iter().copied());
    for (k, d) in directions.iter().enumerate() {
        let spread = wrap_pi(d - mean).abs();
        if spread > MAX_MARK_SPREAD {
            return Err(ReduceError::Mark(format!(
                "reading {k} is {:.3}° from the mean of the mark readings (limit {:.3}°)",
                spread.to_degrees(),
                MAX_MARK_SPREAD.to_degrees()
            )));
        }
    }
    Ok(wrap_pi(mark_azimuth - mean))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_faces_give_the_offset() {
        let off = circle_offset(7.965 * DEG, &[(187.1203 * DEG, 0.0), (7.1211 * DEG, PI)]).unwrap();
        let expected = 7.965 - (187.1203 + 187.1211) / 2.0;
        assert!(
            (off.to_degrees() - (expected + 360.0)).abs() < 1e-9
                || (off.to_degrees() - expected).abs() < 1e-9
        );
    }

    #[test]
    fn disagreeing_marks_are_refused() {
        let err = circle_offset(0.0, &[(10.0 * DEG, 0.0), (191.0 * DEG, PI)]).unwrap_err();
        assert!(err.to_string().contains("from the mean"), "{err}");
        let err = circle_offset(0.0, &[(10.0 * DEG, 90.0 * DEG)]).unwrap_err();
        assert!(err.to_string().contains("neither face"), "{err}");
    }
}
