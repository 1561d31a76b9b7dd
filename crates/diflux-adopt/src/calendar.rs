//! Converts Unix seconds (UTC, no leap seconds) to and from years, days of year and dates, for
//! the fits' time axis; the calendar itself is jiff's.

use jiff::Timestamp;
use jiff::civil::{Date, date};
use jiff::tz::TimeZone;

/// Seconds in one day.
pub const DAY: f64 = 86_400.0;

/// Returns the UTC date of Unix seconds, clamped to jiff's range (years −9999..=9999).
fn utc_date(t: f64) -> Date {
    let s = (t.floor() as i64).clamp(Timestamp::MIN.as_second(), Timestamp::MAX.as_second());
    TimeZone::UTC
        .to_datetime(Timestamp::from_second(s).unwrap_or(Timestamp::UNIX_EPOCH))
        .date()
}

/// Returns the number of days in a year (365 or 366).
pub fn days_in_year(year: i32) -> u32 {
    let y = year.clamp(-9999, 9999) as i16;
    u32::from(date(y, 1, 1).days_in_year().unsigned_abs())
}

/// Returns the Unix seconds of 00:00 UTC on January 1st of a year.
pub fn year_start(year: i32) -> f64 {
    let y = year.clamp(-9999, 9999) as i16;
    let epoch = date(1970, 1, 1);
    let days = (date(y, 1, 1) - epoch).get_days();
    f64::from(days) * DAY
}

/// Returns the Unix seconds of a day of year with fraction: day 1.0 is 00:00 UTC on
/// January 1st, day 1.5 is noon of that day.
pub fn unix_from_doy(year: i32, doy: f64) -> f64 {
    year_start(year) + (doy - 1.0) * DAY
}

/// Returns the year and the day of year with fraction (day 1.0 = 00:00 UTC on January 1st)
/// of Unix seconds.
pub fn doy_from_unix(t: f64) -> (i32, f64) {
    let year = i32::from(utc_date(t).year());
    (year, (t - year_start(year)) / DAY + 1.0)
}

/// Returns the UTC calendar date of Unix seconds as "YYYY-MM-DD".
pub fn date_string(t: f64) -> String {
    utc_date(t).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(year_start(1970), 0.0);
        // 2026-01-01 00:00 UTC = 1767225600
        assert_eq!(year_start(2026), 1_767_225_600.0);
        assert_eq!(date_string(1_797_033_600.0 + 3600.0), "2026-12-12");
        assert_eq!(date_string(-1.0), "1969-12-31");
    }

    #[test]
    fn day_of_year() {
        assert_eq!(days_in_year(2024), 366);
        assert_eq!(days_in_year(2100), 365);
        assert_eq!(days_in_year(2000), 366);
        let t = unix_from_doy(2026, 32.25);
        assert_eq!(date_string(t), "2026-02-01");
        let (y, doy) = doy_from_unix(t);
        assert_eq!(y, 2026);
        assert!((doy - 32.25).abs() < 1e-9);
        let (y, doy) = doy_from_unix(unix_from_doy(2024, 366.5));
        assert_eq!((y, doy), (2024, 366.5));
    }
}
