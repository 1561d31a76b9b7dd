//! The stored series, loaded for a date range: every set of a complete observation with its
//! raw readings and its latest exact result.

use diflux_model::time::unix_seconds;
use diflux_store::{Reading, SetResult, Status, VarOrientation};
use jiff::Timestamp;
use jiff::civil::Date;
use jiff::tz::TimeZone;

use crate::{ObservationSource, ReportError};

/// The method whose results the exports, fits and plots use.
pub const EXPORT_METHOD: &str = "exact";

/// An inclusive range of UTC dates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DateRange {
    /// First day.
    pub from: Date,
    /// Last day (included).
    pub to: Date,
}

/// Parses a `YYYY-MM-DD` date, refusing anything else (times, other layouts).
pub fn parse_date(text: &str) -> Result<Date, ReportError> {
    let bad = |reason: &str| ReportError::BadDate {
        text: text.to_string(),
        reason: reason.to_string(),
    };
    let b = text.as_bytes();
    let shape = b.len() == 10
        && b[4] == b'-'
        && b[7] == b'-'
        && b.iter()
            .enumerate()
            .all(|(k, c)| k == 4 || k == 7 || c.is_ascii_digit());
    if !shape {
        return Err(bad("not of the form YYYY-MM-DD"));
    }
    text.parse::<Date>().map_err(|e| bad(&e.to_string()))
}

impl DateRange {
    /// Parses the range from two `YYYY-MM-DD` dates, both included.
    pub fn parse(from: &str, to: &str) -> Result<Self, ReportError> {
        let range = DateRange {
            from: parse_date(from)?,
            to: parse_date(to)?,
        };
        if range.to < range.from {
            return Err(ReportError::ReversedRange {
                from: from.to_string(),
                to: to.to_string(),
            });
        }
        Ok(range)
    }

    /// Returns 00:00 UTC of the first day.
    pub fn start(&self) -> Timestamp {
        midnight(self.from)
    }

    /// Returns 00:00 UTC of the day after the last (the exclusive end), or the last instant
    /// there is when that midnight lies beyond it (a range to 9999-12-30 or 9999-12-31).
    pub fn end(&self) -> Timestamp {
        self.to.tomorrow().map_or(Timestamp::MAX, midnight)
    }

    /// Returns whether the range is exactly one calendar year.
    pub fn is_whole_year(&self) -> bool {
        self.from.year() == self.to.year()
            && self.from.day_of_year() == 1
            && self.to.day_of_year() == self.to.days_in_year()
    }
}

/// Returns 00:00 UTC of a date, or the first or last instant there is when that midnight
/// lies beyond them (the last day of year 9999 ends after `Timestamp::MAX`).
pub fn midnight(d: Date) -> Timestamp {
    TimeZone::UTC
        .to_timestamp(d.to_datetime(jiff::civil::Time::midnight()))
        .unwrap_or(if d.year() > 0 {
            Timestamp::MAX
        } else {
            Timestamp::MIN
        })
}

/// Returns the UTC date of an instant.
pub fn utc_date(t: Timestamp) -> Date {
    TimeZone::UTC.to_datetime(t).date()
}

/// One stored set with the result the exports use.
#[derive(Debug, Clone, PartialEq)]
pub struct SetRow {
    /// Observation id.
    pub observation_id: i64,
    /// Instrument that made it (`automatic`, `manual`, ...).
    pub instrument: String,
    /// IAGA code of the station.
    pub station: String,
    /// Set id.
    pub set_id: i64,
    /// Index of the set within its observation.
    pub set_index: u32,
    /// First reading's start.
    pub started_at: Timestamp,
    /// Last reading's end.
    pub ended_at: Timestamp,
    /// Id of the result used.
    pub result_id: i64,
    /// The latest exact result of the set.
    pub result: SetResult,
    /// The raw readings (for ΔF and the report).
    pub readings: Vec<Reading>,
}

impl SetRow {
    /// Returns whether no quality flag marks the result bad.
    pub fn is_good(&self) -> bool {
        self.result.is_good()
    }

    /// Returns the orientation of the result's baselines.
    pub fn orientation(&self) -> VarOrientation {
        match self.result.baselines {
            diflux_store::Baselines::Hez { .. } => VarOrientation::Hez,
            diflux_store::Baselines::Xyz { .. } => VarOrientation::Xyz,
        }
    }

    /// Returns the day of year (1-366, UTC) of the result's reference time.
    pub fn day_of_year(&self) -> u16 {
        utc_date(self.result.reference_time).day_of_year() as u16
    }

    /// Returns the reference time of the result, in Unix seconds.
    pub fn time(&self) -> f64 {
        unix_seconds(self.result.reference_time)
    }
}

/// Loads every set of the complete observations started in `range` that has an exact
/// result, oldest first, with its latest exact result; it also returns the number of
/// observations of any state in the range (for the message when nothing is usable).
pub async fn load_sets(
    source: &impl ObservationSource,
    range: &DateRange,
) -> Result<(Vec<SetRow>, usize), ReportError> {
    let observations = source
        .observations_between(range.start(), range.end())
        .await?;
    let count = observations.len();
    let mut rows = Vec::new();
    for loaded in observations {
        let obs = &loaded.record.summary;
        if obs.status != Status::Complete {
            continue;
        }
        for set in loaded.record.sets {
            let Some(latest) = set
                .results
                .iter()
                .rev()
                .find(|r| r.result.method == EXPORT_METHOD)
            else {
                continue;
            };
            rows.push(SetRow {
                observation_id: obs.id,
                instrument: loaded.instrument.clone(),
                station: obs.station.clone(),
                set_id: set.id,
                set_index: set.set_index,
                started_at: set.started_at,
                ended_at: set.ended_at,
                result_id: latest.id,
                result: latest.result.clone(),
                readings: set.readings,
            });
        }
    }
    rows.sort_by(|a, b| {
        a.result
            .reference_time
            .cmp(&b.result.reference_time)
            .then(a.set_id.cmp(&b.set_id))
    });
    Ok((rows, count))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_strict_and_ranges_inclusive() {
        let r = DateRange::parse("2026-01-01", "2026-12-31").unwrap();
        assert!(r.is_whole_year());
        assert_eq!(r.start().to_string(), "2026-01-01T00:00:00Z");
        assert_eq!(r.end().to_string(), "2027-01-01T00:00:00Z");
        assert!(
            !DateRange::parse("2026-01-02", "2026-12-31")
                .unwrap()
                .is_whole_year()
        );
        for bad in [
            "2026-13-01",
            "2026-1-01",
            "2026-01-01T00:00",
            "yesterday",
            "",
        ] {
            let e = parse_date(bad).unwrap_err().to_string();
            assert!(
                e.contains("bad date") && e.contains("YYYY-MM-DD"),
                "{bad}: {e}"
            );
        }
        let e = DateRange::parse("2026-02-01", "2026-01-01").unwrap_err();
        assert!(e.to_string().contains("reversed"), "{e}");
    }

    #[test]
    fn the_last_days_there_are_end_the_range_at_the_last_instant() {
        let stored: Timestamp = "2026-06-01T01:00:00Z".parse().unwrap();
        for to in ["9999-12-29", "9999-12-30", "9999-12-31"] {
            let r = DateRange::parse("2026-01-01", to).unwrap();
            assert!(
                r.start() <= stored && stored < r.end(),
                "to {to}: {r:?} ends {}",
                r.end()
            );
        }
        assert_eq!(
            DateRange::parse("2026-01-01", "9999-12-31").unwrap().end(),
            Timestamp::MAX
        );
        // A range starting beyond the last instant is empty, not one from 1970.
        let late = DateRange::parse("9999-12-31", "9999-12-31").unwrap();
        assert_eq!((late.start(), late.end()), (Timestamp::MAX, Timestamp::MAX));
    }
}
