//! IAGA-2002: the real one-second files, every error class, truncated files, the codes,
//! the writer's fixed widths and a write → read round trip; the variometer source over a
//! directory of daily files (interpolation, gaps, midnight, freshness, activity).

use crate::common;

use diflux_formats::file_pattern::FilePattern;
use diflux_formats::iaga2002::{self, Header, IagaFile, MANDATORY_LABELS, Sample, Value};
use diflux_formats::variometer::{
    self, GapLimits, Series, Variometer, VariometerConfig, VariometerError,
};
use jiff::Timestamp;
use proptest::prelude::*;
use std::path::PathBuf;

fn t(s: &str) -> Timestamp {
    s.parse().unwrap()
}

#[test]
fn reads_the_magpy_one_second_files() {
    let dir = common::variometer_dir();
    let nxy = iaga2002::read(&dir.join("NXY20150204vsec.sec")).unwrap();
    assert_eq!(nxy.samples.len(), 86400);
    assert_eq!(nxy.elements, ['X', 'Y', 'Z', 'F']);
    assert_eq!(nxy.header.reported(), "XYZF");
    assert_eq!(nxy.header.get("Sensor Orientation"), Some("HDZ"));
    assert_eq!(nxy.header.interval_seconds(), Some(1.0));
    assert_eq!(nxy.header.comments, ["File created by      MagPy 0.9.5"]);
    // The first line is all 99999.00; F is never observed in that file.
    assert_eq!(nxy.samples[0].values, [Value::Missing; 4]);
    assert_eq!(nxy.samples[1].values[0], Value::Number(220.04));
    assert_eq!(nxy.samples[1].values[3], Value::Missing);
    assert!(nxy.truncated.is_none());

    let sxy = iaga2002::read(&dir.join("SXY20200303vsec.sec")).unwrap();
    assert_eq!(sxy.header.iaga_code(), "SXY");
    assert_eq!(sxy.columns[0], "AIAX");
    assert_eq!(sxy.column_of('F'), Some(3));
    // This writer codes missing F as 99999.99: still missing, never a number.
    assert_eq!(sxy.samples[1].values[3], Value::Missing);
    assert_eq!(sxy.samples[0].values[3], Value::Number(37834.46));
    assert_eq!(sxy.samples[10].values[3], Value::Number(37834.85));
}

fn header() -> Header {
    let mut h = common::iaga_header("HEZF");
    h.comments = vec!["test data".into()];
    h
}

fn file(samples: Vec<Sample>) -> IagaFile {
    IagaFile {
        header: header(),
        columns: ["TSTH".into(), "TSTE".into(), "TSTZ".into(), "TSTF".into()],
        elements: ['H', 'E', 'Z', 'F'],
        samples,
        truncated: None,
    }
}

fn sample(at: &str, v: [f64; 4]) -> Sample {
    Sample {
        time: t(at),
        values: v.map(Value::from_file),
    }
}

fn text() -> String {
    iaga2002::write(&file(vec![
        sample("2026-01-01T00:00:00Z", [10.0, -2.5, 33.0, 48000.12]),
        sample("2026-01-01T00:00:01Z", [10.5, 88888.0, 33.5, 99999.0]),
        sample("2026-01-01T00:00:02Z", [11.0, -3.5, 34.0, 48000.5]),
    ]))
    .unwrap()
}

#[test]
fn writer_has_fixed_widths_and_crlf() {
    let s = text();
    assert!(s.ends_with("\r\n"));
    for line in s.split_terminator("\r\n") {
        assert_eq!(line.len(), 70, "{line:?}");
        assert!(!line.contains('\n'));
    }
    let lines: Vec<&str> = s.split_terminator("\r\n").collect();
    assert_eq!(lines[0], format!(" {:<23}{:<45}|", "Format", "IAGA-2002"));
    assert_eq!(
        lines[13],
        "DATE       TIME         DOY     TSTH      TSTE      TSTZ      TSTF   |"
    );
    assert_eq!(
        lines[15],
        "2026-01-01 00:00:01.000 001        10.50  88888.00     33.50  99999.00"
    );
    let back = iaga2002::parse(&s, "w").unwrap();
    assert_eq!(back.samples[1].values[1], Value::NotObserved);
    assert_eq!(back.samples[1].values[3], Value::Missing);
}

#[test]
fn writer_refuses_what_the_format_cannot_hold() {
    let too_big = file(vec![sample("2026-01-01T00:00:00Z", [1e7, 0.0, 0.0, 0.0])]);
    assert!(matches!(
        iaga2002::write(&too_big),
        Err(iaga2002::WriteError::ValueOutOfRange { column: 1, .. })
    ));
    let code_like = file(vec![Sample {
        time: t("2026-01-01T00:00:00Z"),
        values: [
            Value::Number(99999.0),
            Value::Missing,
            Value::Missing,
            Value::Missing,
        ],
    }]);
    assert!(iaga2002::write(&code_like).is_err());
    let order = file(vec![
        sample("2026-01-01T00:00:01Z", [0.0; 4]),
        sample("2026-01-01T00:00:00Z", [0.0; 4]),
    ]);
    assert_eq!(iaga2002::write(&order), Err(iaga2002::WriteError::Order(1)));
    let mut long = file(vec![]);
    long.header.mandatory[2] = "x".repeat(46);
    assert!(matches!(
        iaga2002::write(&long),
        Err(iaga2002::WriteError::HeaderTooLong { .. })
    ));
}

#[test]
fn a_file_being_written_ignores_and_reports_its_cut_last_line() {
    let s = text();
    let cut = &s[..s.len() - 30];
    let f = iaga2002::parse(cut, "today.sec").unwrap();
    assert_eq!(f.samples.len(), 2);
    let tr = f.truncated.unwrap();
    assert_eq!(tr.line, 17);
    assert!(tr.text.starts_with("2026-01-01 00:00:02.000"));
    // Cut right after a complete line: nothing truncated.
    let whole_lines = &s[..s.rfind("2026-01-01 00:00:02").unwrap()];
    let f = iaga2002::parse(whole_lines, "today.sec").unwrap();
    assert_eq!(f.samples.len(), 2);
    assert!(f.truncated.is_none());
    // A complete last line without its line end is data, not a truncation.
    let f = iaga2002::parse(s.trim_end(), "today.sec").unwrap();
    assert_eq!(f.samples.len(), 3);
    assert!(f.truncated.is_none());
}

#[test]
fn lf_only_files_read_like_crlf() {
    let s = text().replace("\r\n", "\n");
    assert_eq!(iaga2002::parse(&s, "x").unwrap().samples.len(), 3);
}

#[test]
fn every_error_names_file_line_and_reason() {
    let good = text();
    let line = |n: usize| {
        good.split_terminator("\r\n")
            .nth(n - 1)
            .unwrap()
            .to_string()
    };
    // Most rules are broken by one replacement in the good text: (from, to, line, reason).
    let edits = [
        (" Station Name", "Station Name ", 3, "start with a space"),
        // The Format line is the first: the message points at it, not at a line 0.
        ("IAGA-2002", "IAGA-2000", 1, "not IAGA-2002"),
        (
            "TSTZ      TSTF",
            "TSTZ      TSTG",
            14,
            "do not match Reported",
        ),
        ("DOY ", "DAY ", 14, "column header"),
        ("00:00:01.000 001", "00:00:01.000 002", 16, "day of year 2"),
        ("00:00:01.000", "00:00:00.000", 16, "not after the previous"),
        ("00:00:01.000", "00:00:61.000", 16, "time"),
        ("2026-01-01 00:00:01", "2026-13-01 00:00:01", 16, "date"),
        ("     10.50", "     1O.50", 16, "value 1"),
        ("     10.50", "       NaN", 16, "not a finite number"),
        ("  88888.00", "          ", 16, "found 6 fields"),
    ];
    let mut cases: Vec<(String, usize, &str)> = vec![
        (
            good.replacen(" Format", " Formt ", 1),
            14,
            "\"Format\" is missing",
        ),
        (good.replace(&line(4), ""), 4, "empty line in the header"),
        (good.replace(&line(5), &line(4)), 5, "appears twice"),
        (
            good.replace(&line(3), &format!("{}  ", line(3))),
            3,
            "72 characters",
        ),
        (
            good.replace(&line(16), &format!("{}\r\n", line(16))),
            17,
            "empty line among",
        ),
        (
            good[..good.find("DATE").unwrap()].to_string(),
            13,
            "no column header",
        ),
    ];
    cases.extend(
        edits
            .into_iter()
            .map(|(from, to, n, reason)| (good.replace(from, to), n, reason)),
    );
    for (text, n, reason) in cases {
        let e = iaga2002::parse(&text, "bad.sec").unwrap_err();
        assert_eq!(e.file, "bad.sec");
        assert_eq!(e.line, n, "{e}");
        assert!(
            e.to_string().contains(reason),
            "expected \"{reason}\" in: {e}"
        );
    }
    let e = iaga2002::read(std::path::Path::new("/nonexistent/x.sec")).unwrap_err();
    assert!(e.to_string().contains("cannot read"), "{e}");
    // The file as a whole is at fault: no line number, least of all 0.
    assert!(e.to_string().starts_with("/nonexistent/x.sec: "), "{e}");
}

#[test]
fn mandatory_labels_are_all_checked() {
    for label in MANDATORY_LABELS {
        let s = text();
        let line = s
            .split_terminator("\r\n")
            .find(|l| l[1..24].trim() == label)
            .unwrap()
            .to_string();
        let e = iaga2002::parse(&s.replace(&format!("{line}\r\n"), ""), "m").unwrap_err();
        assert!(e.reason.contains(label), "{label}: {e}");
    }
}

fn value_strategy() -> impl Strategy<Value = Value> {
    prop_oneof![
        8 => (-999_999i64..9_999_999).prop_map(|c| Value::Number(c as f64 / 100.0))
            .prop_filter("not a code", |v| matches!(Value::from_file(v.to_file()), Value::Number(_))),
        1 => Just(Value::Missing),
        1 => Just(Value::NotObserved),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn write_then_read_round_trips(
        start in 0i64..4_000_000_000,
        steps in proptest::collection::vec(1i64..120, 0..60),
        values in proptest::collection::vec([value_strategy(), value_strategy(), value_strategy(), value_strategy()], 60),
        millis in 0i64..1000,
    ) {
        let mut time = Timestamp::from_millisecond(start * 1000 + millis).unwrap();
        let mut samples = Vec::new();
        for (k, step) in steps.iter().enumerate() {
            samples.push(Sample { time, values: values[k] });
            time = time.checked_add(jiff::SignedDuration::from_secs(*step)).unwrap();
        }
        let f = file(samples);
        let s = iaga2002::write(&f).unwrap();
        for line in s.split_terminator("\r\n") {
            prop_assert_eq!(line.len(), 70);
        }
        let back = iaga2002::parse(&s, "p").unwrap();
        prop_assert_eq!(back, f);
    }
}

// ---- the variometer source ----

fn write_day(dir: &std::path::Path, name: &str, samples: Vec<Sample>) {
    std::fs::write(dir.join(name), iaga2002::write(&file(samples)).unwrap()).unwrap();
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn source(dir: PathBuf, gaps: GapLimits) -> Variometer {
    Variometer::new(VariometerConfig {
        dir,
        pattern: FilePattern::parse("{iaga}%Y%m%dvsec.sec").unwrap(),
        iaga: "TST".into(),
        gaps,
    })
}

#[test]
fn interpolates_linearly_and_across_midnight() {
    let dir = scratch("vario-midnight");
    write_day(
        &dir,
        "tst20251231vsec.sec",
        vec![
            sample("2025-12-31T23:59:58Z", [0.0, 0.0, 0.0, 48000.0]),
            sample("2025-12-31T23:59:59Z", [1.0, 10.0, -1.0, 99999.0]),
        ],
    );
    write_day(
        &dir,
        "tst20260101vsec.sec",
        vec![sample("2026-01-01T00:00:01Z", [3.0, 30.0, -3.0, 48010.0])],
    );
    let mut v = source(dir, GapLimits::default());
    let at = v.vector_at(t("2026-01-01T00:00:00Z")).unwrap();
    assert_eq!(at.elements, ['H', 'E', 'Z']);
    assert_eq!(at.vector, [2.0, 20.0, -2.0]);
    let at = v.vector_at(t("2025-12-31T23:59:58.5Z")).unwrap();
    assert_eq!(at.vector, [0.5, 5.0, -0.5]);
    // F: valid at 23:59:58 and 00:00:01, missing between.
    let f = v.element_at('F', t("2026-01-01T00:00:00Z")).unwrap();
    assert!((f - (48000.0 + 10.0 * 2.0 / 3.0)).abs() < 1e-9);
    assert_eq!(
        v.latest_sample(t("2026-01-01T12:00:00Z"), 2).unwrap(),
        Some(t("2026-01-01T00:00:01Z"))
    );
}

#[test]
fn refuses_to_interpolate_across_a_long_gap() {
    let dir = scratch("vario-gap");
    write_day(
        &dir,
        "tst20260102vsec.sec",
        vec![
            sample("2026-01-02T10:00:00Z", [0.0, 0.0, 0.0, 48000.0]),
            sample("2026-01-02T10:00:01Z", [1.0, 88888.0, 0.0, 48000.0]),
            sample("2026-01-02T10:00:09Z", [1.0, 2.0, 0.0, 48000.0]),
            sample("2026-01-02T10:00:10Z", [1.0, 2.0, 0.0, 48000.0]),
        ],
    );
    let mut v = source(
        dir.clone(),
        GapLimits {
            vector_s: 5.0,
            scalar_s: 30.0,
        },
    );
    // Absent lines 10:00:02-08 and a not-observed E at 10:00:01.
    let e = v.vector_at(t("2026-01-02T10:00:05Z")).unwrap_err();
    assert!(
        matches!(e, VariometerError::Gap { element: 'H', .. }),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("2026-01-02T10:00:01Z") && msg.contains("2026-01-02T10:00:09Z"),
        "{msg}"
    );
    let e = v.vector_at(t("2026-01-02T10:00:00.5Z")).unwrap_err();
    assert!(
        matches!(e, VariometerError::Gap { element: 'E', length_s, .. } if length_s == 9.0),
        "{e}"
    );
    // A longer limit bridges it; the F column has its own.
    let mut wide = source(
        dir,
        GapLimits {
            vector_s: 10.0,
            scalar_s: 30.0,
        },
    );
    let at = wide.vector_at(t("2026-01-02T10:00:05Z")).unwrap();
    assert_eq!(at.vector[0], 1.0);
    assert!((at.vector[1] - 2.0 * 5.0 / 9.0).abs() < 1e-12);
    // Before the first sample of the only file.
    let e = wide.vector_at(t("2026-01-02T09:00:00Z")).unwrap_err();
    assert!(
        matches!(e, VariometerError::NoData { side: "before", .. }),
        "{e}"
    );
    let e = wide.vector_at(t("2026-01-05T09:00:00Z")).unwrap_err();
    assert!(e.to_string().contains("tst20260105vsec.sec"), "{e}");
    let e = wide.element_at('G', t("2026-01-02T10:00:05Z")).unwrap_err();
    assert!(
        matches!(e, VariometerError::NoElement { element: 'G', .. }),
        "{e}"
    );
}

#[test]
fn rereads_a_growing_file_and_reports_freshness() {
    let dir = scratch("vario-growing");
    let mut samples = vec![sample("2026-01-03T00:00:00Z", [0.0, 0.0, 0.0, 48000.0])];
    write_day(&dir, "tst20260103vsec.sec", samples.clone());
    let mut v = source(dir.clone(), GapLimits::default());
    let now = t("2026-01-03T00:05:00Z");
    assert_eq!(
        v.latest_sample(now, 1).unwrap(),
        Some(t("2026-01-03T00:00:00Z"))
    );
    samples.push(sample("2026-01-03T00:00:01Z", [1.0, 1.0, 1.0, 48000.0]));
    samples.push(sample("2026-01-03T00:00:02Z", [2.0, 1.0, 1.0, 99999.0]));
    // Still being written: the last line cut in half.
    let mut text = iaga2002::write(&file(samples)).unwrap();
    text.truncate(text.len() - 20);
    std::fs::write(dir.join("tst20260103vsec.sec"), text).unwrap();
    assert_eq!(
        v.latest_sample(now, 1).unwrap(),
        Some(t("2026-01-03T00:00:01Z"))
    );
    assert_eq!(v.latest_sample(t("2026-01-09T00:00:00Z"), 3).unwrap(), None);
}

#[test]
fn freshness_of_one_element() {
    // A scalar magnetometer's record: F until 10:00:01, then missing; no vector.
    let dir = scratch("vario-element");
    write_day(
        &dir,
        "tst20260104vsec.sec",
        vec![
            sample("2026-01-04T10:00:00Z", [88888.0, 88888.0, 88888.0, 48000.0]),
            sample("2026-01-04T10:00:01Z", [88888.0, 88888.0, 88888.0, 48001.0]),
            sample("2026-01-04T10:00:02Z", [88888.0, 88888.0, 88888.0, 99999.0]),
        ],
    );
    let mut v = source(dir, GapLimits::default());
    let now = t("2026-01-04T10:05:00Z");
    assert_eq!(
        v.latest_element_sample('F', now, 1).unwrap(),
        Some(t("2026-01-04T10:00:01Z"))
    );
    assert_eq!(v.latest_sample(now, 1).unwrap(), None);
    // Yesterday's file is looked at only when asked for.
    let tomorrow = t("2026-01-05T00:10:00Z");
    assert_eq!(v.latest_element_sample('F', tomorrow, 1).unwrap(), None);
    assert_eq!(
        v.latest_element_sample('F', tomorrow, 2).unwrap(),
        Some(t("2026-01-04T10:00:01Z"))
    );
    let e = v.latest_element_sample('G', now, 1).unwrap_err();
    assert!(
        matches!(e, VariometerError::NoElement { element: 'G', .. }),
        "{e}"
    );
}

#[test]
fn activity_over_a_window() {
    let s = Series {
        elements: ['H', 'E', 'Z', 'F'],
        times: vec![0.0, 1.0, 2.0, 3.0, 10.0],
        values: vec![
            [Some(0.0), Some(0.0), Some(0.0), None],
            [Some(2.0), Some(-1.0), Some(0.5), None],
            [Some(1.0), None, Some(0.5), None],
            [Some(1.5), Some(3.0), Some(0.0), None],
            [Some(100.0), Some(0.0), Some(0.0), None],
        ],
    };
    let layout = diflux_formats::columns::layout(&s.elements, None).unwrap();
    let a = variometer::activity(&[&s], &layout, 0.0, 3.0).unwrap();
    assert_eq!(a.range, [2.0, 4.0, 0.5]);
    assert_eq!(a.max_rate_per_s, [2.0, 2.0, 0.5]);
    assert_eq!(a.max_horizontal_rate_per_s, 2.0);
    assert_eq!(a.samples, 3);
    assert!(variometer::activity(&[&s], &layout, 4.0, 9.0).is_none());
}

#[test]
fn activity_and_values_from_the_real_one_second_file() {
    let mut v = Variometer::new(VariometerConfig {
        dir: common::variometer_dir().to_path_buf(),
        pattern: FilePattern::parse("{IAGA}%Y%m%dvsec.sec").unwrap(),
        iaga: "NXY".into(),
        gaps: GapLimits::default(),
    });
    let at = v.vector_at(t("2015-02-04T00:00:01.5Z")).unwrap();
    assert!((at.vector[0] - 220.26).abs() < 1e-9);
    let a = v
        .activity(t("2015-02-04T19:00:00Z"), t("2015-02-04T19:20:00Z"))
        .unwrap();
    assert_eq!(a.samples, 1201);
    assert!(a.max_horizontal_rate_per_s > 0.0 && a.range[0] > 0.0);
    let e = v.element_at('F', t("2015-02-04T19:00:00Z")).unwrap_err();
    assert!(e.to_string().contains("no valid sample"), "{e}");
    assert!(
        v.activity(t("2015-02-04T19:20:00Z"), t("2015-02-04T19:00:00Z"))
            .is_err()
    );
}

#[test]
fn daily_files_are_found_by_their_pattern() {
    let v = Variometer::new(VariometerConfig {
        dir: PathBuf::from("/data"),
        pattern: FilePattern::parse("{IAGA}/%Y/{iaga}%y%j.min").unwrap(),
        iaga: "Wic".into(),
        gaps: GapLimits::default(),
    });
    assert_eq!(
        v.path_for(jiff::civil::date(2026, 3, 7)),
        PathBuf::from("/data/WIC/2026/wic26066.min")
    );
}

#[test]
fn one_minute_hdzf_file() {
    // D in minutes of arc; a definitive one-minute file with a Publication Date line.
    let mut f = file(vec![
        sample(
            "2026-02-01T00:00:00Z",
            [20_950.1, 245.37, 43_020.5, 48_200.3],
        ),
        sample(
            "2026-02-01T00:02:00Z",
            [20_950.4, 245.41, 43_020.2, 88888.0],
        ),
    ]);
    f.header.mandatory[7] = "HDZF".into();
    f.header.mandatory[10] = "1-minute (00:15-01:45)".into();
    f.header.mandatory[11] = "definitive".into();
    f.header.other = vec![("Publication Date".into(), "2027-06-01".into())];
    f.columns = ["TSTH".into(), "TSTD".into(), "TSTZ".into(), "TSTF".into()];
    f.elements = ['H', 'D', 'Z', 'F'];
    let back = iaga2002::parse(&iaga2002::write(&f).unwrap(), "tst20260201dmin.min").unwrap();
    assert_eq!(back, f);
    assert_eq!(back.header.interval_seconds(), Some(60.0));
    assert_eq!(back.header.get("Publication Date"), Some("2027-06-01"));
    assert_eq!(back.column_of('d'), Some(1));
    // The missing minute between the two lines is a gap for the source.
    let s = Series::from_file(&back);
    let e = variometer::interpolate(&[&s], 0, s.times[0] + 60.0, 90.0).unwrap_err();
    assert!(
        matches!(e, VariometerError::Gap { length_s, .. } if length_s == 120.0),
        "{e}"
    );
    assert!(
        (variometer::interpolate(&[&s], 1, s.times[0] + 60.0, 120.0).unwrap() - 245.39).abs()
            < 1e-9
    );
}

/// A day of `n` one-second samples from midnight of 2026-01-02, the values `k + offset`.
fn growing_day(n: usize, offset: f64) -> String {
    let samples = (0..n)
        .map(|k| {
            let at = format!("2026-01-02T00:{:02}:{:02}Z", k / 60, k % 60);
            sample(&at, [k as f64 + offset, 1.0, 2.0, 48_000.0])
        })
        .collect();
    iaga2002::write(&file(samples)).unwrap()
}

#[test]
fn a_days_file_that_grows_is_read_as_a_whole_read_would_read_it() {
    // A logger appends a line a second and flushes its buffer anywhere in a line: each look
    // at the file must give what reading the whole file then gives.
    let dir = scratch("vario-growing");
    let path = dir.join("tst20260102vsec.sec");
    let day = jiff::civil::date(2026, 1, 2);
    let whole = growing_day(200, 0.0);
    let mut v = source(dir, GapLimits::default());
    let mut written = whole.find("2026-01-02 00:00:00").unwrap();
    // The header alone, then pieces of a line, a line, lines, across line ends.
    for step in [
        0,
        1,
        71,
        72,
        73,
        144,
        5,
        300,
        2,
        70,
        1,
        1,
        4000,
        72 * 50,
        10_000,
    ] {
        written = (written + step).min(whole.len());
        std::fs::write(&path, &whole[..written]).unwrap();
        let read = v.day(day).unwrap().unwrap();
        let expected = Series::from_file(&iaga2002::parse(&whole[..written], "x").unwrap());
        assert_eq!(*read, expected, "after {written} bytes");
    }
    assert_eq!(v.day(day).unwrap().unwrap().times.len(), 200);
    // A line appended that does not come after the last one is the error a whole read gives,
    // with its line number.
    let mut bad = whole.clone();
    bad.push_str(&whole[whole.find("2026-01-02 00:00:05").unwrap()..][..72]);
    std::fs::write(&path, &bad).unwrap();
    let e = v.day(day).unwrap_err();
    let full = iaga2002::parse(&bad, "x").unwrap_err();
    assert!(
        matches!(&e, VariometerError::Parse(p) if p.line == full.line && p.line > 200),
        "{e} / {full}"
    );
}

#[test]
fn a_days_file_that_grows_line_by_line_is_held_in_one_block_for_the_day() {
    // Every look at a one-second file finds a line or two more: the samples must not be
    // moved to a larger block again and again, which leaves the old blocks to the allocator.
    let dir = scratch("vario-one-block");
    let path = dir.join("tst20260102vsec.sec");
    let day = jiff::civil::date(2026, 1, 2);
    let whole = growing_day(400, 0.0);
    let mut v = source(dir, GapLimits::default());
    let start = whole.find("2026-01-02 00:00:00").unwrap();
    std::fs::write(&path, &whole[..start + 10 * 72]).unwrap();
    v.day(day).unwrap().unwrap();
    let mut block = None;
    for n in 11..=400 {
        std::fs::write(&path, &whole[..start + n * 72]).unwrap();
        let read = v.day(day).unwrap().unwrap();
        assert_eq!(read.times.len(), n);
        let (at, capacity) = (read.times.as_ptr() as usize, read.times.capacity());
        // Room for the rest of the day at one sample a second, in one block.
        assert!(
            capacity >= 86_400 - 10,
            "capacity {capacity} after {n} samples"
        );
        assert!(
            capacity <= 86_400 + 10,
            "capacity {capacity} after {n} samples"
        );
        assert_eq!(
            *block.get_or_insert(at),
            at,
            "the samples moved after {n} of them"
        );
    }
}

#[test]
fn a_days_file_written_anew_is_read_whole() {
    // The file replaced by one with other values (a logger that rewrote its day) is not
    // taken for the old one with lines appended, even when it is longer.
    let dir = scratch("vario-rewritten");
    let path = dir.join("tst20260102vsec.sec");
    let day = jiff::civil::date(2026, 1, 2);
    let mut v = source(dir, GapLimits::default());
    std::fs::write(&path, growing_day(20, 0.0)).unwrap();
    assert_eq!(v.day(day).unwrap().unwrap().values[19][0], Some(19.0));
    // Lengths differ: a file of the same length and time stamp is taken as unchanged.
    for (n, offset) in [(30, 1000.0), (40, 2000.0), (10, 3000.0)] {
        let text = growing_day(n, offset);
        std::fs::write(&path, &text).unwrap();
        let read = v.day(day).unwrap().unwrap();
        assert_eq!(
            *read,
            Series::from_file(&iaga2002::parse(&text, "x").unwrap())
        );
    }
}

#[test]
fn a_source_read_day_after_day_keeps_only_the_last_few_days_in_memory() {
    // A daemon reads today's file every night for years: what it holds must not grow with
    // the days it has read.
    let dir = scratch("vario-days");
    let days: Vec<String> = (1..=10).map(|d| format!("2026-01-{d:02}")).collect();
    for (k, day) in days.iter().enumerate() {
        write_day(
            &dir,
            &format!("tst{}vsec.sec", day.replace('-', "")),
            vec![sample(
                &format!("{day}T12:00:00Z"),
                [k as f64, 0.0, 0.0, 48_000.0],
            )],
        );
    }
    let mut v = source(dir, GapLimits::default());
    for (k, day) in days.iter().enumerate() {
        let at = v.vector_at(t(&format!("{day}T12:00:00Z"))).unwrap();
        assert_eq!(at.vector[0], k as f64);
        assert!(
            v.cached_days() <= variometer::CACHED_DAYS,
            "{} days in memory after reading {}",
            v.cached_days(),
            k + 1
        );
    }
    assert_eq!(v.cached_days(), variometer::CACHED_DAYS);
    // A day no longer held is read again from its file.
    let at = v.vector_at(t("2026-01-01T12:00:00Z")).unwrap();
    assert_eq!(at.vector[0], 0.0);
    let latest = v.latest_sample(t("2026-01-10T13:00:00Z"), 1).unwrap();
    assert_eq!(latest, Some(t("2026-01-10T12:00:00Z")));
    assert_eq!(v.cached_days(), variometer::CACHED_DAYS);
}

#[test]
fn a_malformed_or_different_daily_file_is_an_error_of_the_source() {
    let dir = scratch("vario-bad");
    write_day(
        &dir,
        "tst20260104vsec.sec",
        vec![sample("2026-01-04T12:00:00Z", [0.0; 4])],
    );
    let mut other = file(vec![sample("2026-01-05T12:00:00Z", [0.0; 4])]);
    other.header.mandatory[7] = "XYZF".into();
    other.columns = ["TSTX".into(), "TSTY".into(), "TSTZ".into(), "TSTF".into()];
    other.elements = ['X', 'Y', 'Z', 'F'];
    std::fs::write(
        dir.join("tst20260105vsec.sec"),
        iaga2002::write(&other).unwrap(),
    )
    .unwrap();
    std::fs::write(dir.join("tst20260106vsec.sec"), "not an IAGA file\n").unwrap();
    let mut v = source(dir, GapLimits::default());
    v.vector_at(t("2026-01-04T12:00:00Z")).unwrap();
    let e = v.vector_at(t("2026-01-05T12:00:00Z")).unwrap_err();
    assert!(matches!(e, VariometerError::ColumnsDiffer { .. }), "{e}");
    let e = v.vector_at(t("2026-01-06T12:00:00Z")).unwrap_err();
    assert!(
        matches!(&e, VariometerError::Parse(p) if p.line == 1 && p.file.ends_with("tst20260106vsec.sec")),
        "{e}"
    );
}

#[test]
fn one_minute_data_bridges_one_lost_minute_and_no_more() {
    let limits = GapLimits::for_interval(60.0);
    assert_eq!((limits.vector_s, limits.scalar_s), (120.0, 120.0));
    assert_eq!(GapLimits::for_interval(1.0), GapLimits::default());
    let dir = scratch("vario-minute");
    let vals = |h: f64| [h, 2.0, 3.0, 48000.0];
    std::fs::write(
        dir.join("tst20260103vmin.min"),
        iaga2002::write(&file(vec![
            sample("2026-01-03T10:00:00Z", vals(0.0)),
            sample("2026-01-03T10:01:00Z", vals(6.0)),
            // 10:02 lost: bridged.
            sample("2026-01-03T10:03:00Z", vals(12.0)),
            // 10:04-10:06 lost: not bridged.
            sample("2026-01-03T10:07:00Z", vals(0.0)),
        ]))
        .unwrap(),
    )
    .unwrap();
    let mut v = Variometer::new(VariometerConfig {
        dir,
        pattern: FilePattern::parse("{iaga}%Y%m%dvmin.min").unwrap(),
        iaga: "TST".into(),
        gaps: limits,
    });
    let at = v.vector_at(t("2026-01-03T10:00:30Z")).unwrap();
    assert!((at.vector[0] - 3.0).abs() < 1e-9, "{:?}", at.vector);
    let at = v.vector_at(t("2026-01-03T10:02:00Z")).unwrap();
    assert!((at.vector[0] - 9.0).abs() < 1e-9, "{:?}", at.vector);
    let e = v.vector_at(t("2026-01-03T10:05:00Z")).unwrap_err();
    assert!(matches!(e, VariometerError::Gap { .. }), "{e}");
}
