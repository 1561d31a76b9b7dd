//! The baseline plot of a date range: each component's observed, flagged and rejected sets
//! with the adopted baseline, manual measurements beside them and their differences, and the
//! instrument's health (S0, δ·H, ε·Z).

use super::{BaselinePlot, ComponentSeries, DifferenceSeries, Event, HealthSeries};

use crate::ReportError;
use crate::adoption::Adoption;
use crate::data::{DateRange, SetRow};
use diflux_model::time::unix_seconds;

/// The plot's data.
pub fn baseline_plot(rows: &[SetRow], a: &Adoption, range: &DateRange) -> BaselinePlot {
    let from = unix_seconds(range.start());
    let to = unix_seconds(range.end());
    let fitted: Vec<&SetRow> = rows.iter().filter(|r| a.is_fitted(r)).collect();
    let compared = rows.len() - fitted.len();
    let mut plot = BaselinePlot {
        station: fitted
            .first()
            .or(rows.first().as_ref())
            .map_or(String::new(), |r| r.station.clone()),
        subtitle: format!(
            "{} sets of the {} instrument ({} flagged), {} manual check sets; adopted: {}",
            fitted.len(),
            a.config.sources.join(", "),
            fitted.iter().filter(|r| !r.is_good()).count(),
            compared,
            method_words(a),
        ),
        from,
        to,
        ..BaselinePlot::default()
    };
    for c in &a.components {
        let Some(fit) = &c.fit else { continue };
        let unit = if c.component.unit == "min" {
            "arcmin"
        } else {
            c.component.unit
        };
        plot.components.push(ComponentSeries::from_adopted(
            c.component.id,
            c.component.title,
            unit,
            fit,
            from,
            to,
        ));
        let diff = if c.component.unit == "min" {
            DifferenceSeries::from_adopted(c.component.id, c.component.id, "arcsec", fit, 60.0)
        } else {
            DifferenceSeries::from_adopted(c.component.id, c.component.id, unit, fit, 1.0)
        };
        if !diff.points.is_empty() {
            plot.differences.push(diff);
        }
    }
    let health = |id: &str, label: &str, f: fn(&SetRow) -> Option<f64>| HealthSeries {
        id: id.into(),
        label: label.into(),
        points: fitted
            .iter()
            .filter_map(|r| f(r).map(|v| (r.time(), v)))
            .collect(),
    };
    plot.health = vec![
        health("s0", "S0", |r| r.result.s0_nt),
        health("delta-h", "δ·H", |r| r.result.delta_h_nt),
        health("eps-z", "ε·Z", |r| r.result.epsilon_z_nt),
    ];
    plot.health.retain(|h| !h.points.is_empty());
    plot.events = a
        .discontinuities
        .iter()
        .map(|d| Event {
            time: d.time,
            label: d.reason.clone(),
        })
        .collect();
    plot
}

fn method_words(a: &Adoption) -> String {
    use diflux_adopt::Method;
    match a.config.method {
        Method::Polynomial => format!("robust polynomial of degree {}", a.config.degree),
        Method::Spline => format!(
            "robust smoothing spline, knots every {} d",
            a.config.knot_spacing_days
        ),
    }
}

/// The plot as an SVG document.
pub fn svg(rows: &[SetRow], a: &Adoption, range: &DateRange) -> Result<String, ReportError> {
    Ok(baseline_plot(rows, a, range).to_svg()?)
}
