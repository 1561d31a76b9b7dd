//! Axis ticks: round numbers for values, calendar dates for time (jiff's calendar, UTC).

use diflux_adopt::calendar::DAY;
pub(crate) use diflux_adopt::calendar::date_string;
use diflux_model::time::timestamp;
use jiff::ToSpan;
use jiff::civil::Weekday;

use crate::data::{midnight, utc_date};

/// The ticks of a value axis: positions and their labels, all with the same number of
/// decimals.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ValueTicks {
    /// Axis range after widening to whole steps.
    pub lo: f64,
    pub hi: f64,
    pub ticks: Vec<(f64, String)>,
}

/// Returns round-number ticks (1, 2, 2.5 or 5 × 10ⁿ) covering [lo, hi] in about `target`
/// steps.
pub(crate) fn value_ticks(lo: f64, hi: f64, target: usize) -> ValueTicks {
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        let pad = (lo.abs() * 1e-3).max(0.5);
        (lo - pad, lo + pad)
    };
    let raw = (hi - lo) / target.max(1) as f64;
    let exp = raw.log10().floor();
    let base = 10f64.powf(exp);
    let (mantissa, extra_decimal) = [(1.0, 0), (2.0, 0), (2.5, 1), (5.0, 0), (10.0, 0)]
        .into_iter()
        .find(|(m, _)| m * base >= raw * 0.999)
        .unwrap_or((10.0, 0));
    let step = mantissa * base;
    let decimals = ((-exp).max(0.0) as usize + extra_decimal).min(9);
    let first = (lo / step).floor();
    let last = (hi / step).ceil();
    let ticks = (first as i64..=last as i64)
        .map(|k| {
            let v = k as f64 * step;
            // Avoid "-0.0".
            let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
            (v, format!("{v:.decimals$}"))
        })
        .collect();
    ValueTicks {
        lo: first * step,
        hi: last * step,
        ticks,
    }
}

/// A time tick: position (Unix seconds), main label, and an optional second line (the year).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TimeTick {
    pub t: f64,
    pub label: String,
    pub year: Option<String>,
}

/// Returns date ticks inside [from, to] at whole days, weeks or months, about `target` of
/// them. The year is printed under the first tick and wherever it changes.
pub(crate) fn time_ticks(from: f64, to: f64, target: usize) -> Vec<TimeTick> {
    let span_days = (to - from) / DAY;
    let target = target.max(2) as f64;
    let monthly = span_days / target > 20.0;
    let ticks = if monthly {
        let months_step = [1i8, 2, 3, 6, 12]
            .into_iter()
            .find(|m| span_days / (30.44 * f64::from(*m)) <= target * 1.2)
            .unwrap_or(12);
        month_starts(from, to, months_step)
    } else {
        let step = [1i64, 2, 7, 14]
            .into_iter()
            .find(|s| span_days / *s as f64 <= target * 1.2)
            .unwrap_or(14);
        day_starts(from, to, step)
    };
    let mut last_year = None;
    ticks
        .into_iter()
        .map(|t| {
            let day = utc_date(timestamp(t));
            let month = day.strftime("%b");
            let label = if monthly {
                month.to_string()
            } else {
                format!("{} {month}", day.day())
            };
            let year = (last_year != Some(day.year())).then(|| day.year().to_string());
            last_year = Some(day.year());
            TimeTick { t, label, year }
        })
        .collect()
}

/// Returns the starts (Unix seconds) of the months inside [from, to] whose number less one
/// is a multiple of `step` (January, and every `step` months after it).
fn month_starts(from: f64, to: f64, step: i8) -> Vec<f64> {
    let mut ticks = Vec::new();
    let mut month = utc_date(timestamp(from)).first_of_month();
    loop {
        // Whole seconds, exactly (the nanosecond count times 1e-9 would not be).
        let t = midnight(month).as_second() as f64;
        if t > to {
            break;
        }
        if t >= from && (month.month() - 1) % step == 0 {
            ticks.push(t);
        }
        match month.checked_add(1.month()) {
            Ok(next) => month = next,
            Err(_) => break,
        }
    }
    ticks
}

/// Returns the starts (Unix seconds) of the days inside [from, to], every `step` days:
/// weekly and fortnightly ticks fall on Mondays, two-day ticks on even days since the epoch.
fn day_starts(from: f64, to: f64, step: i64) -> Vec<f64> {
    let on_grid = |day: i64| {
        if step >= 7 {
            utc_date(timestamp(day as f64 * DAY)).weekday() == Weekday::Monday
        } else {
            day.rem_euclid(step) == 0
        }
    };
    let mut day = (from / DAY).ceil() as i64;
    while !on_grid(day) {
        day += 1;
    }
    let mut ticks = Vec::new();
    while day as f64 * DAY <= to {
        ticks.push(day as f64 * DAY);
        day += step;
    }
    ticks
}

#[cfg(test)]
mod tests {
    use super::*;
    use jiff::civil::date;

    #[test]
    fn round_value_ticks() {
        let t = value_ticks(20_947.3, 20_953.8, 5);
        let labels: Vec<&str> = t.ticks.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(labels, ["20946", "20948", "20950", "20952", "20954"]);
        let t = value_ticks(-0.13, 0.11, 5);
        let labels: Vec<&str> = t.ticks.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(
            labels,
            ["-0.15", "-0.10", "-0.05", "0.00", "0.05", "0.10", "0.15"]
        );
        let t = value_ticks(0.0, 0.9, 4);
        assert_eq!(t.ticks[1].1, "0.25");
        // A flat series still gets an axis.
        let t = value_ticks(5.0, 5.0, 5);
        assert!(t.lo < 5.0 && t.hi > 5.0 && t.ticks.len() >= 2);
    }

    #[test]
    fn month_ticks_over_a_year() {
        let from = midnight(date(2026, 1, 1)).as_second() as f64;
        let to = midnight(date(2027, 1, 1)).as_second() as f64;
        let ticks = time_ticks(from, to, 12);
        let labels: Vec<&str> = ticks.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
                "Jan"
            ]
        );
        assert_eq!(ticks[0].year.as_deref(), Some("2026"));
        assert_eq!(ticks[1].year, None);
        assert_eq!(ticks[12].year.as_deref(), Some("2027"));
        let quarterly = time_ticks(from, to, 4);
        assert_eq!(quarterly.len(), 5);
    }

    #[test]
    fn day_and_week_ticks() {
        let from = midnight(date(2019, 5, 1)).as_second() as f64;
        let to = from + 20.0 * DAY;
        let ticks = time_ticks(from, to, 6);
        // Weekly ticks on Mondays: 6, 13, 20 May 2019.
        let labels: Vec<&str> = ticks.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["6 May", "13 May", "20 May"]);
        let daily = time_ticks(from, from + 5.0 * DAY, 8);
        assert_eq!(daily.len(), 6);
        assert_eq!(daily[0].label, "1 May");
        assert_eq!(date_string(from), "2019-05-01");
    }
}
