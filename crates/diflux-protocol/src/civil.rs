//! Unix time against UTC calendar fields, for the timestamps of the scalar magnetometer's
//! lines and the IAGA-2002 files; the calendar itself is jiff's.

use jiff::civil::DateTime;
use jiff::tz::TimeZone;
use jiff::{Timestamp, civil};

/// A UTC calendar instant with millisecond precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct CivilTime {
    /// Year.
    pub year: i32,
    /// Month 1..=12.
    pub month: u8,
    /// Day 1..=31.
    pub day: u8,
    /// Hour 0..=23.
    pub hour: u8,
    /// Minute 0..=59.
    pub minute: u8,
    /// Second 0..=59.
    pub second: u8,
    /// Millisecond 0..=999.
    pub millis: u16,
}

impl CivilTime {
    /// The calendar instant of a Unix time in milliseconds (clamped to years −9999..=9999).
    pub fn from_unix_ms(ms: i64) -> Self {
        let ms = ms.clamp(
            Timestamp::MIN.as_millisecond(),
            Timestamp::MAX.as_millisecond(),
        );
        let dt = TimeZone::UTC
            .to_datetime(Timestamp::from_millisecond(ms).unwrap_or(Timestamp::UNIX_EPOCH));
        Self {
            year: i32::from(dt.year()),
            month: dt.month() as u8,
            day: dt.day() as u8,
            hour: dt.hour() as u8,
            minute: dt.minute() as u8,
            second: dt.second() as u8,
            millis: dt.millisecond() as u16,
        }
    }

    /// Unix time in milliseconds, or `None` if a field is out of its calendar range.
    pub fn to_unix_ms(&self) -> Option<i64> {
        let dt = self.datetime()?;
        let t = TimeZone::UTC.to_timestamp(dt).ok()?;
        Some(t.as_millisecond())
    }

    /// Day of the year, 1..=366 (0 if the date is not a calendar date).
    pub fn day_of_year(&self) -> u16 {
        self.datetime()
            .map_or(0, |dt| dt.date().day_of_year().unsigned_abs())
    }

    fn datetime(&self) -> Option<DateTime> {
        let field = |v: u8| i8::try_from(v).ok();
        let year = i16::try_from(self.year).ok()?;
        let time = civil::Time::new(
            field(self.hour)?,
            field(self.minute)?,
            field(self.second)?,
            i32::from(self.millis).checked_mul(1_000_000)?,
        )
        .ok()?;
        let day = civil::Date::new(year, field(self.month)?, field(self.day)?).ok()?;
        Some(day.to_datetime(time))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        // 2026-12-12 08:15:30.5 UTC.
        let t = CivilTime::from_unix_ms(1_797_063_330_500);
        assert_eq!(
            (t.year, t.month, t.day, t.hour, t.minute, t.second, t.millis),
            (2026, 12, 12, 8, 15, 30, 500)
        );
        assert_eq!(t.to_unix_ms(), Some(1_797_063_330_500));
        assert_eq!(t.day_of_year(), 346);
        assert_eq!(
            CivilTime::from_unix_ms(1_735_603_200_000).day_of_year(), // 2024-12-31
            366
        );
    }

    #[test]
    fn round_trip_over_years() {
        for d in (-800_000i64..800_000).step_by(997) {
            let ms = d * 86_400_000 + 45_296_789;
            assert_eq!(CivilTime::from_unix_ms(ms).to_unix_ms(), Some(ms));
        }
    }

    #[test]
    fn invalid_fields_rejected() {
        let ok = CivilTime::from_unix_ms(0);
        assert!(CivilTime { month: 13, ..ok }.to_unix_ms().is_none());
        assert!(
            CivilTime {
                year: 2025,
                month: 2,
                day: 29,
                ..ok
            }
            .to_unix_ms()
            .is_none()
        );
        assert!(
            CivilTime {
                year: 2024,
                month: 2,
                day: 29,
                ..ok
            }
            .to_unix_ms()
            .is_some()
        );
        assert!(CivilTime { hour: 24, ..ok }.to_unix_ms().is_none());
    }
}
