//! The rigid-body forward model of the instrument: what the fluxgate reads for a given field,
//! pose and set of instrument errors (seed eq. 1, 2 and 5, in the instrument notes' frames,
//! which `docs/reduction.md` sets out).
//!
//! `S = e_x · (C(γ, ε) · W(E, F, K) · Ry(β) · M(M) · G(G) · Rz(φ) · T(A, B) · Ω) + S0`
//!
//! The seed writes every error as a small-angle matrix `I − [w]×` for a rotation vector `w`;
//! here each is the exact rotation `Rotation3::from_scaled_axis(w).transpose()`, so the chain
//! stays a real rigid body however large the errors are.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// The instrument's pose at one reading: its two axis angles and the tilt of its vertical
/// axis, all in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Vertical-axis (azimuth) angle φ: the true azimuth the sensor points at when β = 0.
    pub phi: f64,
    /// Horizontal-axis angle β; positive raises the sensor.
    pub beta: f64,
    /// Vertical-axis tilt A (rotation about the base y axis).
    pub tilt_a: f64,
    /// Vertical-axis tilt B (rotation about the base x axis).
    pub tilt_b: f64,
}

/// The instrument's error parameters, which the four-position method does not observe
/// directly.
///
/// The reductions estimate γ, ε and S0. Only the simulator uses the others, so that the
/// reduction is tested against errors it does not model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InstrumentErrors {
    /// Collimation γ: the angle in azimuth between the sensor's magnetic axis and the
    /// horizontal-axis frame's x axis.
    pub gamma: f64,
    /// Collimation ε: the angle in elevation between the sensor's magnetic axis and that x
    /// axis.
    pub epsilon: f64,
    /// Fluxgate zero offset S0 (nT).
    pub offset_nt: f64,
    /// Horizontal-axis wobble E (rotation about the horizontal-axis frame's z axis).
    pub wobble_e: f64,
    /// Horizontal-axis wobble F (rotation about the horizontal-axis frame's y axis).
    pub wobble_f: f64,
    /// Horizontal-axis encoder error K (rotation about the horizontal-axis frame's x axis).
    pub encoder_k: f64,
    /// Horizontal-axis tilt M: the trunnion axis not perpendicular to the vertical axis
    /// (rotation about the alidade's x axis).
    pub axis_tilt_m: f64,
    /// Vertical-axis encoder error G (rotation about the alidade's z axis).
    pub encoder_g: f64,
}

impl InstrumentErrors {
    /// Returns an instrument whose only errors are collimation and offset, the parameters
    /// the reduction estimates.
    pub fn collimation(gamma: f64, epsilon: f64, offset_nt: f64) -> Self {
        Self {
            gamma,
            epsilon,
            offset_nt,
            ..Self::default()
        }
    }
}

/// Returns the exact passive rotation by rotation vector `w`, whose first-order form is the
/// seed's small-angle matrix `I − [w]×`.
pub fn small_rotation(w: Vector3<f64>) -> Matrix3<f64> {
    Rotation3::from_scaled_axis(w).transpose().into_inner()
}

/// Returns the passive rotation about z by φ: `[[c, s, 0], [−s, c, 0], [0, 0, 1]]`.
pub fn rz(phi: f64) -> Matrix3<f64> {
    let (s, c) = phi.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Returns the passive rotation about y by β: `[[c, 0, −s], [0, 1, 0], [s, 0, c]]`.
pub fn ry(beta: f64) -> Matrix3<f64> {
    let (s, c) = beta.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Returns the vertical-axis tilt T(A, B) as an exact rotation.
pub fn tilt(a: f64, b: f64) -> Matrix3<f64> {
    small_rotation(Vector3::new(b, a, 0.0))
}

/// Returns the collimation C(γ, ε) as an exact rotation.
pub fn collimation(gamma: f64, epsilon: f64) -> Matrix3<f64> {
    small_rotation(Vector3::new(0.0, epsilon, gamma))
}

/// Returns the rotation from the base frame to the horizontal-axis frame, without the
/// collimation C: `W(E, F, K) · Ry(β) · M · G · Rz(φ) · T(A, B)`.
///
/// The reduction computes this once per reading, since only C depends on its unknowns.
pub fn frame_without_collimation(pose: &Pose, err: &InstrumentErrors) -> Matrix3<f64> {
    let t = tilt(pose.tilt_a, pose.tilt_b);
    let g = small_rotation(Vector3::new(0.0, 0.0, err.encoder_g));
    let m = small_rotation(Vector3::new(err.axis_tilt_m, 0.0, 0.0));
    let w = small_rotation(Vector3::new(err.encoder_k, err.wobble_f, err.wobble_e));
    w * ry(pose.beta) * m * g * rz(pose.phi) * t
}

/// Returns the sensor's magnetic axis in base coordinates, the unit vector
/// `u = (C·…·T)ᵀ e_x`.
pub fn sensor_axis(pose: &Pose, err: &InstrumentErrors) -> Vector3<f64> {
    let chain = collimation(err.gamma, err.epsilon) * frame_without_collimation(pose, err);
    chain.row(0).transpose()
}

/// Returns the fluxgate output S (nT) for the field vector `omega` (base frame, nT).
pub fn sensor_output(omega: &Vector3<f64>, pose: &Pose, err: &InstrumentErrors) -> f64 {
    sensor_axis(pose, err).dot(omega) + err.offset_nt
}

/// Returns the fluxgate output from the first-order expansion of the forward model (seed
/// eq. 6), for comparing the exact model with the seed's expansion; the reductions do not
/// use it.
pub fn sensor_output_first_order(
    h: f64,
    z: f64,
    d: f64,
    pose: &Pose,
    gamma: f64,
    epsilon: f64,
    offset_nt: f64,
) -> f64 {
    let Pose {
        phi,
        beta,
        tilt_a: a,
        tilt_b: b,
    } = *pose;
    let (sb, cb) = beta.sin_cos();
    -h * gamma * (phi - d).sin() + h * (cb - epsilon * sb) * (phi - d).cos()
        - h * (sb + epsilon * cb) * (a * d.cos() - b * d.sin())
        + z * gamma * (a * phi.sin() + b * phi.cos())
        + z * (-a * phi.cos() + b * phi.sin()) * (cb - epsilon * sb)
        - z * (sb + epsilon * cb)
        + offset_nt
}

/// Returns how far the alidade's x axis dips downward at azimuth φ for tilt (A, B):
/// `−A cos φ + B sin φ`.
pub fn alidade_dip(phi: f64, a: f64, b: f64) -> f64 {
    -a * phi.cos() + b * phi.sin()
}

/// Returns the dips (along, across) that an inclinometer on the alidade sees at azimuth φ for
/// tilt (A, B), without its zero offsets.
pub fn inclinometer_dips(phi: f64, a: f64, b: f64) -> (f64, f64) {
    let (s, c) = phi.sin_cos();
    (b * s - a * c, a * s + b * c)
}

/// Separates the tilt (A, B) from the inclinometer's zero offsets (o_x, o_y), given the dips
/// at φ and at φ + 180°.
///
/// Returns `((a, b), (o_x, o_y))`.
pub fn tilt_from_dip_pair(
    phi: f64,
    along: f64,
    across: f64,
    along_opposite: f64,
    across_opposite: f64,
) -> ((f64, f64), (f64, f64)) {
    // At φ+180° the tilt part of each dip changes sign while the offsets stay.
    let t_along = (along - along_opposite) / 2.0;
    let t_across = (across - across_opposite) / 2.0;
    let (s, c) = phi.sin_cos();
    // Invert along = B s − A c, across = A s + B c.
    let a = -t_along * c + t_across * s;
    let b = t_along * s + t_across * c;
    (
        (a, b),
        (
            (along + along_opposite) / 2.0,
            (across + across_opposite) / 2.0,
        ),
    )
}

/// Fits the tilt (A, B) and the inclinometer's zero offsets (o_x, o_y) by least squares to
/// dips `(φ, along, across)` taken at several azimuths.
///
/// Returns `((a, b), (o_x, o_y))`, or `None` when every dip was taken at one azimuth: there
/// the tilt and the offsets enter the dips alike and cannot be told apart. Azimuths 180°
/// apart separate them best.
pub fn tilt_from_dips(samples: &[(f64, f64, f64)]) -> Option<((f64, f64), (f64, f64))> {
    // Unknowns (A, B, o_x, o_y); along = −A c + B s + o_x, across = A s + B c + o_y.
    let mut rows = Vec::with_capacity(2 * samples.len());
    for &(phi, along, across) in samples {
        let (s, c) = phi.sin_cos();
        rows.push((vec![-c, s, 1.0, 0.0], along));
        rows.push((vec![s, c, 0.0, 1.0], across));
    }
    let x = crate::linalg::least_squares(&rows)?;
    Some(((x[0], x[1]), (x[2], x[3])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angles::{ARCSEC, DEG};

    #[test]
    fn tilt_and_offsets_separate_from_opposite_azimuths() {
        let (a, b, ox, oy) = (37.0 * ARCSEC, -12.0 * ARCSEC, 5.0 * ARCSEC, -8.0 * ARCSEC);
        let samples: Vec<(f64, f64, f64)> = [10.0, 190.0, 100.0, 280.0]
            .iter()
            .map(|&deg| {
                let phi = deg * DEG;
                let (along, across) = inclinometer_dips(phi, a, b);
                (phi, along + ox, across + oy)
            })
            .collect();
        let ((fa, fb), (fox, foy)) = tilt_from_dips(&samples).unwrap();
        for (got, want) in [(fa, a), (fb, b), (fox, ox), (foy, oy)] {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        let ((pa, pb), _) = tilt_from_dip_pair(
            samples[0].0,
            samples[0].1,
            samples[0].2,
            samples[1].1,
            samples[1].2,
        );
        assert!((pa - a).abs() < 1e-12 && (pb - b).abs() < 1e-12);
        // One azimuth alone cannot separate tilt from offsets.
        assert!(tilt_from_dips(&samples[..1]).is_none());
    }
}
