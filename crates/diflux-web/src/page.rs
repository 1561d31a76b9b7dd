//! The status page: one HTML document, with no script and no form, so that nothing can be
//! done from it. It shows the daemon's state, the last observation, the last night's sets
//! with their flags, the devices' health and the baseline plot of the last months (the plot
//! `difluxd plot` draws, inlined).

use std::fmt::Write as _;
use std::time::SystemTime;

use diflux_reports::plot::{self, esc};
use diflux_reports::{AdoptFile, adopt};
use diflux_store::{Baselines, SetResult, Severity};
use jiff::Timestamp;

use crate::status::{PLOT_DAYS, ShownSet, Status};

/// How often the page asks the browser to load it again (seconds).
const REFRESH_S: u32 = 60;

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222}\
table{border-collapse:collapse;margin-bottom:1em}\
th,td{border:1px solid #bbb;padding:0.2em 0.5em;text-align:right}\
th{background:#eee}td.text{text-align:left}\
.bad{background:#f6c6c6}.warning{background:#fbeab0}.good{background:#d6f0d0}\
svg{max-width:100%;height:auto}";

/// Renders the page of `status`.
pub fn render(status: &Status) -> String {
    let mut out = String::new();
    let station = &status.station;
    let title = format!("{} ({})", station.name, station.code);
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta http-equiv=\"refresh\" content=\"{REFRESH_S}\">\
         <title>difluxd {}</title><style>{STYLE}</style></head><body>\
         <h1 id=\"station\">{}</h1>",
        esc(&station.code),
        esc(&title)
    );
    daemon_section(&mut out, status);
    last_observation_section(&mut out, status);
    night_section(&mut out, status);
    devices_section(&mut out, status);
    plot_section(&mut out, status);
    let _ = writeln!(
        out,
        "<p>difluxd {} &middot; page made {} &middot; metrics at <a href=\"/metrics\">/metrics</a>\
         </p></body></html>",
        esc(&station.version),
        time(status.taken_at)
    );
    out
}

fn daemon_section(out: &mut String, status: &Status) {
    out.push_str("<h2>Daemon</h2><table id=\"daemon\">");
    match &status.daemon {
        Some(d) => {
            row(
                out,
                "state",
                &format!("<span id=\"state\">{}</span>", esc(&d.state)),
            );
            if let Some(detail) = &d.detail {
                row(out, "detail", &esc(detail));
            }
            row(out, "running since", &time(d.started_at));
            row(out, "last sign of life", &time(d.heartbeat_at));
            let next = d.next_run_at.map_or("-".to_string(), time);
            row(
                out,
                "next observation",
                &format!("<span id=\"next\">{next}</span>"),
            );
        }
        None => row(out, "state", "<span id=\"state\">not started</span>"),
    }
    if let Some(n) = status.sync_backlog {
        row(
            out,
            "not yet in the central store",
            &format!("{n} observations"),
        );
    }
    out.push_str("</table>");
}

fn last_observation_section(out: &mut String, status: &Status) {
    out.push_str("<h2>Last observation</h2>");
    let Some(o) = &status.last else {
        out.push_str("<p id=\"last\">No observation stored yet.</p>");
        return;
    };
    out.push_str("<table id=\"last\">");
    row(out, "observation", &o.id.to_string());
    let class = match o.status {
        diflux_store::Status::Complete => "good",
        diflux_store::Status::Running => "",
        _ => "bad",
    };
    row(
        out,
        "status",
        &format!("<span class=\"{class}\">{}</span>", o.status),
    );
    if let Some(reason) = &o.reason {
        row(out, "reason", &esc(reason));
    }
    row(out, "started", &time(o.started_at));
    row(out, "ended", &o.ended_at.map_or("-".to_string(), time));
    if let Some(s) = o.instrument_time_s {
        row(out, "instrument time", &format!("{s:.0} s"));
    }
    out.push_str("</table>");
}

fn night_section(out: &mut String, status: &Status) {
    let sets = status.night_sets();
    let Some(first) = status.stored.night.first() else {
        return;
    };
    let date = diflux_reports::data::utc_date(first.record.summary.started_at);
    let _ = write!(out, "<h2>Night of {date} (UTC)</h2>");
    if sets.is_empty() {
        out.push_str("<p>No set was measured that night.</p>");
        return;
    }
    out.push_str(
        "<table id=\"sets\"><tr><th>observation</th><th>set</th><th>time</th>\
         <th>D [&deg;]</th><th>I [&deg;]</th><th>F [nT]</th><th>baselines</th>\
         <th>S0 [nT]</th><th>&delta;&middot;H [nT]</th><th>&epsilon;&middot;Z [nT]</th>\
         <th>residual RMS [nT]</th><th>scale</th><th>flags</th></tr>",
    );
    for s in &sets {
        set_row(out, s);
    }
    out.push_str("</table>");
}

fn set_row(out: &mut String, s: &ShownSet) {
    let r = &s.result;
    let class = if !r.is_good() {
        "bad"
    } else if r.flags.is_empty() {
        "good"
    } else {
        "warning"
    };
    let _ = write!(
        out,
        "<tr class=\"{class}\"><td>{}</td><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.4}</td>\
         <td>{:.2}</td><td class=\"text\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
         <td>{}</td><td class=\"text flags\">{}</td></tr>",
        s.observation_id,
        s.set_index + 1,
        r.reference_time.strftime("%H:%M:%S"),
        r.d_rad.to_degrees(),
        r.i_rad.to_degrees(),
        r.f_nt,
        baselines(r),
        opt(r.s0_nt, 2),
        opt(r.delta_h_nt, 2),
        opt(r.epsilon_z_nt, 2),
        opt(r.residual_rms_nt, 3),
        opt(r.fluxgate_scale, 4),
        flags(r)
    );
}

fn baselines(r: &SetResult) -> String {
    let f = r
        .baseline_f_nt
        .map(|f| format!(", F0 {f:.2} nT"))
        .unwrap_or_default();
    match r.baselines {
        Baselines::Hez { h_nt, d_rad, z_nt } => format!(
            "N0 {h_nt:.2} nT, D0 {:.3}&prime;, Z0 {z_nt:.2} nT{f}",
            d_rad.to_degrees() * 60.0
        ),
        Baselines::Xyz { x_nt, y_nt, z_nt } => {
            format!("X0 {x_nt:.2} nT, Y0 {y_nt:.2} nT, Z0 {z_nt:.2} nT{f}")
        }
    }
}

fn flags(r: &SetResult) -> String {
    if r.flags.is_empty() {
        return "none".into();
    }
    r.flags
        .iter()
        .map(|f| {
            let severity = match f.severity {
                Severity::Bad => "bad",
                Severity::Warning => "warning",
            };
            format!(
                "<span class=\"{severity}\">{} ({severity})</span>: {}",
                esc(&f.code),
                esc(&f.message)
            )
        })
        .collect::<Vec<_>>()
        .join("<br>")
}

fn devices_section(out: &mut String, status: &Status) {
    out.push_str(
        "<h2>Devices</h2><table id=\"devices\"><tr><th>device</th><th>link</th>\
         <th>errors</th><th>reconnects</th><th>last error</th></tr>",
    );
    for d in &status.devices {
        let counts = status.health.device(&d.name);
        let reconnects = status.health.reconnects_of(&d.link);
        let class = if counts.errors > 0 || reconnects > 0 {
            "warning"
        } else {
            "good"
        };
        let last = counts.last_error.map_or("-".to_string(), |(at, text)| {
            format!("{}: {}", system_time(at), esc(&text))
        });
        let _ = write!(
            out,
            "<tr class=\"{class}\"><td class=\"text\">{}</td><td class=\"text\">{}</td>\
             <td>{}</td><td>{reconnects}</td><td class=\"text\">{last}</td></tr>",
            esc(&d.name),
            esc(&d.link),
            counts.errors
        );
    }
    out.push_str("</table>");
}

fn plot_section(out: &mut String, status: &Status) {
    let rows = &status.stored.rows;
    let Some(window) = status.stored.window.filter(|_| !rows.is_empty()) else {
        let _ = write!(
            out,
            "<h2>Baselines</h2><p id=\"plot\">No reduced set in the {PLOT_DAYS} days up to \
             the last observation.</p>"
        );
        return;
    };
    let _ = write!(out, "<h2>Baselines, {} to {}</h2>", window.from, window.to);
    let svg = adopt(rows, &AdoptFile::default())
        .map_err(|e| e.to_string())
        .and_then(|a| plot::svg(rows, &a, &window).map_err(|e| e.to_string()));
    match svg {
        Ok(svg) => {
            // Inline, the document's own XML declaration would be out of place.
            let start = svg.find("<svg").unwrap_or(0);
            let _ = write!(out, "<div id=\"plot\">{}</div>", &svg[start..]);
        }
        Err(e) => {
            let _ = write!(out, "<p id=\"plot\">No plot: {}</p>", esc(&e));
        }
    }
}

fn row(out: &mut String, name: &str, value_html: &str) {
    let _ = write!(
        out,
        "<tr><th>{name}</th><td class=\"text\">{value_html}</td></tr>"
    );
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.decimals$}"),
        _ => "-".into(),
    }
}

fn time(t: Timestamp) -> String {
    t.strftime("%Y-%m-%d %H:%M:%S UTC").to_string()
}

fn system_time(t: SystemTime) -> String {
    Timestamp::try_from(t).map_or("-".to_string(), time)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_values_show_as_a_dash() {
        assert_eq!(opt(None, 2), "-");
        assert_eq!(opt(Some(f64::NAN), 2), "-");
        assert_eq!(opt(Some(1.234), 2), "1.23");
    }
}
