//! Layout and drawing of a [`Figure`] as SVG.

use std::collections::HashSet;
use std::fmt::Write;

use super::axis::{self, TimeTick, ValueTicks};
use super::svg::{Doc, esc, n};
use super::{Figure, Glyph, Panel, PlotError, Series};

/// Page geometry in SVG user units (pixels).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Total width.
    pub width: f64,
    /// Height of each panel's plotting frame.
    pub panel_height: f64,
    /// Space left of the frames (tick labels, axis label).
    pub left: f64,
    /// Space right of the frames.
    pub right: f64,
    /// Space above the first panel (title, subtitle).
    pub top: f64,
    /// Space between panels (heading and legend of the next panel).
    pub gap: f64,
    /// Space below the last panel (date labels).
    pub bottom: f64,
    /// Base font size.
    pub font_size: f64,
}

impl Default for Layout {
    fn default() -> Self {
        Self {
            width: 1100.0,
            panel_height: 165.0,
            left: 96.0,
            right: 24.0,
            top: 74.0,
            gap: 44.0,
            bottom: 62.0,
            font_size: 12.0,
        }
    }
}

/// Frame of one panel and its value axis.
struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    from: f64,
    to: f64,
    ticks: ValueTicks,
}

impl Frame {
    fn x(&self, t: f64) -> f64 {
        self.x0 + (t - self.from) / (self.to - self.from) * (self.x1 - self.x0)
    }
    fn y(&self, v: f64) -> f64 {
        self.y1 - (v - self.ticks.lo) / (self.ticks.hi - self.ticks.lo) * (self.y1 - self.y0)
    }
}

/// Renders a figure as a standalone SVG document.
pub fn render_figure(fig: &Figure, layout: &Layout) -> Result<String, PlotError> {
    if !(fig.from.is_finite() && fig.to.is_finite() && fig.to > fig.from) {
        return Err(PlotError::BadRange {
            from: fig.from,
            to: fig.to,
        });
    }
    if fig.panels.is_empty() {
        return Err(PlotError::Empty);
    }
    let mut ids = HashSet::new();
    for p in &fig.panels {
        if !ids.insert(format!("panel-{}", p.id)) {
            return Err(PlotError::DuplicateId(format!("panel-{}", p.id)));
        }
        for s in &p.series {
            if !ids.insert(s.id.clone()) {
                return Err(PlotError::DuplicateId(s.id.clone()));
            }
        }
    }
    let l = layout;
    let fs = l.font_size;
    let count = fig.panels.len() as f64;
    // A subtitle takes one more line above the first panel.
    let top = if fig.subtitle.is_empty() {
        l.top
    } else {
        l.top + fs * 1.4
    };
    let height = top + count * l.panel_height + (count - 1.0) * l.gap + l.bottom;
    let mut doc = Doc::new();
    doc.line(format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, Verdana, Arial, sans-serif" font-size="{fs}">"#,
        w = n(l.width),
        h = n(height),
    ));
    doc.line(format!("<title>{}</title>", esc(&fig.title)));
    doc.line(
        "<style>.grid{stroke:#e3e3e3;stroke-width:1}.frame{fill:none;stroke:#555;stroke-width:1}\
.zero{stroke:#999;stroke-width:1}.event{stroke:#7a4fa0;stroke-width:1.2;stroke-dasharray:6 4}\
.tick{stroke:#555;stroke-width:1}.ticklabel{fill:#333}.axis-label{fill:#222}\
.panel-title{font-weight:bold;fill:#111}.legend text{fill:#222}.halo{paint-order:stroke;stroke:#fff;stroke-width:3px;stroke-linejoin:round}</style>",
    );
    doc.line(format!(
        r##"<rect width="{}" height="{}" fill="#ffffff"/>"##,
        n(l.width),
        n(height)
    ));
    doc.text(
        l.left,
        28.0,
        &format!(
            r#"id="title" class="title" font-size="{}" font-weight="bold""#,
            n(fs * 1.5)
        ),
        &fig.title,
    );
    if !fig.subtitle.is_empty() {
        doc.text(
            l.left,
            50.0,
            r##"class="subtitle" fill="#444""##,
            &fig.subtitle,
        );
    }
    let x0 = l.left;
    let x1 = l.width - l.right;
    let time_ticks = axis::time_ticks(fig.from, fig.to, ((x1 - x0) / 75.0) as usize);
    let last = fig.panels.len() - 1;
    for (k, panel) in fig.panels.iter().enumerate() {
        let y0 = top + k as f64 * (l.panel_height + l.gap);
        let y1 = y0 + l.panel_height;
        let ticks = value_range(panel, fig.from, fig.to, (l.panel_height / 32.0) as usize);
        let frame = Frame {
            x0,
            x1,
            y0,
            y1,
            from: fig.from,
            to: fig.to,
            ticks,
        };
        draw_panel(
            &mut doc,
            fig,
            panel,
            &frame,
            &time_ticks,
            k == 0,
            k == last,
            fs,
        );
    }
    if !time_ticks.is_empty() {
        let y = height - 12.0;
        doc.text(
            (x0 + x1) / 2.0,
            y,
            r#"class="axis-label" id="x-axis-label" text-anchor="middle""#,
            "Date (UTC)",
        );
    }
    doc.line("</svg>");
    Ok(doc.out)
}

/// Vertical range of a panel: the range-setting series decide; others widen it when within
/// that range's width beyond it, else they are drawn as off-scale arrows.
fn value_range(panel: &Panel, from: f64, to: f64, target: usize) -> ValueTicks {
    let in_time = |s: &Series| -> Vec<f64> {
        s.lines
            .iter()
            .flatten()
            .filter(|(t, v)| *t >= from && *t <= to && v.is_finite())
            .map(|&(_, v)| v)
            .collect()
    };
    let core: Vec<f64> = panel
        .series
        .iter()
        .filter(|s| s.sets_range)
        .flat_map(in_time)
        .chain(panel.zero_line.then_some(0.0))
        .collect();
    let others: Vec<f64> = panel
        .series
        .iter()
        .filter(|s| !s.sets_range)
        .flat_map(in_time)
        .collect();
    let (mut lo, mut hi) =
        min_max(if core.is_empty() { &others } else { &core }).unwrap_or((-1.0, 1.0));
    if !core.is_empty() {
        let span = (hi - lo).max(1e-9);
        let (wlo, whi) = (lo - span, hi + span);
        for &v in &others {
            if v >= wlo && v <= whi {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    let pad = 0.06 * (hi - lo);
    axis::value_ticks(lo - pad, hi + pad, target)
}

fn min_max(v: &[f64]) -> Option<(f64, f64)> {
    v.iter().fold(None, |acc, &x| match acc {
        None => Some((x, x)),
        Some((a, b)) => Some((a.min(x), b.max(x))),
    })
}

#[allow(clippy::too_many_arguments)]
fn draw_panel(
    doc: &mut Doc,
    fig: &Figure,
    panel: &Panel,
    f: &Frame,
    time_ticks: &[TimeTick],
    first: bool,
    last: bool,
    fs: f64,
) {
    doc.line(format!(
        r#"<g id="panel-{}" class="panel" data-unit="{}">"#,
        esc(&panel.id),
        esc(&panel.unit)
    ));
    let clip = format!("clip-{}", panel.id);
    doc.line(format!(
        r#"<clipPath id="{}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
        esc(&clip),
        n(f.x0),
        n(f.y0),
        n(f.x1 - f.x0),
        n(f.y1 - f.y0)
    ));
    doc.text(
        f.x0,
        f.y0 - 10.0,
        &format!(r#"class="panel-title" font-size="{}""#, n(fs * 1.1)),
        &panel.title,
    );

    draw_grid(doc, panel, f, time_ticks);
    draw_value_axis(doc, panel, f, fs);
    draw_time_axis(doc, panel, f, time_ticks, last, fs);
    draw_events(doc, fig, f, first, fs);

    for s in &panel.series {
        draw_series(doc, s, f, &clip);
    }
    doc.line(format!(
        r#"<rect class="frame" x="{}" y="{}" width="{}" height="{}"/>"#,
        n(f.x0),
        n(f.y0),
        n(f.x1 - f.x0),
        n(f.y1 - f.y0)
    ));
    draw_legend(doc, panel, f, fs);
    doc.line("</g>");
}

/// Draws the grid lines at the value and time ticks, and the zero line when the panel
/// wants one and its range crosses zero.
fn draw_grid(doc: &mut Doc, panel: &Panel, f: &Frame, time_ticks: &[TimeTick]) {
    doc.line(r#"<g class="grid-lines">"#);
    for (v, _) in &f.ticks.ticks {
        let y = f.y(*v);
        doc.line(format!(
            r#"<line class="grid" x1="{}" y1="{y}" x2="{}" y2="{y}"/>"#,
            n(f.x0),
            n(f.x1),
            y = n(y)
        ));
    }
    for tt in time_ticks {
        let x = f.x(tt.t);
        doc.line(format!(
            r#"<line class="grid" x1="{x}" y1="{}" x2="{x}" y2="{}"/>"#,
            n(f.y0),
            n(f.y1),
            x = n(x)
        ));
    }
    doc.line("</g>");
    if panel.zero_line && f.ticks.lo < 0.0 && f.ticks.hi > 0.0 {
        let y = n(f.y(0.0));
        doc.line(format!(
            r#"<line class="zero" x1="{}" y1="{y}" x2="{}" y2="{y}"/>"#,
            n(f.x0),
            n(f.x1)
        ));
    }
}

/// Draws the value axis: its ticks, their labels and the axis label with the unit.
fn draw_value_axis(doc: &mut Doc, panel: &Panel, f: &Frame, fs: f64) {
    doc.line(format!(
        r#"<g class="y-axis" id="y-axis-{}">"#,
        esc(&panel.id)
    ));
    for (v, label) in &f.ticks.ticks {
        let y = f.y(*v);
        doc.line(format!(
            r#"<line class="tick" x1="{}" y1="{y}" x2="{}" y2="{y}"/>"#,
            n(f.x0 - 5.0),
            n(f.x0),
            y = n(y)
        ));
        doc.text(
            f.x0 - 8.0,
            y + fs * 0.35,
            r#"class="ticklabel" text-anchor="end""#,
            label,
        );
    }
    let axis_label = if panel.unit.is_empty() {
        panel.axis.clone()
    } else {
        format!("{} ({})", panel.axis, panel.unit)
    };
    let cy = (f.y0 + f.y1) / 2.0;
    doc.line(format!(
        r#"<text class="axis-label" x="{x}" y="{y}" text-anchor="middle" transform="rotate(-90 {x} {y})">{}</text>"#,
        esc(&axis_label),
        x = n(f.x0 - 76.0),
        y = n(cy)
    ));
    doc.line("</g>");
}

/// Draws the time axis: tick marks on every panel, the date and year labels under the last.
fn draw_time_axis(
    doc: &mut Doc,
    panel: &Panel,
    f: &Frame,
    time_ticks: &[TimeTick],
    last: bool,
    fs: f64,
) {
    doc.line(format!(
        r#"<g class="x-axis" id="x-axis-{}">"#,
        esc(&panel.id)
    ));
    for tt in time_ticks {
        let x = n(f.x(tt.t));
        doc.line(format!(
            r#"<line class="tick" x1="{x}" y1="{}" x2="{x}" y2="{}"/>"#,
            n(f.y1),
            n(f.y1 + 4.0)
        ));
        if last {
            doc.text(
                f.x(tt.t),
                f.y1 + 4.0 + fs * 1.2,
                r#"class="ticklabel date" text-anchor="middle""#,
                &tt.label,
            );
            if let Some(year) = &tt.year {
                doc.text(
                    f.x(tt.t),
                    f.y1 + 4.0 + fs * 2.4,
                    r#"class="ticklabel year" text-anchor="middle" font-weight="bold""#,
                    year,
                );
            }
        }
    }
    doc.line("</g>");
}

/// Draws the figure's events inside the frame, labelled on the first panel only.
fn draw_events(doc: &mut Doc, fig: &Figure, f: &Frame, first: bool, fs: f64) {
    doc.line(r#"<g class="events">"#);
    for e in &fig.events {
        if e.time < f.from || e.time > f.to {
            continue;
        }
        let x = f.x(e.time);
        doc.line(format!(
            r#"<line class="event" x1="{x}" y1="{}" x2="{x}" y2="{}"/>"#,
            n(f.y0),
            n(f.y1),
            x = n(x)
        ));
        if first {
            // Label inside the frame, on the side with more room.
            let (tx, anchor) = if x > (f.x0 + f.x1) / 2.0 {
                (x - 4.0, "end")
            } else {
                (x + 4.0, "start")
            };
            doc.text(
                tx,
                f.y0 + fs * 1.2,
                &format!(r##"class="event-label halo" fill="#7a4fa0" text-anchor="{anchor}""##),
                &e.label,
            );
        }
    }
    doc.line("</g>");
}

fn draw_series(doc: &mut Doc, s: &Series, f: &Frame, clip: &str) {
    let visible: Vec<Vec<(f64, f64)>> = s
        .lines
        .iter()
        .map(|line| {
            line.iter()
                .copied()
                .filter(|(t, v)| *t >= f.from && *t <= f.to && v.is_finite())
                .collect()
        })
        .collect();
    let count: usize = visible.iter().map(Vec::len).sum();
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<g id="{}" class="series {}" data-count="{count}">"#,
        esc(&s.id),
        esc(&s.class)
    );
    let c = esc(&s.color);
    if s.glyph == Glyph::Line || s.join {
        let (width, opacity) = if s.glyph == Glyph::Line {
            (1.8, 1.0)
        } else {
            (0.8, 0.45)
        };
        for line in &visible {
            let mut sorted = line.clone();
            sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
            if sorted.len() < 2 && s.glyph != Glyph::Line {
                continue;
            }
            let pts: Vec<String> = sorted
                .iter()
                .map(|&(t, v)| format!("{},{}", n(f.x(t)), n(f.y(v))))
                .collect();
            let _ = writeln!(
                out,
                r#"<polyline class="line" clip-path="url(#{})" fill="none" stroke="{c}" stroke-width="{width}" stroke-opacity="{opacity}" stroke-linejoin="round" points="{}"/>"#,
                esc(clip),
                pts.join(" ")
            );
        }
    }
    if s.glyph != Glyph::Line {
        for &(t, v) in visible.iter().flatten() {
            let x = f.x(t);
            let y = f.y(v);
            if y < f.y0 - 0.5 || y > f.y1 + 0.5 {
                // Off scale: an arrowhead at the edge, pointing the way to the value.
                let (ye, dir) = if y < f.y0 {
                    (f.y0 + 1.0, -1.0)
                } else {
                    (f.y1 - 1.0, 1.0)
                };
                let _ = writeln!(
                    out,
                    r#"<path class="pt offscale" d="M{} {}L{} {}L{} {}Z" fill="{c}"><title>{}</title></path>"#,
                    n(x - 4.5),
                    n(ye - dir * 7.0),
                    n(x + 4.5),
                    n(ye - dir * 7.0),
                    n(x),
                    n(ye),
                    esc(&format!("{}: {v} (off scale)", s.label))
                );
                continue;
            }
            out.push_str(&marker(s.glyph, x, y, &c));
            out.push('\n');
        }
    }
    out.push_str("</g>");
    doc.line(out);
}

/// One marker element of class `pt`.
fn marker(glyph: Glyph, x: f64, y: f64, c: &str) -> String {
    match glyph {
        Glyph::Circle => format!(
            r#"<circle class="pt" cx="{}" cy="{}" r="2.6" fill="{c}"/>"#,
            n(x),
            n(y)
        ),
        Glyph::Ring => format!(
            r##"<circle class="pt" cx="{}" cy="{}" r="4" fill="#fff" stroke="{c}" stroke-width="1.6"/>"##,
            n(x),
            n(y)
        ),
        Glyph::Cross => {
            let d = 3.6;
            format!(
                r#"<path class="pt" d="M{} {}L{} {}M{} {}L{} {}" stroke="{c}" stroke-width="2"/>"#,
                n(x - d),
                n(y - d),
                n(x + d),
                n(y + d),
                n(x - d),
                n(y + d),
                n(x + d),
                n(y - d)
            )
        }
        Glyph::Diamond => {
            let d = 5.0;
            format!(
                r##"<path class="pt" d="M{} {}L{} {}L{} {}L{} {}Z" fill="{c}" stroke="#1a1a1a" stroke-width="0.8"/>"##,
                n(x),
                n(y - d),
                n(x + d),
                n(y),
                n(x),
                n(y + d),
                n(x - d),
                n(y)
            )
        }
        Glyph::Square => {
            let d = 2.8;
            format!(
                r#"<rect class="pt" x="{}" y="{}" width="{}" height="{}" fill="{c}"/>"#,
                n(x - d),
                n(y - d),
                n(2.0 * d),
                n(2.0 * d)
            )
        }
        Glyph::Triangle => {
            let d = 3.6;
            format!(
                r#"<path class="pt" d="M{} {}L{} {}L{} {}Z" fill="{c}"/>"#,
                n(x),
                n(y - d),
                n(x + d),
                n(y + d * 0.8),
                n(x - d),
                n(y + d * 0.8)
            )
        }
        Glyph::Line => String::new(),
    }
}

/// Legend of the panel's non-empty series, right-aligned above the frame.
fn draw_legend(doc: &mut Doc, panel: &Panel, f: &Frame, fs: f64) {
    let items: Vec<&Series> = panel
        .series
        .iter()
        .filter(|s| s.lines.iter().any(|l| !l.is_empty()))
        .collect();
    // Text width estimate: DejaVu Sans averages about 0.6 em per character.
    let width_of = |s: &Series| 26.0 + 0.6 * fs * s.label.chars().count() as f64 + 16.0;
    let total: f64 = items.iter().map(|s| width_of(s)).sum();
    let mut x = f.x1 - total;
    let y = f.y0 - 10.0;
    doc.line(format!(
        r#"<g class="legend" id="legend-{}">"#,
        esc(&panel.id)
    ));
    for s in items {
        let c = esc(&s.color);
        let mut item = format!(r#"<g class="legend-item" data-series="{}">"#, esc(&s.id));
        if s.glyph == Glyph::Line || s.join {
            let (w, o) = if s.glyph == Glyph::Line {
                (1.8, 1.0)
            } else {
                (0.8, 0.6)
            };
            let _ = write!(
                item,
                r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{c}" stroke-width="{w}" stroke-opacity="{o}"/>"#,
                n(x),
                n(y - fs * 0.35),
                n(x + 20.0),
                n(y - fs * 0.35)
            );
        }
        if s.glyph != Glyph::Line {
            // Legend glyphs are not data points: strip the class that tests count.
            item.push_str(&marker(s.glyph, x + 10.0, y - fs * 0.35, &c).replacen(
                "class=\"pt\"",
                "class=\"glyph\"",
                1,
            ));
        }
        let _ = write!(
            item,
            r#"<text x="{}" y="{}">{}</text></g>"#,
            n(x + 26.0),
            n(y),
            esc(&s.label)
        );
        doc.line(item);
        x += width_of(s);
    }
    doc.line("</g>");
}
