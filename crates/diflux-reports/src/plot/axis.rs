//! Axis ticks: round numbers for values, calendar dates for time.

/// Seconds in one day.
pub(crate) const DAY: f64 = 86_400.0;

/// Value ticks: positions and their labels, all with the same number of decimals.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ValueTicks {
    /// Axis range after widening to whole steps.
    pub lo: f64,
    pub hi: f64,
    pub ticks: Vec<(f64, String)>,
}

/// Round-number ticks (1, 2, 2.5 or 5 × 10ⁿ) covering [lo, hi] with about `target` steps.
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

const MONTHS: [&str; 12] = [
    "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
];

/// A time tick: position (Unix seconds), main label, and an optional second line (the year).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TimeTick {
    pub t: f64,
    pub label: String,
    pub year: Option<String>,
}

/// Date ticks inside [from, to] at whole days, weeks or months, about `target` of them.
/// The year is printed under the first tick and wherever it changes.
pub(crate) fn time_ticks(from: f64, to: f64, target: usize) -> Vec<TimeTick> {
    let span_days = (to - from) / DAY;
    let target = target.max(2) as f64;
    let mut ticks: Vec<f64> = Vec::new();
    let mut monthly = false;
    if span_days / target > 20.0 {
        monthly = true;
        let months_step = [1u32, 2, 3, 6, 12]
            .into_iter()
            .find(|m| span_days / (30.44 * f64::from(*m)) <= target * 1.2)
            .unwrap_or(12);
        let (mut y, mut m, _) = civil_from_days((from / DAY).floor() as i64);
        loop {
            let t = days_from_civil(y, m, 1) as f64 * DAY;
            if t > to {
                break;
            }
            if t >= from && (m - 1) % months_step == 0 {
                ticks.push(t);
            }
            m += 1;
            if m > 12 {
                m = 1;
                y += 1;
            }
        }
    } else {
        let step = [1i64, 2, 7, 14]
            .into_iter()
            .find(|s| span_days / *s as f64 <= target * 1.2)
            .unwrap_or(14);
        let mut day = (from / DAY).ceil() as i64;
        // Weeks start on Mondays (1970-01-05 was a Monday).
        while step >= 7 && (day - 4).rem_euclid(7) != 0 {
            day += 1;
        }
        while step < 7 && day.rem_euclid(step) != 0 {
            day += 1;
        }
        while day as f64 * DAY <= to {
            ticks.push(day as f64 * DAY);
            day += step;
        }
    }
    let mut last_year = None;
    ticks
        .into_iter()
        .map(|t| {
            let (y, m, d) = civil_from_days((t / DAY).floor() as i64);
            let label = if monthly {
                MONTHS[m as usize - 1].to_string()
            } else {
                format!("{d} {}", MONTHS[m as usize - 1])
            };
            let year = (last_year != Some(y)).then(|| y.to_string());
            last_year = Some(y);
            TimeTick { t, label, year }
        })
        .collect()
}

/// Days since 1970-01-01 of a civil date.
pub(crate) fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Civil date of a day count since 1970-01-01.
pub(crate) fn civil_from_days(days: i64) -> (i32, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = (yoe + era * 400 + i64::from(month <= 2)) as i32;
    (year, month, day)
}

/// "YYYY-MM-DD" of Unix seconds.
pub(crate) fn date_string(t: f64) -> String {
    let (y, m, d) = civil_from_days((t / DAY).floor() as i64);
    format!("{y:04}-{m:02}-{d:02}")
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let from = days_from_civil(2026, 1, 1) as f64 * DAY;
        let to = days_from_civil(2027, 1, 1) as f64 * DAY;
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
        let from = days_from_civil(2019, 5, 1) as f64 * DAY;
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
