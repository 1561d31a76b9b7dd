//! Cron-like schedule expressions: how they are parsed, and when they fire in a time zone.

use std::fmt;
use std::str::FromStr;

use jiff::civil::{Date, DateTime, Time};
use jiff::tz::TimeZone;
use jiff::{Timestamp, ToSpan};

/// Why a schedule expression was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CronError {
    /// An `HH:MM` shorthand that is not a time of day.
    #[error("{text:?} is not a valid time: {reason}")]
    Time {
        /// The expression as written.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A cron expression with a bad field or the wrong number of fields.
    #[error("{text:?} is not a valid schedule expression: {reason}")]
    Expr {
        /// The expression as written.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// One cron-like schedule expression, evaluated in local wall-clock time.
///
/// Accepted forms:
/// - `HH:MM` (24-hour): every day at that local time, e.g. `01:30`;
/// - `@daily` / `@midnight` (`0 0 * * *`) and `@hourly` (`0 * * * *`);
/// - five fields `minute hour day-of-month month day-of-week`, each `*`, a number, a range
///   `a-b`, a step `*/n`, `a-b/n` or `a/n`, or a comma list of those. Months may be `JAN`..`DEC`,
///   weekdays `SUN`..`SAT` or `0`..`7` (0 and 7 are Sunday). As in classic cron, when both
///   day-of-month and day-of-week are restricted (neither starts with `*`), a day matches if
///   either does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CronExpr {
    text: String,
    minutes: u64,
    hours: u32,
    days_of_month: u32,
    months: u16,
    days_of_week: u8,
    dom_restricted: bool,
    dow_restricted: bool,
}

const MONTH_NAMES: [&str; 12] = [
    "JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC",
];
const DOW_NAMES: [&str; 7] = ["SUN", "MON", "TUE", "WED", "THU", "FRI", "SAT"];
/// Longest day of each month in any year (February 29 in leap years).
const MAX_DAYS: [u32; 12] = [31, 29, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];

/// How far ahead (in days) a search goes before concluding an expression never matches
/// again; eight years covers every leap-day-only expression.
const SEARCH_DAYS: i64 = 366 * 8 + 2;

struct FieldSpec {
    name: &'static str,
    min: u32,
    max: u32,
    names: &'static [&'static str],
    /// First value the names map to (months start at 1, weekdays at 0).
    name_base: u32,
}

const MINUTE: FieldSpec = FieldSpec {
    name: "minute",
    min: 0,
    max: 59,
    names: &[],
    name_base: 0,
};
const HOUR: FieldSpec = FieldSpec {
    name: "hour",
    min: 0,
    max: 23,
    names: &[],
    name_base: 0,
};
const DOM: FieldSpec = FieldSpec {
    name: "day-of-month",
    min: 1,
    max: 31,
    names: &[],
    name_base: 0,
};
const MONTH: FieldSpec = FieldSpec {
    name: "month",
    min: 1,
    max: 12,
    names: &MONTH_NAMES,
    name_base: 1,
};
// 7 is accepted as a second name for Sunday and folded onto 0 after parsing.
const DOW: FieldSpec = FieldSpec {
    name: "day-of-week",
    min: 0,
    max: 7,
    names: &DOW_NAMES,
    name_base: 0,
};

fn parse_value(spec: &FieldSpec, s: &str) -> Result<u32, String> {
    if let Some(i) = spec.names.iter().position(|n| n.eq_ignore_ascii_case(s)) {
        return Ok(i as u32 + spec.name_base);
    }
    let v: u32 = s
        .parse()
        .map_err(|_| format!("{} field: {s:?} is not a number", spec.name))?;
    if v < spec.min || v > spec.max {
        return Err(format!(
            "{} field: {v} is outside {}-{}",
            spec.name, spec.min, spec.max
        ));
    }
    Ok(v)
}

/// Parses one field into a bit set (bit v set when value v matches).
fn parse_field(spec: &FieldSpec, field: &str) -> Result<u64, String> {
    let mut bits = 0u64;
    for item in field.split(',') {
        if item.is_empty() {
            return Err(format!("{} field {field:?}: empty list item", spec.name));
        }
        let (range, step) = match item.split_once('/') {
            Some((r, s)) => {
                let step: u32 = s.parse().map_err(|_| {
                    format!("{} field {field:?}: step {s:?} is not a number", spec.name)
                })?;
                if step == 0 {
                    return Err(format!(
                        "{} field {field:?}: step must be at least 1",
                        spec.name
                    ));
                }
                (r, Some(step))
            }
            None => (item, None),
        };
        let (lo, hi) = if range == "*" {
            (spec.min, spec.max)
        } else if let Some((a, b)) = range.split_once('-') {
            let (a, b) = (parse_value(spec, a)?, parse_value(spec, b)?);
            if a > b {
                return Err(format!(
                    "{} field {field:?}: range {a}-{b} runs backwards",
                    spec.name
                ));
            }
            (a, b)
        } else {
            let v = parse_value(spec, range)?;
            // `a/n` means "from a to the end in steps of n", as in common cron dialects.
            if step.is_some() {
                (v, spec.max)
            } else {
                (v, v)
            }
        };
        let step = step.unwrap_or(1);
        let mut v = lo;
        while v <= hi {
            bits |= 1 << v;
            v += step;
        }
    }
    Ok(bits)
}

impl CronExpr {
    /// Parses an expression (see the type's documentation for the accepted forms).
    pub fn parse(text: &str) -> Result<Self, CronError> {
        let trimmed = text.trim();
        let expanded = match trimmed {
            "@daily" | "@midnight" => "0 0 * * *".to_string(),
            "@hourly" => "0 * * * *".to_string(),
            t if !t.contains(char::is_whitespace) && t.contains(':') => {
                return Self::parse_hhmm(text, t);
            }
            t => t.to_string(),
        };
        let err = |reason: String| CronError::Expr {
            text: text.to_string(),
            reason,
        };
        let fields: Vec<&str> = expanded.split_whitespace().collect();
        if fields.len() != 5 {
            return Err(err(format!(
                "expected 5 fields (minute hour day-of-month month day-of-week) or HH:MM, found {}",
                fields.len()
            )));
        }
        let minutes = parse_field(&MINUTE, fields[0]).map_err(err)?;
        let hours = parse_field(&HOUR, fields[1]).map_err(err)? as u32;
        let days_of_month = parse_field(&DOM, fields[2]).map_err(err)? as u32;
        let months = parse_field(&MONTH, fields[3]).map_err(err)? as u16;
        let mut dow = parse_field(&DOW, fields[4]).map_err(err)?;
        if dow & (1 << 7) != 0 {
            dow = (dow | 1) & 0x7f;
        }
        let expr = CronExpr {
            text: text.to_string(),
            minutes,
            hours,
            days_of_month,
            months,
            days_of_week: dow as u8,
            dom_restricted: !fields[2].starts_with('*'),
            dow_restricted: !fields[4].starts_with('*'),
        };
        if !expr.can_ever_match() {
            return Err(err(
                "no month has such a day, so it would never run".to_string()
            ));
        }
        Ok(expr)
    }

    fn parse_hhmm(text: &str, t: &str) -> Result<Self, CronError> {
        let err = |reason: String| CronError::Time {
            text: text.to_string(),
            reason,
        };
        let (h, m) = t.split_once(':').expect("caller checked for ':'");
        let digits =
            |s: &str| !s.is_empty() && s.len() <= 2 && s.bytes().all(|b| b.is_ascii_digit());
        if !digits(h) || !digits(m) || m.len() != 2 {
            return Err(err("expected HH:MM (24-hour clock)".to_string()));
        }
        let (h, m): (u32, u32) = (h.parse().unwrap(), m.parse().unwrap());
        if h > 23 {
            return Err(err(format!("hour {h} is outside 0-23")));
        }
        if m > 59 {
            return Err(err(format!("minute {m} is outside 0-59")));
        }
        Ok(CronExpr {
            text: text.to_string(),
            minutes: 1 << m,
            hours: 1 << h,
            days_of_month: parse_field(&DOM, "*").unwrap() as u32,
            months: parse_field(&MONTH, "*").unwrap() as u16,
            days_of_week: 0x7f,
            dom_restricted: false,
            dow_restricted: false,
        })
    }

    /// Returns the expression as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    fn can_ever_match(&self) -> bool {
        if self.dow_restricted && (self.days_of_week != 0 || !self.dom_restricted) {
            return true;
        }
        (1..=12u32).any(|m| {
            self.months & (1 << m) != 0
                && (1..=MAX_DAYS[m as usize - 1]).any(|d| self.days_of_month & (1 << d) != 0)
        })
    }

    /// Whether the expression fires on this local date (ignoring the time of day).
    pub fn matches_date(&self, date: Date) -> bool {
        if self.months & (1 << date.month() as u32) == 0 {
            return false;
        }
        let dom = self.days_of_month & (1 << date.day() as u32) != 0;
        let dow = self.days_of_week & (1 << date.weekday().to_sunday_zero_offset() as u32) != 0;
        match (self.dom_restricted, self.dow_restricted) {
            (true, true) => dom || dow,
            (true, false) => dom,
            (false, true) => dow,
            (false, false) => true,
        }
    }

    /// Returns the local wall-clock times of day this expression fires at, ascending.
    pub fn times_of_day(&self) -> impl Iterator<Item = Time> + '_ {
        (0..24i8)
            .filter(|h| self.hours & (1 << *h) != 0)
            .flat_map(move |h| {
                (0..60i8)
                    .filter(|m| self.minutes & (1 << *m) != 0)
                    .map(move |m| Time::constant(h, m, 0, 0))
            })
    }

    /// Returns the instants this expression fires at on one local date (none if the date does
    /// not match). Each wall-clock time is resolved with [`resolve_local`].
    fn instants_on(&self, tz: &TimeZone, date: Date) -> impl Iterator<Item = Timestamp> + '_ {
        let tz = tz.clone();
        let on = self.matches_date(date);
        self.times_of_day()
            .filter(move |_| on)
            .filter_map(move |t| resolve_local(&tz, date.to_datetime(t)))
    }

    /// Returns the first instant strictly after `after` at which the expression fires in `tz`;
    /// `None` only if it never fires again within the range jiff can represent.
    pub fn next_after(&self, tz: &TimeZone, after: Timestamp) -> Option<Timestamp> {
        // A gap shift can move a time into the next local day, so the day before `after`'s
        // local date is examined too, and the day after the first hit is still compared.
        let mut date = tz.to_datetime(after).date().checked_sub(1.day()).ok()?;
        for _ in 0..SEARCH_DAYS {
            if let Some(b) = self.instants_on(tz, date).filter(|t| *t > after).min() {
                // The next local day can still hold an earlier instant, but only when this
                // day's hit was pushed past midnight by a gap; two days later cannot.
                let next = date.checked_add(1.day()).ok()?;
                let more = self.instants_on(tz, next).filter(|t| *t > after).min();
                return Some(more.map_or(b, |m| m.min(b)));
            }
            date = date.checked_add(1.day()).ok()?;
        }
        None
    }

    /// Returns the last instant at or before `at` at which the expression fired in `tz`.
    pub fn prev_at_or_before(&self, tz: &TimeZone, at: Timestamp) -> Option<Timestamp> {
        let mut date = tz.to_datetime(at).date().checked_add(1.day()).ok()?;
        for _ in 0..SEARCH_DAYS {
            let day_best = self.instants_on(tz, date).filter(|t| *t <= at).max();
            if let Some(b) = day_best {
                let prev = date.checked_sub(1.day()).ok()?;
                let more = self.instants_on(tz, prev).filter(|t| *t <= at).max();
                return Some(more.map_or(b, |m| m.max(b)));
            }
            date = date.checked_sub(1.day()).ok()?;
        }
        None
    }
}

/// Resolves a local wall-clock time to an instant, daylight-saving safe.
///
/// - A time that does not exist (skipped by a spring-forward gap) is taken with the offset in
///   force before the gap, so it lands later by the gap's length: 02:30 on the night Europe/Berlin
///   moves from 02:00 CET to 03:00 CEST resolves to 03:30 CEST.
/// - A time that occurs twice (autumn fold) resolves to its first occurrence, the earlier
///   instant; the repetition an hour later does not fire again.
///
/// This is the RFC 5545 / `jiff` "compatible" rule, the one most cron implementations follow.
pub fn resolve_local(tz: &TimeZone, dt: DateTime) -> Option<Timestamp> {
    tz.to_ambiguous_timestamp(dt).compatible().ok()
}

impl fmt::Display for CronExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl FromStr for CronExpr {
    type Err = CronError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}
