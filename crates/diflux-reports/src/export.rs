//! The exports of a date range: INTERMAGNET's IBFV2.00 baseline file, and every per-set
//! quantity as CSV or JSON.

use diflux_formats::blv::{self, Adopted, BlvFile, Components, Continuity, Observed};
use diflux_formats::iaga2002::Value;
use diflux_model::{Baseline, Orientation};
use diflux_store::{Baselines, Reading, VarOrientation};
use serde_json::{Value as Json, json};

use crate::ReportError;
use crate::adoption::{Adoption, component_value};
use crate::data::{DateRange, SetRow};
use diflux_model::time::unix_seconds;

const DAY: f64 = 86_400.0;

fn model_orientation(o: VarOrientation) -> Orientation {
    match o {
        VarOrientation::Hez => Orientation::Hez,
        VarOrientation::Xyz => Orientation::Xyz,
    }
}

/// ΔF of one reading: F of the variometer values with the adopted baselines at the reading's
/// time, minus the scalar reading (pier difference not added).
fn reading_delta_f(a: &Adoption, r: &Reading) -> Option<f64> {
    let var = r.variometer?;
    let scalar = r.scalar_f_nt?;
    let t = 0.5 * (unix_seconds(r.started_at) + unix_seconds(r.ended_at));
    let p0 = a.value_at(0, t)?;
    let p1 = a.value_at(1, t)?;
    let p2 = a.value_at(2, t)?;
    let params = match a.orientation {
        // D0 is fitted in minutes of arc.
        VarOrientation::Hez => [p0, (p1 / 60.0).to_radians(), p2],
        VarOrientation::Xyz => [p0, p1, p2],
    };
    let b = Baseline::from_params(model_orientation(a.orientation), params);
    Some(b.field_vector([var.h_x_nt, var.e_y_nt, var.z_nt]).norm() - scalar)
}

/// Daily mean ΔF over the readings of the fitted instrument's good sets of each day
/// (index = day of year − 1).
fn daily_delta_f(rows: &[SetRow], a: &Adoption, year: i16) -> Vec<Option<f64>> {
    let start = unix_seconds(crate::data::midnight(jiff::civil::date(year, 1, 1)));
    let days = usize::from(blv::days_in_year(year));
    let mut sums = vec![(0.0, 0usize); days];
    for row in rows.iter().filter(|r| a.is_fitted(r) && r.is_good()) {
        for r in &row.readings {
            let Some(df) = reading_delta_f(a, r) else {
                continue;
            };
            let day = ((unix_seconds(r.started_at) - start) / DAY).floor();
            if day >= 0.0 && (day as usize) < days {
                sums[day as usize].0 += df;
                sums[day as usize].1 += 1;
            }
        }
    }
    sums.into_iter()
        .map(|(s, n)| (n > 0).then(|| s / n as f64))
        .collect()
}

fn number(v: Option<f64>, absent: Value) -> Value {
    v.map_or(absent, Value::Number)
}

/// Which observed baselines a BLV file lists.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ObservedLines {
    /// One line per good set (two sets on a night are two lines).
    #[default]
    EverySet,
    /// One line per day: the mean of the day's good sets, per component.
    DailyMean,
    /// One line per day: the good set whose reference time is nearest this time of day
    /// (seconds after 00:00 UTC).
    Nearest(f64),
}

impl ObservedLines {
    /// Parses `every-set`, `daily-mean` or `nearest=HH:MM` (UTC).
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "every-set" => return Ok(ObservedLines::EverySet),
            "daily-mean" => return Ok(ObservedLines::DailyMean),
            _ => {}
        }
        let refuse = || format!("\"{text}\" is not every-set, daily-mean or nearest=HH:MM (UTC)");
        let time = text.strip_prefix("nearest=").ok_or_else(refuse)?;
        let (h, m) = time.split_once(':').ok_or_else(refuse)?;
        let (h, m): (u32, u32) = (
            h.parse().map_err(|_| refuse())?,
            m.parse().map_err(|_| refuse())?,
        );
        if h > 23 || m > 59 {
            return Err(refuse());
        }
        Ok(ObservedLines::Nearest(f64::from(h * 3600 + m * 60)))
    }

    /// The lines of `good` (sets in time order), one per set or one per day.
    fn select(self, good: &[&SetRow], f_observed: bool) -> Vec<Observed> {
        let line = |r: &SetRow| Observed {
            day: r.day_of_year(),
            values: [0, 1, 2, 3].map(|k| {
                if k == 3 && !f_observed {
                    Value::NotObserved
                } else {
                    number(component_value(r, k), Value::Missing)
                }
            }),
        };
        if self == ObservedLines::EverySet {
            return good.iter().map(|r| line(r)).collect();
        }
        let mut out = Vec::new();
        for day in good.chunk_by(|a, b| a.day_of_year() == b.day_of_year()) {
            match self {
                ObservedLines::Nearest(at) => {
                    let target = |r: &SetRow| {
                        let midnight = (r.time() / DAY).floor() * DAY;
                        (r.time() - midnight - at).abs()
                    };
                    let best = day.iter().min_by(|a, b| target(a).total_cmp(&target(b)));
                    out.extend(best.map(|r| line(r)));
                }
                _ => {
                    let lines: Vec<Observed> = day.iter().map(|r| line(r)).collect();
                    out.push(Observed {
                        day: lines[0].day,
                        values: [0, 1, 2, 3].map(|k| mean_value(lines.iter().map(|l| l.values[k]))),
                    });
                }
            }
        }
        out
    }
}

/// The mean of the numbers among `values`; the first code when there is none.
fn mean_value(values: impl Iterator<Item = Value> + Clone) -> Value {
    let numbers: Vec<f64> = values.clone().filter_map(Value::number).collect();
    if numbers.is_empty() {
        return values.into_iter().next().unwrap_or(Value::Missing);
    }
    Value::Number(numbers.iter().sum::<f64>() / numbers.len() as f64)
}

/// What a BLV export writes beyond the format's fixed parts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BlvOptions {
    /// Which observed baselines are listed.
    pub observed: ObservedLines,
}

/// Leaves out the adopted days of segments (between discontinuities) that hold no value in
/// any vector component: a segment without sets. Returns the days left out.
fn drop_empty_segments(adopted: &mut Vec<Adopted>) -> Vec<(u16, u16)> {
    let empty = |a: &Adopted| a.values[..3].iter().all(|v| *v == Value::Missing);
    let mut dropped = Vec::new();
    let mut kept = Vec::with_capacity(adopted.len());
    let mut segment: Vec<Adopted> = Vec::new();
    let mut flush = |segment: &mut Vec<Adopted>, kept: &mut Vec<Adopted>| {
        if segment.iter().all(empty) {
            if let (Some(a), Some(b)) = (segment.first(), segment.last()) {
                dropped.push((a.day, b.day));
            }
            segment.clear();
        } else {
            kept.append(segment);
        }
    };
    for a in adopted.drain(..) {
        if a.continuity == Continuity::Discontinuity {
            flush(&mut segment, &mut kept);
        }
        segment.push(a);
    }
    flush(&mut segment, &mut kept);
    *adopted = kept;
    dropped
}

/// The IBFV2.00 file of one year (the range must lie in one year): observed baselines of the
/// fitted instrument's good sets (one per set or one per day, as `options` says), adopted
/// daily values for every day of the range except segments without any set, and the
/// comments describing the adoption.
pub fn blv_file(
    rows: &[SetRow],
    a: &Adoption,
    range: &DateRange,
    options: &BlvOptions,
) -> Result<BlvFile, ReportError> {
    if range.from.year() != range.to.year() {
        return Err(ReportError::SeveralYears {
            from: range.from.to_string(),
            to: range.to.to_string(),
        });
    }
    let year = range.from.year();
    let fitted: Vec<&SetRow> = rows.iter().filter(|r| a.is_fitted(r)).collect();
    let station = fitted
        .first()
        .map_or("", |r| r.station.as_str())
        .to_string();
    if let Some(other) = fitted.iter().find(|r| r.station != station) {
        return Err(ReportError::SeveralStations(station, other.station.clone()));
    }
    let good: Vec<&SetRow> = fitted.iter().copied().filter(|r| r.is_good()).collect();
    let mean = |f: &dyn Fn(&SetRow) -> f64| {
        let src = if good.is_empty() { &fitted } else { &good };
        src.iter().map(|r| f(r)).sum::<f64>() / src.len().max(1) as f64
    };
    let nominal_h = mean(&|r| r.result.h_nt).round().max(0.0) as u32;
    let nominal_f = mean(&|r| r.result.f_nt).round().max(0.0) as u32;
    let f_observed = a.components[3].fit.is_some();
    let observed = options.observed.select(&good, f_observed);
    let daily: Vec<Option<Vec<diflux_adopt::DailyValue>>> = a
        .components
        .iter()
        .map(|c| c.fit.as_ref().map(|f| f.daily_values(i32::from(year))))
        .collect();
    let delta_f = daily_delta_f(rows, a, year);
    let first = range.from.day_of_year();
    let last = range.to.day_of_year();
    let mut adopted: Vec<Adopted> = (first..=last)
        .map(|day| {
            let k = usize::from(day as u16) - 1;
            let value = |c: usize, absent: Value| {
                daily[c]
                    .as_ref()
                    .map_or(absent, |d| number(d[k].value, Value::Missing))
            };
            let jump = daily
                .iter()
                .flatten()
                .any(|d| d[k].continuity == diflux_adopt::Continuity::Discontinuous);
            Adopted {
                day: day as u16,
                values: [
                    value(0, Value::Missing),
                    value(1, Value::Missing),
                    value(2, Value::Missing),
                    value(3, Value::NotObserved),
                ],
                delta_f: number(delta_f[k], Value::Missing),
                continuity: if jump {
                    Continuity::Discontinuity
                } else {
                    Continuity::Continuous
                },
            }
        })
        .collect();
    let dropped = drop_empty_segments(&mut adopted);
    let listed = match options.observed {
        ObservedLines::EverySet => "one line per set".to_string(),
        ObservedLines::DailyMean => "one line per day, the mean of its sets".to_string(),
        ObservedLines::Nearest(at) => format!(
            "one line per day, its set nearest {:02}:{:02} UTC",
            (at / 3600.0) as u32,
            (at % 3600.0 / 60.0) as u32
        ),
    };
    let mut comments = blv::wrap_comment(&format!(
        "Observed baselines: {} sets of the {} instrument, latest exact reduction of each \
         (difluxd {}), {listed}; {} flagged sets not listed.",
        good.len(),
        a.config.sources.join(", "),
        env!("CARGO_PKG_VERSION"),
        fitted.len() - good.len()
    ));
    comments.extend(a.describe());
    for (from, to) in dropped {
        comments.extend(blv::wrap_comment(&format!(
            "Adopted baselines of days {from}-{to} left out: a segment without sets."
        )));
    }
    comments.extend(blv::wrap_comment(
        "Delta F: daily mean over the readings of the sets of F from the variometer and the \
         adopted baselines minus the scalar reading; 999.00 on days without sets.",
    ));
    if !f_observed {
        comments.extend(blv::wrap_comment(
            "No scalar baseline stored: F column 88888.00 (not observed).",
        ));
    }
    Ok(BlvFile {
        components: Components::for_orientation(model_orientation(a.orientation)),
        nominal_h_nt: nominal_h,
        nominal_f_nt: nominal_f,
        iaga: station,
        year,
        observed,
        adopted,
        comments,
    })
}

/// The IBFV2.00 text of [`blv_file`].
pub fn blv(
    rows: &[SetRow],
    a: &Adoption,
    range: &DateRange,
    options: &BlvOptions,
) -> Result<String, ReportError> {
    Ok(blv::write(&blv_file(rows, a, range, options)?)?)
}

/// Column names of the CSV export, in order (also the keys of each JSON set).
pub const COLUMNS: &[&str] = &[
    "observation_id",
    "instrument",
    "station",
    "set_id",
    "set_index",
    "set_started_at",
    "set_ended_at",
    "reference_time",
    "method",
    "algorithm_version",
    "computed_at",
    "orientation",
    "D_deg",
    "I_deg",
    "F_nT",
    "H_nT",
    "Z_nT",
    "N0_nT",
    "D0_arcmin",
    "X0_nT",
    "Y0_nT",
    "Z0_nT",
    "F0_nT",
    "S0_nT",
    "delta_H_nT",
    "epsilon_Z_nT",
    "S0_D_half_nT",
    "S0_I_half_nT",
    "epsilon_Z_D_half_nT",
    "epsilon_Z_I_half_nT",
    "residual_rms_nT",
    "tilt_A_arcsec",
    "tilt_B_arcsec",
    "sigma_D_arcsec",
    "sigma_I_arcsec",
    "sigma_S0_nT",
    "sigma_delta_H_nT",
    "sigma_epsilon_Z_nT",
    "good",
    "flags",
];

const ARCSEC_PER_RAD: f64 = 180.0 / std::f64::consts::PI * 3600.0;

/// One set as a JSON object with every [`COLUMNS`] key; `flags` is a list of objects.
pub fn set_json(row: &SetRow) -> Json {
    let r = &row.result;
    let (n0, d0, x0, y0, z0) = match r.baselines {
        Baselines::Hez { h_nt, d_rad, z_nt } => (
            Some(h_nt),
            Some(d_rad.to_degrees() * 60.0),
            None,
            None,
            z_nt,
        ),
        Baselines::Xyz { x_nt, y_nt, z_nt } => (None, None, Some(x_nt), Some(y_nt), z_nt),
    };
    let arcsec = |v: Option<f64>| v.map(|v| v * ARCSEC_PER_RAD);
    json!({
        "observation_id": row.observation_id,
        "instrument": row.instrument,
        "station": row.station,
        "set_id": row.set_id,
        "set_index": row.set_index,
        "set_started_at": diflux_store::format_ts(row.started_at),
        "set_ended_at": diflux_store::format_ts(row.ended_at),
        "reference_time": diflux_store::format_ts(r.reference_time),
        "method": r.method,
        "algorithm_version": r.algorithm_version,
        "computed_at": diflux_store::format_ts(r.computed_at),
        "orientation": row.orientation().as_str(),
        "D_deg": r.d_rad.to_degrees(),
        "I_deg": r.i_rad.to_degrees(),
        "F_nT": r.f_nt,
        "H_nT": r.h_nt,
        "Z_nT": r.z_nt,
        "N0_nT": n0,
        "D0_arcmin": d0,
        "X0_nT": x0,
        "Y0_nT": y0,
        "Z0_nT": z0,
        "F0_nT": r.baseline_f_nt,
        "S0_nT": r.s0_nt,
        "delta_H_nT": r.delta_h_nt,
        "epsilon_Z_nT": r.epsilon_z_nt,
        "S0_D_half_nT": r.s0_d_nt,
        "S0_I_half_nT": r.s0_i_nt,
        "epsilon_Z_D_half_nT": r.epsilon_z_d_nt,
        "epsilon_Z_I_half_nT": r.epsilon_z_i_nt,
        "residual_rms_nT": r.residual_rms_nt,
        "tilt_A_arcsec": arcsec(r.tilt_rad.map(|t| t.0)),
        "tilt_B_arcsec": arcsec(r.tilt_rad.map(|t| t.1)),
        "sigma_D_arcsec": arcsec(r.sigma_d_rad),
        "sigma_I_arcsec": arcsec(r.sigma_i_rad),
        "sigma_S0_nT": r.sigma_s0_nt,
        "sigma_delta_H_nT": r.sigma_delta_h_nt,
        "sigma_epsilon_Z_nT": r.sigma_epsilon_z_nt,
        "good": row.is_good(),
        "flags": r.flags.iter().map(|f| json!({
            "code": f.code,
            "severity": f.severity.as_str(),
            "message": f.message,
            "value": f.value,
            "limit": f.limit,
        })).collect::<Vec<_>>(),
    })
}

/// The JSON export: the range, and every set in time order.
pub fn json(rows: &[SetRow], range: &DateRange) -> String {
    let doc = json!({
        "format": "difluxd-sets-1",
        "from": range.from.to_string(),
        "to": range.to.to_string(),
        "method": crate::data::EXPORT_METHOD,
        "sets": rows.iter().map(set_json).collect::<Vec<_>>(),
    });
    let mut text = serde_json::to_string_pretty(&doc).unwrap_or_default();
    text.push('\n');
    text
}

fn csv_field(v: &Json) -> String {
    let text = match v {
        Json::Null => String::new(),
        Json::String(s) => s.clone(),
        Json::Bool(b) => b.to_string(),
        Json::Number(n) => n.to_string(),
        Json::Array(flags) => flags
            .iter()
            .map(|f| {
                format!(
                    "{}:{}",
                    f["code"].as_str().unwrap_or(""),
                    f["severity"].as_str().unwrap_or("")
                )
            })
            .collect::<Vec<_>>()
            .join(";"),
        Json::Object(_) => v.to_string(),
    };
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text
    }
}

/// The CSV export (RFC 4180, LF line ends): a header of [`COLUMNS`] and one line per set;
/// empty fields for quantities a set does not have, flags as `code:severity;…`.
pub fn csv(rows: &[SetRow]) -> String {
    let mut out = COLUMNS.join(",");
    out.push('\n');
    for row in rows {
        let j = set_json(row);
        let line: Vec<String> = COLUMNS.iter().map(|c| csv_field(&j[*c])).collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}
