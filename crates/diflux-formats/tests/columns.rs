//! Variometer columns by their letters, in any order: the layout rule, the override that must
//! agree, H D Z with D in minutes of arc, and the variometer source reading such files (MagPy's
//! `example5.sec` with `E H Z F` among them).

mod common;

use diflux_formats::columns::{self, Layout, LayoutError};
use diflux_formats::file_pattern::FilePattern;
use diflux_formats::iaga2002::{self, IagaFile, Sample, Value};
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig, VariometerError};
use diflux_model::Orientation::{Hez, Xyz};
use jiff::Timestamp;
use std::path::{Path, PathBuf};

fn letters(s: &str) -> [char; 4] {
    let v: Vec<char> = s.chars().collect();
    [v[0], v[1], v[2], v[3]]
}

#[test]
fn every_order_of_the_letters_names_its_orientation() {
    let cases: [(&str, diflux_model::Orientation, [usize; 3], bool); 8] = [
        ("HEZF", Hez, [0, 1, 2], false),
        ("EHZF", Hez, [1, 0, 2], false),
        ("ZEHF", Hez, [2, 1, 0], false),
        ("HDZF", Hez, [0, 1, 2], true),
        ("DHZF", Hez, [1, 0, 2], true),
        ("XYZF", Xyz, [0, 1, 2], false),
        ("YXZG", Xyz, [1, 0, 2], false),
        ("FZYX", Xyz, [3, 2, 1], false),
    ];
    for (l, o, c, d) in cases {
        let got = columns::layout(&letters(l), None).unwrap();
        assert_eq!(
            got,
            Layout {
                orientation: o,
                columns: c,
                declination: d
            },
            "{l}"
        );
        // An override that agrees changes nothing.
        assert_eq!(columns::layout(&letters(l), Some(o)).unwrap(), got, "{l}");
    }
}

#[test]
fn an_override_that_contradicts_the_letters_is_refused_naming_both() {
    let e = columns::layout(&letters("EHZF"), Some(Xyz)).unwrap_err();
    assert_eq!(
        e,
        LayoutError::Contradicts {
            letters: "E H Z F".into(),
            named: "HEZ",
            given: "XYZ"
        }
    );
    assert!(
        e.to_string()
            .contains("columns E H Z F name an HEZ variometer, but the orientation given is XYZ")
    );
    let e = columns::layout(&letters("XYZF"), Some(Hez)).unwrap_err();
    assert!(e.to_string().contains("name an XYZ variometer"), "{e}");
    let e = columns::layout(&letters("HDZF"), Some(Xyz)).unwrap_err();
    assert!(e.to_string().contains("name an HEZ variometer"), "{e}");
}

#[test]
fn letters_that_name_nothing_need_the_override() {
    let e = columns::layout(&letters("UVZF"), None).unwrap_err();
    assert!(
        e.to_string()
            .contains("columns U V Z F name no variometer orientation"),
        "{e}"
    );
    let l = columns::layout(&letters("UVZF"), Some(Hez)).unwrap();
    assert_eq!((l.orientation, l.columns), (Hez, [0, 1, 2]));
    // The scalar column is skipped wherever it is.
    let l = columns::layout(&letters("F123"), Some(Xyz)).unwrap();
    assert_eq!(l.columns, [1, 2, 3]);
}

#[test]
fn d_in_minutes_of_arc_becomes_e_in_nt() {
    let l = columns::layout(&letters("HDZF"), None).unwrap();
    // H 20 000 nT at D = 60′ (1°): h = H cos 1°, e = H sin 1°.
    let v = l.vector([20_000.0, 60.0, 43_000.0]);
    assert!((v[0] - 20_000.0 * 1f64.to_radians().cos()).abs() < 1e-9);
    assert!((v[1] - 20_000.0 * 1f64.to_radians().sin()).abs() < 1e-9);
    assert_eq!(v[2], 43_000.0);
    assert!((v[1] - 349.05).abs() < 0.01, "e {}", v[1]);
}

fn t(s: &str) -> Timestamp {
    s.parse().unwrap()
}

/// Writes a day of TST with columns named by `reported`, values in that order.
fn day(dir: &Path, reported: &str, rows: &[(&str, [f64; 4])]) {
    let l = letters(reported);
    let file = IagaFile {
        header: common::iaga_header(reported),
        columns: l.map(|c| format!("TST{c}")),
        elements: l,
        samples: rows
            .iter()
            .map(|(at, v)| Sample {
                time: t(at),
                values: v.map(Value::from_file),
            })
            .collect(),
        truncated: None,
    };
    std::fs::write(
        dir.join("tst20260301vsec.sec"),
        iaga2002::write(&file).unwrap(),
    )
    .unwrap();
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("columns")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn source(dir: PathBuf) -> Variometer {
    Variometer::new(VariometerConfig {
        dir,
        pattern: FilePattern::parse("{iaga}%Y%m%dvsec.sec").unwrap(),
        iaga: "TST".into(),
        gaps: GapLimits::default(),
    })
}

#[test]
fn the_source_reads_the_components_by_their_letters() {
    let rows = [
        ("2026-03-01T00:00:00Z", [0.0, 0.0, 0.0, 0.0]),
        ("2026-03-01T00:00:01Z", [0.0, 0.0, 0.0, 0.0]),
    ];
    let at = t("2026-03-01T00:00:00Z");
    // The same field (h 21 000, e 30, z 43 000, F 48 000) in three layouts.
    for (reported, values) in [
        ("HEZF", [21_000.0, 30.0, 43_000.0, 48_000.0]),
        ("EHZF", [30.0, 21_000.0, 43_000.0, 48_000.0]),
        ("ZFEH", [43_000.0, 48_000.0, 30.0, 21_000.0]),
    ] {
        let dir = scratch(reported);
        day(&dir, reported, &rows.map(|(a, _)| (a, values)));
        let v = source(dir.clone()).vector_at(at).unwrap();
        assert_eq!(v.orientation, Hez, "{reported}");
        assert_eq!(v.elements, ['H', 'E', 'Z'], "{reported}");
        assert_eq!(v.vector, [21_000.0, 30.0, 43_000.0], "{reported}");
        assert_eq!(source(dir).element_at('F', at).unwrap(), 48_000.0);
    }
    // H D Z: D in minutes of arc turned into e.
    let dir = scratch("DHZF");
    day(
        &dir,
        "DHZF",
        &rows.map(|(a, _)| (a, [60.0, 20_000.0, 43_000.0, 48_000.0])),
    );
    let v = source(dir.clone()).vector_at(at).unwrap();
    assert_eq!(v.elements, ['H', 'D', 'Z']);
    assert!((v.vector[1] - 20_000.0 * 1f64.to_radians().sin()).abs() < 1e-9);
    // The activity is in nT for D too: D moves 1′ in one second, about 5.8 nT of e.
    day(
        &dir,
        "DHZF",
        &[
            ("2026-03-01T00:00:00Z", [0.0, 20_000.0, 43_000.0, 48_000.0]),
            ("2026-03-01T00:00:01Z", [1.0, 20_000.0, 43_000.0, 48_000.0]),
        ],
    );
    let a = source(dir.clone())
        .activity(at, t("2026-03-01T00:00:01Z"))
        .unwrap();
    assert!((a.max_rate_per_s[1] - 5.818).abs() < 0.01, "{a:?}");
    // A configured orientation that contradicts the letters names both and the file.
    let e = source(dir.clone())
        .with_orientation(Xyz)
        .vector_at(at)
        .unwrap_err();
    assert!(matches!(e, VariometerError::Layout { .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains("tst20260301vsec.sec"), "{text}");
    assert!(
        text.contains("columns D H Z F name an HEZ variometer, but the orientation given is XYZ"),
        "{text}"
    );
    assert!(
        source(dir)
            .with_orientation(Xyz)
            .latest_sample(t("2026-03-01T12:00:00Z"), 1)
            .is_err()
    );
}

#[test]
fn magpys_example5_with_e_h_z_f_columns() {
    let dir = common::magpy_dir().join("variometer");
    let mut v = Variometer::new(VariometerConfig {
        dir: dir.clone(),
        pattern: FilePattern::parse("{iaga}%Y%m%dvsec.sec").unwrap(),
        iaga: "WIC".into(),
        gaps: GapLimits::default(),
    })
    .with_orientation(Hez);
    // 2018-08-29 07:00:00.000 241 36.06 21011.99 43859.46 48626.39 (E H Z F).
    let x = v.vector_at(t("2018-08-29T07:00:00Z")).unwrap();
    assert_eq!(x.elements, ['H', 'E', 'Z']);
    assert_eq!(x.vector, [21011.99, 36.06, 43859.46]);
    assert_eq!(
        v.element_at('F', t("2018-08-29T07:00:00Z")).unwrap(),
        48626.39
    );
    let a = v
        .activity(t("2018-08-29T07:40:00Z"), t("2018-08-29T08:05:00Z"))
        .unwrap();
    // The ranges of the WICH and WICE columns over the window (2.79 and 4.11 nT).
    assert_eq!(a.samples, 1501);
    assert!((a.range[0] - 2.79).abs() < 1e-6, "{a:?}");
    assert!((a.range[1] - 4.11).abs() < 1e-6, "{a:?}");
}
