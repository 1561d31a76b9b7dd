//! Plot series from an adopted-baseline fit.

use diflux_adopt::{AdoptedBaseline, Status};

use super::{ComponentSeries, DifferenceSeries, ObservedPoint, PointStatus};

/// Sampling step of the adopted-baseline line (six hours: smooth at any page width).
const LINE_STEP: f64 = 6.0 * 3600.0;

impl ComponentSeries {
    /// A component panel from a fit: fitted, rejected and flagged observations, the adopted
    /// line over [from, to], and observations of instruments excluded from the fit (manual
    /// checks) as manual points.
    pub fn from_adopted(
        id: &str,
        title: &str,
        unit: &str,
        fit: &AdoptedBaseline,
        from: f64,
        to: f64,
    ) -> Self {
        let mut observed = Vec::new();
        let mut manual = Vec::new();
        for r in &fit.residuals {
            let status = match r.status {
                Status::Used => PointStatus::Used,
                Status::Rejected => PointStatus::Rejected,
                Status::Flagged => PointStatus::Flagged,
                Status::OtherSource => {
                    manual.push((r.time, r.value));
                    continue;
                }
            };
            observed.push(ObservedPoint {
                time: r.time,
                value: r.value,
                status,
            });
        }
        Self {
            id: id.to_string(),
            title: title.to_string(),
            unit: unit.to_string(),
            observed,
            adopted: fit.polylines(from, to, LINE_STEP),
            manual,
        }
    }
}

impl DifferenceSeries {
    /// Adopted (automatic) baseline minus each manual measurement, at the manual
    /// measurement's time; manual measurements are the fit's observations of instruments
    /// excluded from it. Values are multiplied by `scale` (e.g. 60 for arcmin → arcsec).
    pub fn from_adopted(
        id: &str,
        label: &str,
        unit: &str,
        fit: &AdoptedBaseline,
        scale: f64,
    ) -> Self {
        let points = fit
            .residuals
            .iter()
            .filter(|r| r.status == Status::OtherSource)
            .filter_map(|r| r.residual.map(|res| (r.time, -res * scale)))
            .collect();
        Self {
            id: id.to_string(),
            label: label.to_string(),
            unit: unit.to_string(),
            points,
        }
    }
}
