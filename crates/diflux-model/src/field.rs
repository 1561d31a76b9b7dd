//! The geomagnetic field in the base frame (x north, y east, z down).

use nalgebra::Vector3;

/// A field given by its elements: declination, inclination (radians) and intensity (nT).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    /// Declination D, positive east of north (radians).
    pub declination: f64,
    /// Inclination I, positive downward (radians).
    pub inclination: f64,
    /// Total intensity F (nT).
    pub intensity: f64,
}

impl Field {
    /// Horizontal intensity H = F cos I (nT).
    pub fn horizontal(&self) -> f64 {
        self.intensity * self.inclination.cos()
    }

    /// Vertical intensity Z = F sin I (nT).
    pub fn vertical(&self) -> f64 {
        self.intensity * self.inclination.sin()
    }

    /// The field vector Ω = (H cos D, H sin D, Z) in the base frame.
    pub fn vector(&self) -> Vector3<f64> {
        let h = self.horizontal();
        Vector3::new(
            h * self.declination.cos(),
            h * self.declination.sin(),
            self.vertical(),
        )
    }

    /// The field whose vector is `v` (base frame, nT).
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        let h = v.x.hypot(v.y);
        Self {
            declination: v.y.atan2(v.x),
            inclination: v.z.atan2(h),
            intensity: v.norm(),
        }
    }

    /// The field with horizontal intensity `h`, declination `d` and vertical intensity `z`.
    pub fn from_hdz(h: f64, d: f64, z: f64) -> Self {
        Self {
            declination: d,
            inclination: z.atan2(h),
            intensity: h.hypot(z),
        }
    }
}
