//! Time as the model counts it, seconds since the Unix epoch in an `f64`, and its conversion
//! to and from [`jiff::Timestamp`], the instant the stores, files and schedules use.
//!
//! An `f64` holds Unix seconds of this era to better than a microsecond, finer than any
//! reading's time needs, and the conversions keep that: they go through jiff's nanosecond
//! count.

use jiff::Timestamp;

/// Returns the instant `seconds` after the Unix epoch, or `None` outside jiff's range (years
/// −9999 to 9999). A NaN is taken as 0.
pub fn checked_timestamp(seconds: f64) -> Option<Timestamp> {
    // `as` saturates: ±infinity become the extreme integers, which jiff rejects.
    Timestamp::from_nanosecond((seconds * 1e9).round() as i128).ok()
}

/// Returns the instant `seconds` after the Unix epoch; a time outside jiff's range (years
/// −9999 to 9999) gives the epoch itself.
pub fn timestamp(seconds: f64) -> Timestamp {
    checked_timestamp(seconds).unwrap_or(Timestamp::UNIX_EPOCH)
}

/// Returns the seconds since the Unix epoch of an instant: the inverse of [`timestamp`].
pub fn unix_seconds(t: Timestamp) -> f64 {
    t.as_nanosecond() as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_and_instants_convert_both_ways() {
        let t: Timestamp = "2026-12-12T08:15:30.25Z".parse().unwrap();
        assert!((unix_seconds(t) - 1_797_063_330.25).abs() < 1e-6);
        assert!((timestamp(1_797_063_330.25) - t).abs().as_secs_f64() < 1e-6);
        assert_eq!(timestamp(-0.5).to_string(), "1969-12-31T23:59:59.5Z");
        for s in [0.0, 1.5e9 + 0.123_456, -86_400.0 * 365.25 * 50.0] {
            assert!((unix_seconds(timestamp(s)) - s).abs() < 1e-6, "{s}");
        }
    }

    #[test]
    fn times_outside_the_calendar_are_refused_or_the_epoch() {
        assert_eq!(checked_timestamp(1e15), None);
        assert_eq!(checked_timestamp(f64::INFINITY), None);
        assert_eq!(checked_timestamp(f64::NAN), Some(Timestamp::UNIX_EPOCH));
        assert_eq!(timestamp(-1e15), Timestamp::UNIX_EPOCH);
    }
}
