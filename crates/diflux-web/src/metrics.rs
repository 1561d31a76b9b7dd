//! The metrics in Prometheus' text exposition format (version 0.0.4): base units in the
//! names (`_seconds`, `_timestamp_seconds`, `_nanotesla`, `_degrees`, `_ratio`), `_total`
//! for counters, and the station's IAGA code as the `station` label of every sample. A
//! quantity with nothing to report (no observation yet, no good set) is left out rather than
//! given a made-up value.

use std::fmt::Write as _;

use diflux_model::time::unix_seconds;
use diflux_reports::adoption::components;
use diflux_reports::{SetRow, adoption::component_value};
use diflux_store::{Severity, Status as ObservationStatus};

use crate::status::Status;

/// The media type of the text exposition format.
pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// The kinds of metric this exposition uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Gauge,
    Counter,
}

/// One metric family: its name, kind, help and samples, each with its labels beyond
/// `station`.
struct Family {
    name: &'static str,
    kind: Kind,
    help: &'static str,
    samples: Vec<(Vec<(&'static str, String)>, f64)>,
}

impl Family {
    fn gauge(name: &'static str, help: &'static str) -> Self {
        Family {
            name,
            kind: Kind::Gauge,
            help,
            samples: Vec::new(),
        }
    }

    fn counter(name: &'static str, help: &'static str) -> Self {
        Family {
            kind: Kind::Counter,
            ..Family::gauge(name, help)
        }
    }

    fn with(mut self, labels: Vec<(&'static str, String)>, value: f64) -> Self {
        self.samples.push((labels, value));
        self
    }

    fn with_value(self, value: Option<f64>) -> Self {
        match value {
            Some(v) => self.with(Vec::new(), v),
            None => self,
        }
    }
}

/// Renders every metric of `status` in the text exposition format.
pub fn render(status: &Status) -> String {
    let mut families = vec![
        Family::gauge("diflux_info", "The daemon's version, as a label; always 1.")
            .with(vec![("version", status.station.version.clone())], 1.0),
    ];
    daemon_families(status, &mut families);
    observation_families(status, &mut families);
    baseline_families(status, &mut families);
    device_families(status, &mut families);
    families.push(
        Family::gauge(
            "diflux_sync_backlog_observations",
            "Observations the central store does not hold yet, as the last sync found.",
        )
        .with_value(status.sync_backlog.map(|n| n as f64)),
    );
    let mut out = String::new();
    for family in &families {
        write_family(&mut out, &status.station.code, family);
    }
    out
}

fn daemon_families(status: &Status, families: &mut Vec<Family>) {
    let Some(daemon) = &status.daemon else {
        return;
    };
    let mut state = Family::gauge(
        "diflux_daemon_state",
        "The daemon's state: 1 for the current one (idle, observing or stopped).",
    );
    for name in ["idle", "observing", "stopped"] {
        let value = if daemon.state == name { 1.0 } else { 0.0 };
        state = state.with(vec![("state", name.to_string())], value);
    }
    families.push(state);
    families.push(
        Family::gauge(
            "diflux_daemon_heartbeat_timestamp_seconds",
            "When the daemon last gave a sign of life (Unix time).",
        )
        .with_value(Some(unix_seconds(daemon.heartbeat_at))),
    );
    families.push(
        Family::gauge(
            "diflux_next_observation_timestamp_seconds",
            "When the next observation is due (Unix time; absent while one runs).",
        )
        .with_value(daemon.next_run_at.map(unix_seconds)),
    );
}

fn observation_families(status: &Status, families: &mut Vec<Family>) {
    let mut ended = Family::counter(
        "diflux_observations_total",
        "Observations stored at the station, by how they ended (complete, aborted, failed).",
    );
    for (s, n) in status.stored.ended {
        ended = ended.with(vec![("status", s.as_str().to_string())], n as f64);
    }
    families.push(ended);
    let Some(last) = &status.last else {
        return;
    };
    let mut outcome = Family::gauge(
        "diflux_last_observation_status",
        "The outcome of the last observation: 1 for its status (running, complete, aborted, \
         failed).",
    );
    for s in [
        ObservationStatus::Running,
        ObservationStatus::Complete,
        ObservationStatus::Aborted,
        ObservationStatus::Failed,
    ] {
        let value = if last.status == s { 1.0 } else { 0.0 };
        outcome = outcome.with(vec![("status", s.as_str().to_string())], value);
    }
    families.push(outcome);
    families.push(
        Family::gauge(
            "diflux_last_observation_start_timestamp_seconds",
            "When the last observation started (Unix time).",
        )
        .with_value(Some(unix_seconds(last.started_at))),
    );
    families.push(
        Family::gauge(
            "diflux_last_observation_end_timestamp_seconds",
            "When the last observation ended (Unix time; absent while it runs).",
        )
        .with_value(last.ended_at.map(unix_seconds)),
    );
    families.push(
        Family::gauge(
            "diflux_last_observation_duration_seconds",
            "How long the last complete observation took on the instrument's clock.",
        )
        .with_value(last.instrument_time_s),
    );
    let sets = status.last_observation_sets();
    let mut flags = Family::gauge(
        "diflux_last_observation_flags",
        "Quality flags raised on the sets of the last observation, by severity.",
    );
    if last.status == ObservationStatus::Complete {
        for severity in [Severity::Warning, Severity::Bad] {
            let n = sets
                .iter()
                .flat_map(|s| &s.result.flags)
                .filter(|f| f.severity == severity)
                .count();
            flags = flags.with(vec![("severity", severity.as_str().to_string())], n as f64);
        }
    }
    families.push(flags);
}

/// The unit of a baseline component's metrics: declination in degrees, the rest in nT.
fn is_angle(component: &str) -> bool {
    component == "D0"
}

/// A component's value in its metric's unit (the reports keep D0 in minutes of arc).
fn metric_value(row: &SetRow, k: usize, component: &str) -> Option<f64> {
    let v = component_value(row, k)?;
    Some(if is_angle(component) { v / 60.0 } else { v })
}

fn baseline_families(status: &Status, families: &mut Vec<Family>) {
    let (Some(last), previous) = status.last_good_sets() else {
        return;
    };
    families.push(
        Family::gauge(
            "diflux_baseline_timestamp_seconds",
            "The reference time of the newest set without a bad flag, whose values the \
             baseline metrics give (Unix time).",
        )
        .with_value(Some(last.time())),
    );
    let mut nt = Family::gauge(
        "diflux_baseline_nanotesla",
        "The baselines of the newest good set, by component (N0, Z0, F0 or X0, Y0, Z0, F0).",
    );
    let mut deg = Family::gauge(
        "diflux_baseline_degrees",
        "The declination baseline D0 of the newest good set.",
    );
    let mut nt_change = Family::gauge(
        "diflux_baseline_change_nanotesla",
        "The newest good set's baselines minus those of the good set before it.",
    );
    let mut deg_change = Family::gauge(
        "diflux_baseline_change_degrees",
        "The newest good set's D0 minus that of the good set before it.",
    );
    for (k, c) in components(last.orientation()).iter().enumerate() {
        let Some(value) = metric_value(last, k, c.id) else {
            continue;
        };
        let labels = || vec![("component", c.id.to_string())];
        let change = previous
            .and_then(|p| metric_value(p, k, c.id))
            .map(|before| value - before);
        if is_angle(c.id) {
            deg = deg.with(labels(), value);
            if let Some(change) = change {
                deg_change = deg_change.with(labels(), change);
            }
        } else {
            nt = nt.with(labels(), value);
            if let Some(change) = change {
                nt_change = nt_change.with(labels(), change);
            }
        }
    }
    families.extend([nt, deg, nt_change, deg_change]);
    let r = &last.result;
    let terms = [
        (
            "diflux_fluxgate_offset_nanotesla",
            "The fluxgate offset S0 of the newest good set.",
            r.s0_nt,
        ),
        (
            "diflux_collimation_delta_h_nanotesla",
            "The collimation term delta times H of the newest good set.",
            r.delta_h_nt,
        ),
        (
            "diflux_collimation_epsilon_z_nanotesla",
            "The collimation term epsilon times Z of the newest good set.",
            r.epsilon_z_nt,
        ),
        (
            "diflux_residual_rms_nanotesla",
            "The RMS of the exact fit's fluxgate residuals of the newest good set.",
            r.residual_rms_nt,
        ),
        (
            "diflux_fluxgate_scale_ratio",
            "The fluxgate scale value the newest good set was reduced with (1 is nominal).",
            r.fluxgate_scale,
        ),
    ];
    for (name, help, value) in terms {
        families.push(Family::gauge(name, help).with_value(value));
    }
}

fn device_families(status: &Status, families: &mut Vec<Family>) {
    let mut errors = Family::counter(
        "diflux_device_errors_total",
        "Failed requests of each device since the daemon started.",
    );
    let mut reconnects = Family::counter(
        "diflux_device_reconnects_total",
        "Reopenings of each device's link after a loss since the daemon started (devices on \
         one bus share their link's count).",
    );
    for d in &status.devices {
        let labels = || vec![("device", d.name.clone()), ("link", d.link.clone())];
        let counts = status.health.device(&d.name);
        errors = errors.with(labels(), counts.errors as f64);
        reconnects = reconnects.with(labels(), status.health.reconnects_of(&d.link) as f64);
    }
    families.push(errors);
    families.push(reconnects);
}

fn write_family(out: &mut String, station: &str, family: &Family) {
    if family.samples.is_empty() {
        return;
    }
    let kind = match family.kind {
        Kind::Gauge => "gauge",
        Kind::Counter => "counter",
    };
    let _ = writeln!(out, "# HELP {} {}", family.name, escape_help(family.help));
    let _ = writeln!(out, "# TYPE {} {kind}", family.name);
    for (labels, value) in &family.samples {
        let _ = write!(
            out,
            "{}{{station=\"{}\"",
            family.name,
            escape_label(station)
        );
        for (name, v) in labels {
            let _ = write!(out, ",{name}=\"{}\"", escape_label(v));
        }
        let _ = writeln!(out, "}} {}", number(*value));
    }
}

/// A sample value as the format writes it: `+Inf`, `-Inf` and `NaN` spelled out.
fn number(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "+Inf" } else { "-Inf" }.into()
    } else {
        v.to_string()
    }
}

fn escape_help(text: &str) -> String {
    text.replace('\\', "\\\\").replace('\n', "\\n")
}

fn escape_label(text: &str) -> String {
    text.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_and_help_are_escaped_and_empty_families_left_out() {
        let mut out = String::new();
        let family = Family::gauge("x_total", "a \\ b\nc").with(
            vec![("device", "tcp://\"a\"\\b\nc".to_string())],
            f64::INFINITY,
        );
        write_family(&mut out, "SIM", &family);
        assert_eq!(
            out,
            "# HELP x_total a \\\\ b\\nc\n# TYPE x_total gauge\n\
             x_total{station=\"SIM\",device=\"tcp://\\\"a\\\"\\\\b\\nc\"} +Inf\n"
        );
        let mut none = String::new();
        write_family(&mut none, "SIM", &Family::gauge("y", "y").with_value(None));
        assert_eq!(none, "");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(-0.5), "-0.5");
        assert_eq!(number(1e-9), "0.000000001");
    }
}
