//! IBFV2.00: a year of baselines written and checked, values read back exactly, every class
//! of malformed file refused with its line and column (all at once), what the format allows
//! accepted, and MagPy's example7.blv with its faults and corrected.

mod common;

use diflux_formats::blv::{
    self, Adopted, BlvError, BlvFile, CheckOptions, Components, Continuity, Observed,
};
use diflux_formats::iaga2002::Value;

fn year_file() -> BlvFile {
    // A simulated year: a measurement every third night, an instrument change on day 200.
    let mut observed = Vec::new();
    let mut adopted = Vec::new();
    for day in 1..=365u16 {
        let x = f64::from(day);
        let jump = if day >= 200 { 3.25 } else { 0.0 };
        let base = [
            20_912.4 + 0.01 * x + jump,
            -12.85 + 0.002 * x,
            -43_021.7 - 0.004 * x,
            1.55,
        ];
        if day % 3 == 0 {
            // Measurement scatter: a few hundredths, deterministic.
            let n = f64::from((day * 7) % 11);
            let mut v = base.map(|b| Value::Number(((b * 100.0f64).round() + n) / 100.0));
            if day == 99 {
                v[3] = Value::Missing;
            }
            if day == 150 {
                v[3] = Value::NotObserved;
            }
            observed.push(Observed { day, values: v });
        }
        adopted.push(Adopted {
            day,
            values: base.map(|b| Value::Number((b * 100.0f64).round() / 100.0)),
            delta_f: if day == 42 {
                Value::Missing
            } else {
                Value::Number(-0.37)
            },
            continuity: if day == 200 {
                Continuity::Discontinuity
            } else {
                Continuity::Continuous
            },
        });
    }
    let comments = blv::wrap_comment(
        "Adopted baseline: robust quadratic fit per segment, segments split at the \
         variometer change of day 200; sets flagged by the quality checks rejected. \
         Scatter of the fit: 0.3 nT (H, Z), 2.1 arcsec (D).",
    );
    BlvFile {
        components: Components::Hdzf,
        nominal_h_nt: 20_912,
        nominal_f_nt: 48_031,
        iaga: "TST".into(),
        year: 2026,
        observed,
        adopted,
        comments,
    }
}

#[test]
fn a_year_passes_the_strict_check_and_reads_back_exactly() {
    let f = year_file();
    let text = blv::write(&f).unwrap();
    let back = blv::check(&text, CheckOptions { full_year: true }).unwrap();
    assert_eq!(back, f);
    let lines: Vec<&str> = text.split_terminator("\r\n").collect();
    assert_eq!(lines[0], "HDZF 20912 48031 TST 2026");
    assert_eq!(lines[1], "003  20912.53    -12.74 -43021.61      1.65");
    assert_eq!(lines[1].len(), 43);
    let star = lines.iter().position(|l| *l == "*").unwrap();
    assert_eq!(star, 1 + f.observed.len());
    assert_eq!(
        lines[star + 1],
        "001  20912.41    -12.85 -43021.70      1.55   -0.37 c"
    );
    assert_eq!(
        lines[star + 42],
        "042  20912.82    -12.77 -43021.87      1.55  999.00 c"
    );
    assert!(lines[star + 200].ends_with(" d"));
    let l099 = lines.iter().find(|l| l.starts_with("099 ")).unwrap();
    assert!(l099.ends_with(" 99999.00"), "{l099}");
    let l150 = lines.iter().find(|l| l.starts_with("150 ")).unwrap();
    assert!(l150.ends_with(" 88888.00"), "{l150}");
    let comments = star + 1 + 365 + 1;
    assert_eq!(lines[comments], "Comments:");
    assert!(
        lines[comments + 1..]
            .iter()
            .all(|l| l.len() <= 53 && !l.is_empty())
    );
    assert!(
        lines[comments + 1..]
            .join(" ")
            .contains("robust quadratic fit")
    );
}

#[test]
fn components_follow_the_variometer() {
    assert_eq!(
        Components::for_orientation(diflux_model::Orientation::Hez),
        Components::Hdzf
    );
    assert_eq!(
        Components::for_orientation(diflux_model::Orientation::Xyz),
        Components::Xyzf
    );
    let mut f = year_file();
    f.components = Components::Xyzf;
    let text = blv::write(&f).unwrap();
    assert!(text.starts_with("XYZF "));
    assert_eq!(
        blv::check(&text, CheckOptions::default())
            .unwrap()
            .components,
        Components::Xyzf
    );
}

#[test]
fn the_writer_refuses_what_the_format_cannot_hold() {
    let mut f = year_file();
    f.observed[0].values[0] = Value::Number(1_234_567.0);
    assert!(matches!(
        blv::write(&f),
        Err(BlvError::Field { format: "F9.2", .. })
    ));
    let mut f = year_file();
    f.adopted[0].delta_f = Value::Number(12345.0);
    assert!(matches!(
        blv::write(&f),
        Err(BlvError::Field { format: "F7.2", .. })
    ));
    let mut f = year_file();
    f.observed[0].values[1] = Value::Number(99999.0);
    assert!(blv::write(&f).is_err(), "a value equal to the missing code");
    let mut f = year_file();
    f.adopted[5].day = 5;
    assert!(matches!(
        blv::write(&f),
        Err(BlvError::Day {
            section: "adopted",
            index: 5,
            ..
        })
    ));
    let mut f = year_file();
    f.observed[0].day = 366;
    assert!(matches!(
        blv::write(&f),
        Err(BlvError::Day {
            section: "observed",
            ..
        })
    ));
    let mut f = year_file();
    f.comments.clear();
    assert!(matches!(blv::write(&f), Err(BlvError::Comment { .. })));
    let mut f = year_file();
    f.comments.push("x".repeat(54));
    assert!(matches!(blv::write(&f), Err(BlvError::Comment { .. })));
    let mut f = year_file();
    f.iaga = "TOOLONG".into();
    assert!(matches!(blv::write(&f), Err(BlvError::Header(_))));
    let mut f = year_file();
    f.nominal_f_nt = 123_456;
    assert!(matches!(blv::write(&f), Err(BlvError::Header(_))));
}

#[test]
fn wraps_comments_at_53() {
    let lines = blv::wrap_comment(&"word ".repeat(40));
    assert!(lines.iter().all(|l| l.len() <= 53));
    assert_eq!(lines.join(" "), "word ".repeat(40).trim());
}

#[test]
fn the_checker_refuses_each_malformed_file_with_its_line() {
    let good = blv::write(&year_file()).unwrap();
    let lines: Vec<&str> = good.split_terminator("\r\n").collect();
    let star = lines.iter().position(|l| *l == "*").unwrap();
    let set = |k: usize, new: &str| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l[k] = new.to_string();
        l.join("\r\n") + "\r\n"
    };
    let drop = |k: usize| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l.remove(k);
        l.join("\r\n") + "\r\n"
    };
    let first_adopted = lines[star + 1];
    let cases: Vec<(String, usize, &str)> = vec![
        (good.replacen("\r\n", "\r\r\n", 1), 1, "bare CR"),
        (set(0, "HDZ 20912 48031 TST 2026"), 1, "24 characters"),
        (set(0, "HDZX 20912 48031 TST 2026"), 1, "components"),
        (set(0, "HDZF 2091x 48031 TST 2026"), 1, "nominal H"),
        (set(0, "HDZF 20912 48031 tst 2026"), 1, "IAGA code"),
        (set(0, "HDZF 20912 48031 TST 20x6"), 1, "year"),
        (
            set(1, "003  20912.46    -12.84 -43021.72     1.55"),
            2,
            "42 characters",
        ),
        (
            set(1, "003  20912.46    -12.84 -43021.72      1.5 "),
            2,
            "F9.2",
        ),
        (
            set(1, "003  20912.46    -12.84 -43021.72     1.555"),
            2,
            "F9.2",
        ),
        (
            set(1, "003  20912.46    -12.84 -43021.72,     1.55"),
            2,
            "separated",
        ),
        (
            set(1, " x3  20912.46    -12.84 -43021.72      1.55"),
            2,
            "day of the year",
        ),
        (
            set(1, "367  20912.46    -12.84 -43021.72      1.55"),
            2,
            "not a day of 2026",
        ),
        (set(2, &lines[1].replace("003", "000")), 3, "not a day"),
        (
            set(2, &lines[1].replace("003", "002")),
            3,
            "comes after day 3 (line 2)",
        ),
        (
            set(star + 1, &first_adopted.replace(" c", " x")),
            star + 2,
            "continuity flag",
        ),
        (
            set(star + 1, &first_adopted.replace("  -0.37", "  -0.3 7")),
            star + 2,
            "characters",
        ),
        (
            set(star + 1, &first_adopted.replace("  -0.37", "   -.37")),
            star + 2,
            "F7.2",
        ),
        (set(star + 2, first_adopted), star + 3, "is not after day 1"),
        (drop(star + 100), 0, "first missing: day 100"),
        (set(star, "**"), star + 1, "observed line is 2 characters"),
        (
            lines[..star].join("\r\n") + "\r\n",
            0,
            "no \"*\" line after the observed",
        ),
        (
            lines[..star + 366].join("\r\n") + "\r\n",
            0,
            "no \"*\" line after the adopted",
        ),
        (
            set(star + 366, "+"),
            star + 367,
            "adopted line is 1 characters",
        ),
        (set(star + 367, "Comment:"), star + 368, "\"Comments:\""),
        (set(1, "\u{e9}"), 2, "ASCII"),
    ];
    for (text, line, reason) in cases {
        let e = blv::check(&text, CheckOptions { full_year: true }).unwrap_err();
        if line > 0 {
            assert_eq!(e.line, line, "{e}");
        }
        assert!(
            e.to_string().contains(reason),
            "expected \"{reason}\" in: {e}"
        );
    }
    // Comments that are empty.
    let bare = good[..good.find("Comments:").unwrap()].to_string() + "Comments:\r\n";
    assert!(
        blv::check(&bare, CheckOptions::default())
            .unwrap_err()
            .to_string()
            .contains("how the adopted")
    );
}

#[test]
fn observed_lines_from_reduced_baselines() {
    let hez = diflux_model::Baseline::Hez {
        n0: 20_912.46,
        d0: (-12.84f64 / 60.0).to_radians(),
        z0: -43_021.72,
    };
    let o = Observed::from_baseline(3, &hez, Some(1.65));
    assert_eq!(o.values[0], Value::Number(20_912.46));
    assert!(
        (o.values[1].number().unwrap() - -12.84).abs() < 1e-9,
        "D0 in minutes"
    );
    assert_eq!(o.values[3], Value::Number(1.65));
    let xyz = diflux_model::Baseline::Xyz {
        x0: 1.0,
        y0: 2.0,
        z0: 3.0,
    };
    let o = Observed::from_baseline(4, &xyz, None);
    assert_eq!(o.values[1], Value::Number(2.0));
    assert_eq!(o.values[3], Value::NotObserved);
}

fn problems(text: &str) -> Vec<String> {
    blv::check_all(text, CheckOptions::default())
        .problems
        .iter()
        .map(|p| p.to_string())
        .collect()
}

#[test]
fn what_the_format_allows_is_accepted_and_what_it_recommends_is_a_warning() {
    let good = blv::write(&year_file()).unwrap();
    assert_eq!(problems(&good), Vec::<String>::new());
    // LF line ends, space-filled days, no line end on the last line: the same contents.
    let lf = good.replace("\r\n", "\n");
    let spaced = lf.replace("\n003 ", "\n  3 ").replace("\n042 ", "\n 42 ");
    let back = blv::check(&spaced, CheckOptions { full_year: true }).unwrap();
    assert_eq!(back, year_file());
    let cut = spaced.trim_end_matches('\n');
    let p = problems(cut);
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(
        p[0].contains("warning: the last line has no line end"),
        "{p:?}"
    );
    // A long comment, mixed line ends, a missing day: warnings, the file passes.
    let text = good.replacen("\r\n", "\n", 2).replace(
        "Comments:\r\n",
        &format!("Comments:\r\n{}\r\n", "y".repeat(54)),
    );
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let without_day_100: String = lines
        .iter()
        .filter(|l| !l.starts_with("100 ") || l.len() < 50)
        .copied()
        .collect();
    let checked = blv::check_all(&without_day_100, CheckOptions::default());
    assert!(checked.is_ok(), "{:?}", checked.problems);
    let w: Vec<String> = checked.problems.iter().map(|p| p.to_string()).collect();
    assert_eq!(w.len(), 3, "{w:?}");
    assert!(
        w[0].starts_with("1:1: warning: line ends are mixed"),
        "{w:?}"
    );
    assert!(
        w[1].contains("warning: adopted baselines for 364 of the 365 days"),
        "{w:?}"
    );
    assert!(
        w[2].contains(":54: warning: comment is 54 characters"),
        "{w:?}"
    );
    assert!(blv::check(&without_day_100, CheckOptions { full_year: true }).is_err());
}

#[test]
fn every_problem_is_reported_at_once_with_line_and_column() {
    let good = blv::write(&year_file()).unwrap();
    let lines: Vec<&str> = good.split_terminator("\r\n").collect();
    let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    l[0] = "HDZF 20912 48031 tst 2026".into();
    // Line 3 (day 6) becomes day 2 with a letter in its first field.
    l[2] = format!("002  2x{}", &l[2][7..]);
    let star = lines.iter().position(|x| *x == "*").unwrap();
    l[star + 5] = l[star + 5].replace(" c", " x");
    let comments = l.iter().position(|x| x == "Comments:").unwrap();
    l.remove(comments);
    let text = l.join("\r\n") + "\r\n";
    let p = problems(&text);
    println!("{p:#?}");
    assert_eq!(p.len(), 5, "{p:?}");
    assert!(p[0].starts_with("1:18: error: IAGA code \"tst\""), "{p:?}");
    assert!(
        p[1].starts_with("3:1: error: day 2 comes after day 3 (line 2)"),
        "{p:?}"
    );
    assert!(p[2].starts_with("3:5: error: field 1"), "{p:?}");
    assert!(
        p[3].starts_with(&format!("{}:52: error: continuity flag", star + 6)),
        "{p:?}"
    );
    assert!(
        p[4].starts_with(&format!(
            "{}:1: error: the line after the second \"*\" must be \"Comments:\"",
            comments + 1
        )),
        "{p:?}"
    );
}

fn magpy_file(name: &str) -> String {
    std::fs::read_to_string(common::magpy_dir().join(name)).unwrap()
}

#[test]
fn magpys_example7_its_faults_and_its_corrected_copy() {
    let p = problems(&magpy_file("example7.blv"));
    println!("{p:#?}");
    assert_eq!(
        p,
        [
            "30:1: error: day 45 comes after day 50 (line 29): observed baselines are in order \
             of day",
            "575:1: error: the line after the second \"*\" must be \"Comments:\"",
        ]
    );
    let corrected = blv::check_all(
        &magpy_file("example7-corrected.blv"),
        CheckOptions::default(),
    );
    assert_eq!(corrected.problems, []);
    let f = corrected.file.unwrap();
    assert_eq!(f.components, Components::Dif);
    assert_eq!((f.iaga.as_str(), f.year), ("DOU", 2020));
    assert_eq!((f.nominal_h_nt, f.nominal_f_nt), (20173, 48762));
    assert_eq!(f.adopted.len(), 366);
    assert_eq!(f.observed.len(), 205);
    assert_eq!(f.observed[0].day, 6);
    assert_eq!(f.observed[0].values[0], Value::Number(112.08));
    assert_eq!(f.comments.len(), 8);
}

#[test]
fn an_adopted_segment_without_values_is_a_warning() {
    let mut f = year_file();
    for a in f.adopted.iter_mut().filter(|a| a.day >= 300) {
        a.values = [Value::Missing; 4];
        a.delta_f = Value::Missing;
        a.continuity = Continuity::Continuous;
    }
    f.adopted[299].continuity = Continuity::Discontinuity;
    let p = problems(&blv::write(&f).unwrap());
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(
        p[0].contains("warning: adopted days 300-365 are a segment without any value"),
        "{p:?}"
    );
}

#[test]
fn a_value_that_rounds_to_zero_is_never_written_negative() {
    let mut f = year_file();
    f.adopted[0].delta_f = Value::Number(-0.004);
    f.adopted[0].values[3] = Value::Number(-0.001);
    let text = blv::write(&f).unwrap();
    let line = text
        .lines()
        .skip_while(|l| *l != "*")
        .nth(1)
        .unwrap()
        .to_string();
    assert!(line.ends_with("      0.00    0.00 c"), "{line}");
    assert!(!text.contains("-0.00"), "{text}");
}
