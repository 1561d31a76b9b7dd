//! Unix milliseconds against jiff's UTC calendar date and time, for the timestamps of the
//! scalar magnetometer's lines and the IAGA-2002 files.

use jiff::Timestamp;
use jiff::civil::DateTime;
use jiff::tz::TimeZone;

/// Returns the UTC calendar date and time of a Unix time in milliseconds, clamped to jiff's
/// range (years −9999 to 9999).
pub fn utc_datetime(unix_ms: i64) -> DateTime {
    let ms = unix_ms.clamp(
        Timestamp::MIN.as_millisecond(),
        Timestamp::MAX.as_millisecond(),
    );
    TimeZone::UTC.to_datetime(Timestamp::from_millisecond(ms).unwrap_or(Timestamp::UNIX_EPOCH))
}

/// Returns the Unix time in milliseconds of a UTC calendar date and time (finer digits are
/// dropped), or `None` outside jiff's range.
pub fn unix_ms(datetime: DateTime) -> Option<i64> {
    Some(TimeZone::UTC.to_timestamp(datetime).ok()?.as_millisecond())
}

/// Returns the Unix time in milliseconds of UTC calendar fields as a line spells them in
/// digits (year, month, day, hour, minute, second, millisecond), or `None` if they name no
/// time (a 13th month, 29 February of a common year, second 60) or lie outside jiff's range.
pub fn unix_ms_of_fields(
    year: u32,
    month: u32,
    day: u32,
    hour: u32,
    minute: u32,
    second: u32,
    millisecond: u32,
) -> Option<i64> {
    let small = |v: u32| i8::try_from(v).ok();
    let datetime = DateTime::new(
        i16::try_from(year).ok()?,
        small(month)?,
        small(day)?,
        small(hour)?,
        small(minute)?,
        small(second)?,
        i32::try_from(millisecond).ok()?.checked_mul(1_000_000)?,
    )
    .ok()?;
    unix_ms(datetime)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        // 2026-12-12 08:15:30.5 UTC.
        let t = utc_datetime(1_797_063_330_500);
        assert_eq!(
            t,
            jiff::civil::datetime(2026, 12, 12, 8, 15, 30, 500_000_000)
        );
        assert_eq!(unix_ms(t), Some(1_797_063_330_500));
        assert_eq!(t.day_of_year(), 346);
        assert_eq!(utc_datetime(1_735_603_200_000).day_of_year(), 366); // 2024-12-31
    }

    #[test]
    fn round_trip_over_years() {
        for d in (-800_000i64..800_000).step_by(997) {
            let ms = d * 86_400_000 + 45_296_789;
            assert_eq!(unix_ms(utc_datetime(ms)), Some(ms));
        }
    }

    #[test]
    fn fields_that_name_no_time_are_refused() {
        assert_eq!(
            unix_ms_of_fields(2026, 12, 12, 8, 15, 30, 500),
            Some(1_797_063_330_500)
        );
        assert_eq!(unix_ms_of_fields(2026, 13, 1, 0, 0, 0, 0), None);
        assert_eq!(unix_ms_of_fields(2025, 2, 29, 0, 0, 0, 0), None);
        assert!(unix_ms_of_fields(2024, 2, 29, 0, 0, 0, 0).is_some());
        assert_eq!(unix_ms_of_fields(2026, 1, 1, 24, 0, 0, 0), None);
        assert_eq!(unix_ms_of_fields(2026, 1, 1, 0, 0, 60, 0), None);
        assert_eq!(unix_ms_of_fields(2026, 1, 1, 0, 0, 0, 1000), None);
        assert_eq!(unix_ms_of_fields(40_000, 1, 1, 0, 0, 0, 0), None);
        assert_eq!(unix_ms_of_fields(2026, 300, 1, 0, 0, 0, 0), None);
    }

    #[test]
    fn the_ends_of_the_calendar() {
        assert_eq!(utc_datetime(i64::MAX).year(), 9999);
        assert_eq!(utc_datetime(i64::MIN).year(), -9999);
        assert_eq!(
            unix_ms(utc_datetime(i64::MAX)),
            Some(Timestamp::MAX.as_millisecond())
        );
        assert_eq!(
            unix_ms(jiff::civil::datetime(9999, 12, 31, 23, 0, 0, 0)),
            None
        );
    }
}
