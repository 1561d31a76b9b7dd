//! Proleptic Gregorian calendar arithmetic on Unix seconds (UTC, no leap seconds).

/// Seconds in one day.
pub const DAY: f64 = 86_400.0;

/// Days since 1970-01-01 of a civil date (month 1..=12, day 1..=31).
pub fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    // Howard Hinnant's algorithm: eras of 400 years starting on March 1st.
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Civil date (year, month, day) of a day count since 1970-01-01.
pub fn civil_from_days(days: i64) -> (i32, u32, u32) {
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

/// Whether a year has 366 days.
pub fn is_leap(year: i32) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

/// Number of days in a year (365 or 366).
pub fn days_in_year(year: i32) -> u32 {
    if is_leap(year) { 366 } else { 365 }
}

/// Unix seconds of 00:00 UTC on January 1st of a year.
pub fn year_start(year: i32) -> f64 {
    days_from_civil(year, 1, 1) as f64 * DAY
}

/// Unix seconds of a day of year with fraction: day 1.0 is 00:00 UTC on January 1st,
/// day 1.5 is noon of that day.
pub fn unix_from_doy(year: i32, doy: f64) -> f64 {
    year_start(year) + (doy - 1.0) * DAY
}

/// Year and day of year with fraction (day 1.0 = 00:00 UTC on January 1st) of Unix seconds.
pub fn doy_from_unix(t: f64) -> (i32, f64) {
    let days = (t / DAY).floor() as i64;
    let (year, _, _) = civil_from_days(days);
    (year, (t - year_start(year)) / DAY + 1.0)
}

/// Calendar date "YYYY-MM-DD" of Unix seconds.
pub fn date_string(t: f64) -> String {
    let (y, m, d) = civil_from_days((t / DAY).floor() as i64);
    format!("{y:04}-{m:02}-{d:02}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
        assert_eq!(civil_from_days(11_017), (2000, 3, 1));
        // 2026-12-12 00:00 UTC = 1797033600
        assert_eq!(days_from_civil(2026, 12, 12) * 86_400, 1_797_033_600);
        assert_eq!(date_string(1_797_033_600.0 + 3600.0), "2026-12-12");
    }

    #[test]
    fn round_trip_over_centuries() {
        for days in (-100_000..100_000).step_by(37) {
            let (y, m, d) = civil_from_days(days);
            assert_eq!(days_from_civil(y, m, d), days);
        }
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
    }
}
