//! The geomagnetic field, given by its elements or as a vector in the base frame (x north,
//! y east, z down).

use nalgebra::Vector3;

/// The geomagnetic field at one place and time, given by its elements: declination and
/// inclination (radians) and total intensity (nT).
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
    /// Returns the horizontal intensity H = F cos I (nT).
    pub fn horizontal(&self) -> f64 {
        self.intensity * self.inclination.cos()
    }

    /// Returns the vertical intensity Z = F sin I (nT), positive downward.
    pub fn vertical(&self) -> f64 {
        self.intensity * self.inclination.sin()
    }

    /// Returns the field vector Ω = (H cos D, H sin D, Z) in the base frame (nT).
    pub fn vector(&self) -> Vector3<f64> {
        let h = self.horizontal();
        Vector3::new(
            h * self.declination.cos(),
            h * self.declination.sin(),
            self.vertical(),
        )
    }

    /// Builds the field whose vector in the base frame is `v` (nT).
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        let h = v.x.hypot(v.y);
        Self {
            declination: v.y.atan2(v.x),
            inclination: v.z.atan2(h),
            intensity: v.norm(),
        }
    }

    /// Builds the field with horizontal intensity `h` (nT), declination `d` (radians) and
    /// vertical intensity `z` (nT).
    pub fn from_hdz(h: f64, d: f64, z: f64) -> Self {
        Self {
            declination: d,
            inclination: z.atan2(h),
            intensity: h.hypot(z),
        }
    }
}
