//! SVG plots of a station's baseline series on a shared time axis: one panel per baseline
//! component (observed, flagged and rejected sets, the adopted baseline, manual check
//! measurements), automatic-minus-manual differences, and the instrument's health
//! (S0, δ·H, ε·Z).
//!
//! The figure's input is plain data ([`BaselinePlot`], filled from stored rows by
//! [`baseline_plot`]); its output is the SVG document as a string. Times are Unix seconds
//! (UTC).

mod adopted;
mod axis;
mod render;
mod series;
mod svg;

pub use render::{Layout, render_figure};
pub use series::{baseline_plot, svg};
pub use svg::esc;

/// What happened to an observed baseline value (drawn differently for each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointStatus {
    /// Entered the adopted-baseline fit.
    Used,
    /// Rejected by the fit as an outlier.
    Rejected,
    /// Flagged bad by the quality checks or the observer.
    Flagged,
}

/// One observed baseline value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedPoint {
    /// Unix seconds.
    pub time: f64,
    /// Baseline value in the component's unit.
    pub value: f64,
    /// How it is drawn.
    pub status: PointStatus,
}

/// One baseline component's panel: N0, D0, Z0 (HEZ), X0, Y0, Z0 (XYZ) or the scalar
/// baseline / ΔF.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ComponentSeries {
    /// Short ASCII identifier, used in element ids ("N0" → `panel-N0`, `N0-observed`).
    pub id: String,
    /// Panel heading, e.g. "N0 — horizontal (north) baseline".
    pub title: String,
    /// Unit of every value, e.g. "nT", "arcmin", "arcsec".
    pub unit: String,
    /// The automatic instrument's observed baselines.
    pub observed: Vec<ObservedPoint>,
    /// The adopted baseline, one polyline per segment (so jumps are not bridged).
    pub adopted: Vec<Vec<(f64, f64)>>,
    /// Baselines measured manually (a second instrument), as (time, value).
    pub manual: Vec<(f64, f64)>,
}

/// Automatic-minus-manual differences of one component.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DifferenceSeries {
    /// Component identifier, e.g. "N0".
    pub id: String,
    /// Legend text, e.g. "N0".
    pub label: String,
    /// Unit; components sharing a unit share a panel.
    pub unit: String,
    /// (time, automatic − manual).
    pub points: Vec<(f64, f64)>,
}

/// One instrument-health series (nT), e.g. S0, δ·H or ε·Z.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HealthSeries {
    /// Identifier: conventionally `s0`, `delta-h`, `eps-z` (or `s0-d`, `s0-i`, … when the
    /// D and I estimates are shown apart).
    pub id: String,
    /// Legend text, e.g. "S0", "δ·H", "ε·Z".
    pub label: String,
    /// (time, value in nT).
    pub points: Vec<(f64, f64)>,
}

/// A declared discontinuity, drawn as a dashed vertical line through every panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Unix seconds.
    pub time: f64,
    /// Short label, e.g. "fluxgate replaced".
    pub label: String,
}

/// Everything the baseline plot shows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BaselinePlot {
    /// IAGA station code, e.g. "BOU".
    pub station: String,
    /// Title; empty = "{station} baselines, {from date} to {to date}".
    pub title: String,
    /// Line under the title, e.g. how the baseline was adopted; may be empty.
    pub subtitle: String,
    /// Start of the time axis, Unix seconds.
    pub from: f64,
    /// End of the time axis, Unix seconds.
    pub to: f64,
    /// Baseline component panels, top to bottom.
    pub components: Vec<ComponentSeries>,
    /// Automatic-minus-manual differences (one panel per distinct unit).
    pub differences: Vec<DifferenceSeries>,
    /// Instrument health (one panel, nT); empty = no panel.
    pub health: Vec<HealthSeries>,
    /// Declared discontinuities.
    pub events: Vec<Event>,
}

/// Why a plot could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// The time axis is empty, reversed or not finite.
    #[error("plot time range {from} .. {to} is empty or not finite")]
    BadRange {
        /// Start given.
        from: f64,
        /// End given.
        to: f64,
    },
    /// Nothing to draw at all.
    #[error("nothing to plot: no component, difference or health series")]
    Empty,
    /// Two panels or series would get the same element id.
    #[error("duplicate id {0:?}")]
    DuplicateId(String),
}

/// Glyph family of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Glyph {
    /// Filled circle.
    Circle,
    /// Open circle.
    Ring,
    /// Diagonal cross.
    Cross,
    /// Filled diamond.
    Diamond,
    /// Filled square.
    Square,
    /// Filled upward triangle.
    Triangle,
    /// Connected line, no markers.
    Line,
}

/// One drawable series of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Element id suffix, unique in its panel.
    pub id: String,
    /// Class (kind) of the series: observed, flagged, rejected, adopted, manual,
    /// difference, health.
    pub class: String,
    /// Legend text.
    pub label: String,
    /// Stroke/fill colour (CSS).
    pub color: String,
    /// How points are drawn.
    pub glyph: Glyph,
    /// Points; for [`Glyph::Line`] each inner vector is one polyline.
    pub lines: Vec<Vec<(f64, f64)>>,
    /// Also join the markers with a thin line (time-ordered).
    pub join: bool,
    /// Whether the series sets the vertical range; points of series that do not, and fall
    /// far outside it, are drawn as off-scale arrows at the panel's edge.
    pub sets_range: bool,
}

/// One panel of a figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Element id suffix (`panel-{id}`).
    pub id: String,
    /// Heading above the panel.
    pub title: String,
    /// Vertical axis label (without unit).
    pub axis: String,
    /// Unit, shown with the axis label.
    pub unit: String,
    /// Draw a reference line at zero.
    pub zero_line: bool,
    /// Series, drawn in order (later on top).
    pub series: Vec<Series>,
}

/// A figure: title, shared time axis, panels, events.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title at the top.
    pub title: String,
    /// Subtitle under it (e.g. what the symbols mean); may be empty.
    pub subtitle: String,
    /// Time axis start, Unix seconds.
    pub from: f64,
    /// Time axis end, Unix seconds.
    pub to: f64,
    /// Panels top to bottom.
    pub panels: Vec<Panel>,
    /// Vertical event lines through every panel.
    pub events: Vec<Event>,
}

/// Colours, chosen to stay distinct for colour-blind readers (Okabe-Ito).
mod palette {
    pub const OBSERVED: &str = "#0072b2";
    pub const ADOPTED: &str = "#1a1a1a";
    pub const FLAGGED: &str = "#d55e00";
    pub const REJECTED: &str = "#e69f00";
    pub const MANUAL: &str = "#009e73";
    pub const SERIES: [&str; 6] = [
        "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9",
    ];
}

/// Keeps `[A-Za-z0-9_-]` and turns anything else into `_`, so ids are valid everywhere.
pub fn sanitize_id(id: &str) -> String {
    let s: String = id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "_".to_string() } else { s }
}

/// The panel of one baseline component: observed values by their status, manual DI
/// values when there are any, and the adopted baseline.
fn component_panel(c: &ComponentSeries) -> Panel {
    let id = sanitize_id(&c.id);
    let pick = |status: PointStatus| -> Vec<(f64, f64)> {
        c.observed
            .iter()
            .filter(|p| p.status == status)
            .map(|p| (p.time, p.value))
            .collect()
    };
    let mut series = vec![
        Series {
            id: format!("{id}-observed"),
            class: "observed".into(),
            label: "observed".into(),
            color: palette::OBSERVED.into(),
            glyph: Glyph::Circle,
            lines: vec![pick(PointStatus::Used)],
            join: false,
            sets_range: true,
        },
        Series {
            id: format!("{id}-rejected"),
            class: "rejected".into(),
            label: "rejected by fit".into(),
            color: palette::REJECTED.into(),
            glyph: Glyph::Ring,
            lines: vec![pick(PointStatus::Rejected)],
            join: false,
            sets_range: false,
        },
        Series {
            id: format!("{id}-flagged"),
            class: "flagged".into(),
            label: "flagged".into(),
            color: palette::FLAGGED.into(),
            glyph: Glyph::Cross,
            lines: vec![pick(PointStatus::Flagged)],
            join: false,
            sets_range: false,
        },
    ];
    if !c.manual.is_empty() {
        series.push(Series {
            id: format!("{id}-manual"),
            class: "manual".into(),
            label: "manual DI".into(),
            color: palette::MANUAL.into(),
            glyph: Glyph::Diamond,
            lines: vec![c.manual.clone()],
            join: false,
            sets_range: true,
        });
    }
    series.push(Series {
        id: format!("{id}-adopted"),
        class: "adopted".into(),
        label: "adopted".into(),
        color: palette::ADOPTED.into(),
        glyph: Glyph::Line,
        lines: c.adopted.clone(),
        join: false,
        sets_range: true,
    });
    Panel {
        id,
        title: c.title.clone(),
        axis: c.id.clone(),
        unit: c.unit.clone(),
        zero_line: false,
        series,
    }
}

impl BaselinePlot {
    /// The figure: component panels, difference panels (one per unit), health panel.
    pub fn figure(&self) -> Figure {
        let mut panels: Vec<Panel> = self.components.iter().map(component_panel).collect();
        panels.extend(self.difference_panels());
        panels.extend(self.health_panel());
        let title = if self.title.is_empty() {
            format!(
                "{} baselines, {} to {}",
                self.station,
                axis::date_string(self.from),
                axis::date_string(self.to - 1.0)
            )
        } else {
            self.title.clone()
        };
        Figure {
            title,
            subtitle: self.subtitle.clone(),
            from: self.from,
            to: self.to,
            panels,
            events: self.events.clone(),
        }
    }

    /// The difference panels, one per unit, each with a series per difference.
    fn difference_panels(&self) -> Vec<Panel> {
        let mut units: Vec<&str> = Vec::new();
        for d in &self.differences {
            if !units.contains(&d.unit.as_str()) {
                units.push(&d.unit);
            }
        }
        units
            .into_iter()
            .map(|unit| {
                let id = format!("diff-{}", sanitize_id(unit));
                let names: Vec<&str> = self
                    .differences
                    .iter()
                    .filter(|d| d.unit == unit)
                    .map(|d| d.label.as_str())
                    .collect();
                let series = self
                    .differences
                    .iter()
                    .filter(|d| d.unit == unit)
                    .enumerate()
                    .map(|(k, d)| Series {
                        id: format!("{id}-{}", sanitize_id(&d.id)),
                        class: "difference".into(),
                        label: d.label.clone(),
                        color: palette::SERIES[k % palette::SERIES.len()].into(),
                        glyph: [Glyph::Diamond, Glyph::Square, Glyph::Triangle][k % 3],
                        lines: vec![d.points.clone()],
                        join: true,
                        sets_range: true,
                    })
                    .collect();
                Panel {
                    id,
                    title: format!("Automatic minus manual DI: {}", names.join(", ")),
                    axis: "auto − manual".into(),
                    unit: unit.to_string(),
                    zero_line: true,
                    series,
                }
            })
            .collect()
    }

    /// The instrument-health panel, when there is a health series.
    fn health_panel(&self) -> Option<Panel> {
        if self.health.is_empty() {
            return None;
        }
        let series = self
            .health
            .iter()
            .enumerate()
            .map(|(k, h)| Series {
                id: format!("health-{}", sanitize_id(&h.id)),
                class: "health".into(),
                label: h.label.clone(),
                color: palette::SERIES[k % palette::SERIES.len()].into(),
                glyph: [Glyph::Circle, Glyph::Square, Glyph::Triangle][k % 3],
                lines: vec![h.points.clone()],
                join: true,
                sets_range: true,
            })
            .collect();
        Some(Panel {
            id: "health".into(),
            title: "Instrument health: sensor offset and collimation".into(),
            axis: self
                .health
                .iter()
                .map(|h| h.label.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            unit: "nT".into(),
            zero_line: true,
            series,
        })
    }

    /// The plot as an SVG document with the default layout.
    pub fn to_svg(&self) -> Result<String, PlotError> {
        render_figure(&self.figure(), &Layout::default())
    }
}
