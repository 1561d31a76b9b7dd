//! Schedule evaluation across daylight-saving transitions, retries, missed runs and the
//! disturbance rule.

use diflux_schedule::{
    CronError, CronExpr, Decision, DisturbanceAction, DisturbancePolicy, MissedRunPolicy,
    RetryPolicy, Schedule, activity_figure, decide, missed_runs,
};
use jiff::tz::TimeZone;
use jiff::{SignedDuration, Timestamp};
use proptest::prelude::*;

fn ts(s: &str) -> Timestamp {
    s.parse().unwrap()
}

fn tz(name: &str) -> TimeZone {
    TimeZone::get(name).unwrap()
}

fn sched(exprs: &[&str], zone: &str) -> Schedule {
    Schedule::parse(exprs, tz(zone)).unwrap()
}

#[test]
fn dst_table() {
    // (zone, expression, after, expected next)
    let cases = [
        // Europe/Berlin spring forward 2026-03-29 02:00 CET -> 03:00 CEST: 02:30 does not
        // exist and fires an hour later on the wall clock (03:30 CEST = 01:30Z).
        (
            "Europe/Berlin",
            "30 2 * * *",
            "2026-03-28T12:00Z",
            "2026-03-29T01:30Z",
        ),
        (
            "Europe/Berlin",
            "30 2 * * *",
            "2026-03-29T01:30Z",
            "2026-03-30T00:30Z",
        ),
        (
            "Europe/Berlin",
            "30 2 * * *",
            "2026-03-27T12:00Z",
            "2026-03-28T01:30Z",
        ),
        // A time just after the gap is unaffected.
        (
            "Europe/Berlin",
            "30 3 * * *",
            "2026-03-28T12:00Z",
            "2026-03-29T01:30Z",
        ),
        // Autumn fold 2026-10-25 03:00 CEST -> 02:00 CET: 02:30 happens twice, fires once at
        // the first (CEST) occurrence, then next day in CET.
        (
            "Europe/Berlin",
            "30 2 * * *",
            "2026-10-24T12:00Z",
            "2026-10-25T00:30Z",
        ),
        (
            "Europe/Berlin",
            "30 2 * * *",
            "2026-10-25T00:30Z",
            "2026-10-26T01:30Z",
        ),
        // America/Denver spring forward 2026-03-08 02:00 MST -> 03:00 MDT.
        (
            "America/Denver",
            "30 2 * * *",
            "2026-03-07T20:00Z",
            "2026-03-08T09:30Z",
        ),
        (
            "America/Denver",
            "30 2 * * *",
            "2026-03-08T09:30Z",
            "2026-03-09T08:30Z",
        ),
        // Fall back 2026-11-01 02:00 MDT -> 01:00 MST: 01:30 fires once, at 01:30 MDT.
        (
            "America/Denver",
            "30 1 * * *",
            "2026-10-31T20:00Z",
            "2026-11-01T07:30Z",
        ),
        (
            "America/Denver",
            "30 1 * * *",
            "2026-11-01T07:30Z",
            "2026-11-02T08:30Z",
        ),
        // Weekday and month restrictions, evaluated on local dates.
        (
            "America/Denver",
            "0 23 * * SUN",
            "2026-12-12T00:00Z",
            "2026-12-14T06:00Z",
        ),
        (
            "Europe/Berlin",
            "0 0 1 JAN *",
            "2026-06-01T00:00Z",
            "2026-12-31T23:00Z",
        ),
        (
            "Europe/Berlin",
            "0 0 29 2 *",
            "2026-03-01T00:00Z",
            "2028-02-28T23:00Z",
        ),
        ("UTC", "01:00", "2026-12-12T01:00Z", "2026-12-13T01:00Z"),
    ];
    for (zone, expr, after, want) in cases {
        let got = sched(&[expr], zone).next_after(ts(after)).unwrap();
        assert_eq!(got, ts(want), "{zone} {expr:?} after {after}");
    }
}

#[test]
fn quarter_hourly_through_spring_gap_has_no_duplicates() {
    let s = sched(&["*/15 * * * *"], "Europe/Berlin");
    let runs = s.runs_between(ts("2026-03-29T00:30Z"), ts("2026-03-29T02:00Z"), 100);
    let want: Vec<Timestamp> = [
        "2026-03-29T00:45Z",
        "2026-03-29T01:00Z",
        "2026-03-29T01:15Z",
        "2026-03-29T01:30Z",
        "2026-03-29T01:45Z",
        "2026-03-29T02:00Z",
    ]
    .iter()
    .map(|s| ts(s))
    .collect();
    assert_eq!(runs, want);
}

#[test]
fn quarter_hourly_through_autumn_fold_fires_each_wall_time_once() {
    let s = sched(&["*/15 * * * *"], "Europe/Berlin");
    let runs = s.runs_between(ts("2026-10-24T23:59Z"), ts("2026-10-25T02:00Z"), 100);
    let want: Vec<Timestamp> = [
        "2026-10-25T00:00Z",
        "2026-10-25T00:15Z",
        "2026-10-25T00:30Z",
        "2026-10-25T00:45Z",
        "2026-10-25T02:00Z",
    ]
    .iter()
    .map(|s| ts(s))
    .collect();
    assert_eq!(runs, want);
}

#[test]
fn daily_schedule_runs_once_per_local_day_through_a_year() {
    for zone in ["Europe/Berlin", "America/Denver", "Australia/Lord_Howe"] {
        for expr in ["30 2 * * *", "30 1 * * *", "00:00"] {
            let s = sched(&[expr], zone);
            let runs = s.runs_between(ts("2025-12-31T12:00Z"), ts("2026-12-31T12:00Z"), 1000);
            assert!(
                (364..=366).contains(&runs.len()),
                "{zone} {expr}: {} runs",
                runs.len()
            );
            let mut days: Vec<_> = runs
                .iter()
                .map(|t| tz(zone).to_datetime(*t).date())
                .collect();
            days.dedup();
            assert_eq!(
                days.len(),
                runs.len(),
                "{zone} {expr}: two runs on one local day"
            );
        }
    }
}

#[test]
fn several_expressions_merge_in_order() {
    let s = sched(&["30 3 * * *", "01:00"], "Europe/Berlin");
    let runs = s.runs_between(ts("2026-12-12T00:00Z"), ts("2026-12-13T12:00Z"), 10);
    assert_eq!(
        runs,
        vec![
            ts("2026-12-12T02:30Z"),
            ts("2026-12-13T00:00Z"),
            ts("2026-12-13T02:30Z")
        ]
    );
    assert_eq!(
        s.prev_at_or_before(ts("2026-12-13T02:30Z")),
        Some(ts("2026-12-13T02:30Z"))
    );
    assert_eq!(
        s.prev_at_or_before(ts("2026-12-13T02:29Z")),
        Some(ts("2026-12-13T00:00Z"))
    );
}

#[test]
fn parse_errors_name_the_problem() {
    let cases = [
        (
            "25:00",
            "\"25:00\" is not a valid time: hour 25 is outside 0-23",
        ),
        (
            "12:60",
            "\"12:60\" is not a valid time: minute 60 is outside 0-59",
        ),
        (
            "1:5",
            "\"1:5\" is not a valid time: expected HH:MM (24-hour clock)",
        ),
        (
            "0 1 * *",
            "\"0 1 * *\" is not a valid schedule expression: expected 5 fields (minute hour day-of-month month day-of-week) or HH:MM, found 4",
        ),
        (
            "61 1 * * *",
            "\"61 1 * * *\" is not a valid schedule expression: minute field: 61 is outside 0-59",
        ),
        (
            "0 5-2 * * *",
            "\"0 5-2 * * *\" is not a valid schedule expression: hour field \"5-2\": range 5-2 runs backwards",
        ),
        (
            "*/0 * * * *",
            "\"*/0 * * * *\" is not a valid schedule expression: minute field \"*/0\": step must be at least 1",
        ),
        (
            "0 0 * FOO *",
            "\"0 0 * FOO *\" is not a valid schedule expression: month field: \"FOO\" is not a number",
        ),
        (
            "0 0 31 2 *",
            "\"0 0 31 2 *\" is not a valid schedule expression: no month has such a day, so it would never run",
        ),
    ];
    for (text, msg) in cases {
        let err: CronError = CronExpr::parse(text).unwrap_err();
        assert_eq!(err.to_string(), msg);
    }
    // Names, lists, ranges with steps and Sunday as 7 are accepted.
    for ok in [
        "0 1,3 * * MON-FRI",
        "0 */2 1-15/2 jan,jul 7",
        "@daily",
        "@hourly",
        "5/20 * * * *",
    ] {
        CronExpr::parse(ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
    }
    let sunday7 = sched(&["0 12 * * 7"], "UTC");
    assert_eq!(
        sunday7.next_after(ts("2026-12-12T00:00Z")),
        Some(ts("2026-12-13T12:00Z"))
    );
}

#[test]
fn retry_policy_respects_attempts_window_and_next_run() {
    let p = RetryPolicy {
        interval: SignedDuration::from_mins(10),
        window: SignedDuration::from_mins(60),
        max_attempts: 3,
    };
    let s = ts("2026-12-12T01:00Z");
    assert_eq!(
        p.next_retry(s, 1, ts("2026-12-12T01:05Z"), None),
        Some(ts("2026-12-12T01:15Z"))
    );
    assert_eq!(
        p.next_retry(s, 3, ts("2026-12-12T01:05Z"), None),
        None,
        "attempts used up"
    );
    assert_eq!(
        p.next_retry(s, 1, ts("2026-12-12T01:50Z"), None),
        Some(ts("2026-12-12T02:00Z"))
    );
    assert_eq!(
        p.next_retry(s, 1, ts("2026-12-12T01:51Z"), None),
        None,
        "window closed"
    );
    assert_eq!(
        p.next_retry(s, 1, ts("2026-12-12T01:05Z"), Some(ts("2026-12-12T01:15Z"))),
        None,
        "next scheduled run takes over"
    );
}

#[test]
fn missed_run_policy() {
    let s = sched(&["01:00", "03:00"], "UTC");
    let w = SignedDuration::from_hours(2);
    // Down from before 01:00 on day 1 to 04:00 on day 3: 4 runs missed, the latest (03:00)
    // is within 2 h, so it runs and 3 are skipped.
    let m = missed_runs(
        &s,
        Some(ts("2026-12-10T03:00Z")),
        ts("2026-12-12T04:00Z"),
        MissedRunPolicy::RunLatest,
        w,
    );
    assert_eq!(m.run, Some(ts("2026-12-12T03:00Z")));
    assert_eq!(
        m.skipped,
        vec![
            ts("2026-12-11T01:00Z"),
            ts("2026-12-11T03:00Z"),
            ts("2026-12-12T01:00Z")
        ]
    );
    assert!(!m.more_skipped);
    // Outside the window nothing runs; all are skipped.
    let m = missed_runs(
        &s,
        Some(ts("2026-12-10T03:00Z")),
        ts("2026-12-12T05:30Z"),
        MissedRunPolicy::RunLatest,
        w,
    );
    assert_eq!(m.run, None);
    assert_eq!(m.skipped.len(), 4);
    // Skip policy never runs.
    let m = missed_runs(
        &s,
        Some(ts("2026-12-10T03:00Z")),
        ts("2026-12-12T04:00Z"),
        MissedRunPolicy::Skip,
        w,
    );
    assert_eq!((m.run, m.skipped.len()), (None, 4));
    // Nothing missed, and a fresh database misses nothing.
    let m = missed_runs(
        &s,
        Some(ts("2026-12-12T03:00Z")),
        ts("2026-12-12T04:00Z"),
        MissedRunPolicy::RunLatest,
        w,
    );
    assert_eq!(m, Default::default());
    let m = missed_runs(
        &s,
        None,
        ts("2026-12-12T04:00Z"),
        MissedRunPolicy::RunLatest,
        w,
    );
    assert_eq!(m, Default::default());
    // Long outages list at most MISSED_LISTED runs and say there were more.
    let every = sched(&["* * * * *"], "UTC");
    let m = missed_runs(
        &every,
        Some(ts("2026-12-01T00:00Z")),
        ts("2026-12-12T00:00Z"),
        MissedRunPolicy::Skip,
        w,
    );
    assert_eq!(m.skipped.len(), diflux_schedule::MISSED_LISTED);
    assert!(m.more_skipped);
}

#[test]
fn disturbance_decisions() {
    let policy = |action| DisturbancePolicy {
        action,
        threshold_nt: 50.0,
        postpone_step: SignedDuration::from_mins(30),
        postpone_max: SignedDuration::from_hours(2),
    };
    let s = ts("2026-12-12T01:00Z");
    let calm = Some(20.0);
    let storm = Some(120.0);
    assert_eq!(
        decide(&policy(DisturbanceAction::Off), storm, s, s),
        Decision::Run
    );
    assert_eq!(
        decide(&policy(DisturbanceAction::Skip), calm, s, s),
        Decision::Run
    );
    assert_eq!(
        decide(&policy(DisturbanceAction::Skip), Some(50.0), s, s),
        Decision::Run,
        "threshold is inclusive"
    );
    assert_eq!(
        decide(&policy(DisturbanceAction::Skip), None, s, s),
        Decision::Run
    );
    assert_eq!(
        decide(&policy(DisturbanceAction::Skip), storm, s, s),
        Decision::Skip {
            activity_nt: 120.0,
            postponed_too_long: false
        }
    );
    assert_eq!(
        decide(
            &policy(DisturbanceAction::Postpone),
            storm,
            s,
            ts("2026-12-12T02:00Z")
        ),
        Decision::Postpone {
            until: ts("2026-12-12T02:30Z"),
            activity_nt: 120.0
        }
    );
    assert_eq!(
        decide(
            &policy(DisturbanceAction::Postpone),
            storm,
            s,
            ts("2026-12-12T02:31Z")
        ),
        Decision::Skip {
            activity_nt: 120.0,
            postponed_too_long: true
        }
    );
}

#[test]
fn activity_figure_is_largest_component_range() {
    let samples = [
        [20000.0, 10.0, 44000.0],
        [20012.5, 99999.0, 44003.0],
        [19990.0, 12.0, f64::NAN],
        [88888.0, 11.0, 44001.0],
    ];
    assert_eq!(activity_figure(&samples), Some(22.5));
    assert_eq!(activity_figure(&samples[..1]), None);
    assert_eq!(activity_figure(&[]), None);
}

const ZONES: [&str; 5] = [
    "Europe/Berlin",
    "America/Denver",
    "Australia/Lord_Howe",
    "America/Santiago",
    "Pacific/Auckland",
];

proptest! {
    // A brute-force oracle over a few days around `after` agrees with next_after, the result
    // shows the configured wall-clock time (or that time shifted by a gap), and nothing
    // scheduled lies between `after` and the result.
    #[test]
    fn daily_next_after_matches_oracle(
        zone in 0usize..ZONES.len(),
        h in 0i8..24,
        m in 0i8..60,
        secs in 1_577_836_800i64..1_893_456_000i64, // 2020..2030
    ) {
        let zone = ZONES[zone];
        let z = tz(zone);
        let expr = format!("{h:02}:{m:02}");
        let s = sched(&[&expr], zone);
        let after = Timestamp::from_second(secs).unwrap();
        let next = s.next_after(after).unwrap();
        prop_assert!(next > after);
        let d0 = z.to_datetime(after).date();
        let time = jiff::civil::Time::constant(h, m, 0, 0);
        let oracle = (-2..=3i64)
            .filter_map(|k| d0.checked_add(jiff::Span::new().days(k)).ok())
            .filter_map(|d| diflux_schedule::resolve_local(&z, d.to_datetime(time)))
            .filter(|t| *t > after)
            .min()
            .unwrap();
        prop_assert_eq!(next, oracle);
        let wall = z.to_datetime(next);
        let wanted = wall.date().to_datetime(time);
        let gap = wall.duration_since(wanted);
        // Either the exact wall time, or shifted later by a gap (at most 1 h here); a gap may
        // push it past midnight, so compare against the previous day's time too.
        let prev_day = wall.date().yesterday().unwrap().to_datetime(time);
        let ok = gap == SignedDuration::ZERO
            || (gap > SignedDuration::ZERO && gap <= SignedDuration::from_hours(1))
            || wall.duration_since(prev_day) <= SignedDuration::from_hours(1);
        prop_assert!(ok, "{} {} -> wall {}", zone, expr, wall);
        prop_assert_eq!(s.prev_at_or_before(next), Some(next));
        let before = next.checked_sub(SignedDuration::from_nanos(1)).unwrap();
        prop_assert!(s.prev_at_or_before(before).is_none_or(|p| p <= after));
    }

    // Consecutive runs of a daily schedule are 23-25 h apart in every zone with 1 h DST.
    #[test]
    fn daily_runs_are_a_day_apart(
        zone in 0usize..2,
        h in 0i8..24,
        m in 0i8..60,
        secs in 1_577_836_800i64..1_893_456_000i64,
    ) {
        let s = sched(&[&format!("{h:02}:{m:02}")], ZONES[zone]);
        let a = s.next_after(Timestamp::from_second(secs).unwrap()).unwrap();
        let b = s.next_after(a).unwrap();
        let gap = b.duration_since(a);
        prop_assert!(gap >= SignedDuration::from_hours(23) && gap <= SignedDuration::from_hours(25));
    }
}
