//! The report of one night: every observation started on a UTC date in full (every reading,
//! the reduction of each set by each method, the quality flags) and, when manual DI
//! measurements were made that night, the automatic-minus-manual differences.

use std::fmt::Write as _;

use diflux_store::{Baselines, Reading, SetResult, StoredSet, format_ts};
use jiff::Timestamp;
use jiff::civil::Date;

use crate::data::midnight;
use crate::{LoadedObservation, ObservationSource, ReportError};
use diflux_model::time::unix_seconds;

const RAD_ARCSEC: f64 = 180.0 / std::f64::consts::PI * 3600.0;

/// Loads every observation started on `night` (UTC).
pub async fn load_night(
    source: &impl ObservationSource,
    night: Date,
) -> Result<Vec<LoadedObservation>, ReportError> {
    let from = midnight(night);
    let to = midnight(night.tomorrow().unwrap_or(night));
    source.observations_between(from, to).await
}

/// The report text of the night's observations (see [`render`]), or an error naming the
/// source when there is none.
pub async fn night(source: &impl ObservationSource, night: Date) -> Result<String, ReportError> {
    let obs = load_night(source, night).await?;
    if obs.is_empty() {
        return Err(ReportError::NoObservation {
            night: night.to_string(),
            db: source.describe(),
        });
    }
    Ok(render(night, &obs))
}

fn time_of_day(t: Timestamp) -> String {
    t.strftime("%H:%M:%S%.3f").to_string()
}

fn opt(v: Option<f64>, width: usize, decimals: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:>width$.decimals$}"),
        _ => format!("{:>width$}", "-"),
    }
}

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

/// The readings table of one set.
fn readings_table(out: &mut String, readings: &[Reading]) {
    let _ = writeln!(
        out,
        "  {:<9} {:<12} {:>11} {:>11} {:>9} {:>6} {:>4} {:>7} {:>7} {:>7} {:>7} {:>10} {:>10} {:>10} {:>10}",
        "position",
        "time",
        "phi [deg]",
        "beta [deg]",
        "S [nT]",
        "std",
        "n",
        "dipA\"",
        "dipX\"",
        "tiltA\"",
        "tiltB\"",
        "var H/X",
        "var E/Y",
        "var Z",
        "F scalar",
    );
    for r in readings {
        let f = r.fluxgate;
        let _ = writeln!(
            out,
            "  {:<8} {:<12} {:>11.5} {:>11.5} {} {} {} {} {} {} {} {} {} {} {} {}",
            r.position,
            time_of_day(r.started_at),
            deg(r.phi_rad),
            deg(r.beta_rad),
            opt(f.map(|f| f.mean_nt), 9, 2),
            opt(f.map(|f| f.std_nt), 6, 3),
            f.map_or(format!("{:>4}", "-"), |f| format!("{:>4}", f.n)),
            opt(r.dip_along_rad.map(|v| v * RAD_ARCSEC), 7, 1),
            opt(r.dip_across_rad.map(|v| v * RAD_ARCSEC), 7, 1),
            opt(r.tilt_rad.map(|t| t.0 * RAD_ARCSEC), 7, 1),
            opt(r.tilt_rad.map(|t| t.1 * RAD_ARCSEC), 7, 1),
            opt(r.variometer.map(|v| v.h_x_nt), 10, 2),
            opt(r.variometer.map(|v| v.e_y_nt), 10, 2),
            opt(r.variometer.map(|v| v.z_nt), 10, 2),
            opt(r.scalar_f_nt, 10, 2),
            if r.repointed { "re-pointed" } else { "" },
        );
        trim_line_end(out);
    }
}

fn trim_line_end(out: &mut String) {
    let trimmed = out.trim_end_matches([' ', '\n']).len();
    out.truncate(trimmed);
    out.push('\n');
}

/// Rows of the results table: label and the value of a result.
type ResultRow = (&'static str, fn(&SetResult) -> String);

fn result_rows() -> Vec<ResultRow> {
    fn f(v: Option<f64>, d: usize) -> String {
        opt(v, 0, d).trim().to_string()
    }
    vec![
        ("reference time", |r| format_ts(r.reference_time)),
        ("D [deg]", |r| format!("{:.5}", deg(r.d_rad))),
        ("I [deg]", |r| format!("{:.5}", deg(r.i_rad))),
        ("F [nT]", |r| format!("{:.2}", r.f_nt)),
        ("H [nT]", |r| format!("{:.2}", r.h_nt)),
        ("Z [nT]", |r| format!("{:.2}", r.z_nt)),
        ("N0 or X0 [nT]", |r| match r.baselines {
            Baselines::Hez { h_nt, .. } => format!("N0 {h_nt:.2}"),
            Baselines::Xyz { x_nt, .. } => format!("X0 {x_nt:.2}"),
        }),
        ("D0 ['] or Y0 [nT]", |r| match r.baselines {
            Baselines::Hez { d_rad, .. } => format!("D0 {:.3}", deg(d_rad) * 60.0),
            Baselines::Xyz { y_nt, .. } => format!("Y0 {y_nt:.2}"),
        }),
        ("Z0 [nT]", |r| match r.baselines {
            Baselines::Hez { z_nt, .. } | Baselines::Xyz { z_nt, .. } => format!("{z_nt:.2}"),
        }),
        ("F0 scalar [nT]", |r| f(r.baseline_f_nt, 2)),
        ("S0 [nT]", |r| f(r.s0_nt, 2)),
        ("S0 D/I half [nT]", |r| {
            format!("{} / {}", f(r.s0_d_nt, 2), f(r.s0_i_nt, 2))
        }),
        ("dH = delta*H [nT]", |r| f(r.delta_h_nt, 2)),
        ("eZ = eps*Z [nT]", |r| f(r.epsilon_z_nt, 2)),
        ("eZ D/I half [nT]", |r| {
            format!("{} / {}", f(r.epsilon_z_d_nt, 2), f(r.epsilon_z_i_nt, 2))
        }),
        ("residual RMS [nT]", |r| f(r.residual_rms_nt, 3)),
        ("tilt A/B [\"]", |r| {
            format!(
                "{} / {}",
                f(r.tilt_rad.map(|t| t.0 * RAD_ARCSEC), 1),
                f(r.tilt_rad.map(|t| t.1 * RAD_ARCSEC), 1)
            )
        }),
        ("sigma D/I [\"]", |r| {
            format!(
                "{} / {}",
                f(r.sigma_d_rad.map(|v| v * RAD_ARCSEC), 2),
                f(r.sigma_i_rad.map(|v| v * RAD_ARCSEC), 2)
            )
        }),
        ("sigma S0/dH/eZ [nT]", |r| {
            format!(
                "{} / {} / {}",
                f(r.sigma_s0_nt, 2),
                f(r.sigma_delta_h_nt, 2),
                f(r.sigma_epsilon_z_nt, 2)
            )
        }),
        ("computed", |r| format_ts(r.computed_at)),
        ("quality", |r| {
            if r.flags.is_empty() {
                "no flag".into()
            } else if r.is_good() {
                "good (warnings)".into()
            } else {
                "BAD".into()
            }
        }),
    ]
}

fn results_table(out: &mut String, set: &StoredSet) {
    if set.results.is_empty() {
        let _ = writeln!(out, "  no result: the set could not be reduced");
        return;
    }
    let heads: Vec<String> = set
        .results
        .iter()
        .map(|r| format!("{} ({})", r.result.method, r.result.algorithm_version))
        .collect();
    let width = heads.iter().map(String::len).max().unwrap_or(0).max(28);
    let _ = write!(out, "  {:<20}", "result");
    for h in &heads {
        let _ = write!(out, " {h:>width$}");
    }
    out.push('\n');
    for (label, value) in result_rows() {
        let _ = write!(out, "  {label:<20}");
        for r in &set.results {
            let _ = write!(out, " {:>width$}", value(&r.result));
        }
        out.push('\n');
    }
    for r in &set.results {
        for flag in &r.result.flags {
            let _ = writeln!(
                out,
                "  flag [{} {}] {}: {}",
                r.result.method,
                flag.severity.as_str(),
                flag.code,
                flag.message
            );
        }
    }
}

/// The current exact result of a set.
fn exact(set: &StoredSet) -> Option<&SetResult> {
    set.results
        .iter()
        .rev()
        .map(|r| &r.result)
        .find(|r| r.method == crate::data::EXPORT_METHOD)
}

/// Automatic minus manual baselines: each manual set against the automatic set of the
/// night nearest in time (same orientation), one line each.
fn differences(out: &mut String, obs: &[LoadedObservation]) {
    let auto: Vec<&SetResult> = obs
        .iter()
        .filter(|o| o.instrument == diflux_store::AUTOMATIC)
        .flat_map(|o| o.record.sets.iter().filter_map(exact))
        .collect();
    let manual: Vec<(&str, &SetResult)> = obs
        .iter()
        .filter(|o| o.instrument != diflux_store::AUTOMATIC)
        .flat_map(|o| {
            o.record
                .sets
                .iter()
                .filter_map(exact)
                .map(move |r| (o.instrument.as_str(), r))
        })
        .collect();
    if manual.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "\nAutomatic minus manual baselines (nearest automatic set)"
    );
    let _ = writeln!(
        out,
        "  {:<10} {:<27} {:>8} {:>10} {:>10} {:>10} {:>10}",
        "instrument", "manual set at", "dt [min]", "dN0|dX0", "dD0'|dY0", "dZ0 [nT]", "dF0 [nT]"
    );
    for (instrument, m) in manual {
        let nearest = auto
            .iter()
            .filter(|a| {
                std::mem::discriminant(&a.baselines) == std::mem::discriminant(&m.baselines)
            })
            .min_by(|a, b| {
                let da = (unix_seconds(a.reference_time) - unix_seconds(m.reference_time)).abs();
                let db = (unix_seconds(b.reference_time) - unix_seconds(m.reference_time)).abs();
                da.total_cmp(&db)
            });
        let Some(a) = nearest else {
            let _ = writeln!(
                out,
                "  {instrument:<10} {:<27} no automatic set of this night to compare",
                format_ts(m.reference_time)
            );
            continue;
        };
        let (d0, d1, d2) = match (a.baselines, m.baselines) {
            (
                Baselines::Hez { h_nt, d_rad, z_nt },
                Baselines::Hez {
                    h_nt: h,
                    d_rad: d,
                    z_nt: z,
                },
            ) => (h_nt - h, deg(d_rad - d) * 60.0, z_nt - z),
            (
                Baselines::Xyz { x_nt, y_nt, z_nt },
                Baselines::Xyz {
                    x_nt: x,
                    y_nt: y,
                    z_nt: z,
                },
            ) => (x_nt - x, y_nt - y, z_nt - z),
            _ => continue,
        };
        let _ = writeln!(
            out,
            "  {instrument:<10} {:<27} {:>8.1} {:>10.2} {:>10.3} {:>10.2} {}",
            format_ts(m.reference_time),
            (unix_seconds(a.reference_time) - unix_seconds(m.reference_time)) / 60.0,
            d0,
            d1,
            d2,
            match (a.baseline_f_nt, m.baseline_f_nt) {
                (Some(x), Some(y)) => format!("{:>10.2}", x - y),
                _ => format!("{:>10}", "-"),
            }
        );
    }
}

/// The report of a night's observations, in a fixed-width layout.
pub fn render(night: Date, obs: &[LoadedObservation]) -> String {
    let mut out = String::new();
    let station = obs
        .first()
        .map_or("", |o| o.record.summary.station.as_str());
    let _ = writeln!(
        out,
        "DI-flux night report  {station}  {night} (UTC)  {} observation(s)",
        obs.len()
    );
    let _ = writeln!(out, "{}", "=".repeat(100));
    for o in obs {
        let s = &o.record.summary;
        let _ = writeln!(
            out,
            "\nObservation {}  instrument {}  {}  trigger {} (attempt {})",
            s.id, o.instrument, s.status, s.trigger, s.attempt
        );
        let _ = writeln!(
            out,
            "  scheduled {}  started {}  ended {}",
            s.scheduled_at.map_or("-".into(), format_ts),
            format_ts(s.started_at),
            s.ended_at.map_or("-".into(), format_ts),
        );
        let _ = writeln!(
            out,
            "  instrument time {} s  moves {}  software {}",
            opt(s.instrument_time_s, 0, 1).trim(),
            s.moves.map_or("-".into(), |m| m.to_string()),
            s.software_version
        );
        if let Some(reason) = &s.reason {
            let _ = writeln!(out, "  reason: {reason}");
        }
        if let Some(p) = &o.record.plan {
            let _ = writeln!(
                out,
                "  plan: {}  predicted D {:.4} deg  I {:.4} deg  {} set(s), {} reading(s) per position",
                p.basis,
                deg(p.predicted_d_rad),
                deg(p.predicted_i_rad),
                p.sets,
                p.readings_per_position
            );
        }
        for set in &o.record.sets {
            let _ = writeln!(
                out,
                "\n  Set {} (id {})  {} - {}  {} readings",
                set.set_index + 1,
                set.id,
                format_ts(set.started_at),
                format_ts(set.ended_at),
                set.readings.len()
            );
            readings_table(&mut out, &set.readings);
            out.push('\n');
            results_table(&mut out, set);
        }
    }
    differences(&mut out, obs);
    out
}
