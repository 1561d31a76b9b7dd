//! IBFV2.00: a year of baselines written and checked strictly, values read back exactly, and
//! every class of malformed file refused with its line.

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
        (good.trim_end().to_string(), 0, "end with CR LF"),
        (good.replacen("\r\n", "\n", 3), 1, "bare LF"),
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
            "trailing spaces",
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
            set(1, "  3  20912.46    -12.84 -43021.72      1.55"),
            2,
            "day of year",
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
            "before the previous",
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
        (
            set(star + 2, first_adopted),
            star + 3,
            "not after the previous",
        ),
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
        (
            set(lines.len() - 1, &"y".repeat(54)),
            lines.len(),
            "54 characters",
        ),
        (
            good.replace("Comments:\r\n", "Comments:\r\n\u{e9}\r\n"),
            0,
            "ASCII",
        ),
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
