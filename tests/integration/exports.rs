//! `difluxd export`, `plot`, `report` and `import-magpy` on a simulated year written through
//! the store's API, and a real MagPy DI file imported beside it.

use crate::helpers::{difluxd, failure, root, runtime, s, scratch, success};
use diflux_formats::blv::{self, CheckOptions};
use diflux_formats::iaga2002::Value;
use diflux_reports::adoption::component_value;
use diflux_reports::synthetic::{self, YearSpec};
use diflux_reports::{DateRange, load_sets};
use diflux_store::Store;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    scratch("exports", name)
}

/// The repository's copy of the MagPy test data (`tests/data/magpy`, sources in its
/// `SOURCE.md`).
fn magpy_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/magpy")
}

/// The NXY one-second variometer file, unzipped once (needs Debian's `unzip`).
fn variometer_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("exports-variometer");
        std::fs::create_dir_all(&out).unwrap();
        let sec = out.join("NXY20150204vsec.sec");
        if !sec.exists() {
            let tmp = out.join(format!("tmp-{}", std::process::id()));
            std::fs::create_dir_all(&tmp).unwrap();
            let status = Command::new("unzip")
                .args(["-o", "-q"])
                .arg(magpy_dir().join("variometer/NXY20150204vsec.zip"))
                .arg("-d")
                .arg(&tmp)
                .status()
                .expect("the tests need Debian's unzip");
            assert!(status.success(), "unzip failed");
            std::fs::rename(tmp.join("NXY20150204vsec.sec"), &sec).unwrap();
            let _ = std::fs::remove_dir_all(&tmp);
        }
        out
    })
}

/// MagPy's example6a DI file (WIC, 2018-08-29).
fn wic_file() -> PathBuf {
    magpy_dir().join("difiles/example6a.txt")
}

/// The directory of MagPy's example5.sec, trimmed, as `wic20180829vsec.sec`.
fn wic_variometer_dir() -> PathBuf {
    magpy_dir().join("variometer")
}

fn nxy_file() -> PathBuf {
    magpy_dir().join("difiles/2015-02-04_19-02-00_2_NXY.txt")
}

/// A simulated year 2026 (TST, HEZ, two sets a night, a few flagged), built once.
pub(crate) fn year_db() -> &'static Path {
    static DB: OnceLock<PathBuf> = OnceLock::new();
    DB.get_or_init(|| {
        let db = tmp("year").join("year.sqlite");
        runtime().block_on(async {
            let store = Store::open(&db).await.unwrap();
            synthetic::write_year(&store, &YearSpec::default(), 0..365)
                .await
                .unwrap();
            store.close().await;
        });
        db
    })
}

#[test]
fn blv_of_a_simulated_year_passes_the_strict_check_and_matches_the_database() {
    let db = year_db();
    let dir = tmp("blv");
    let out = dir.join("TST2026.BLV");
    let config = dir.join("adopt.toml");
    std::fs::write(
        &config,
        "[adopt]\nmethod = \"spline\"\nknot_spacing_days = 45\n\n[[discontinuity]]\n\
         at = \"2026-07-14T10:00:00Z\"\nreason = \"fluxgate replaced\"\n",
    )
    .unwrap();
    let adopt = ["--adopt-config", s(&config)];
    assert_eq!(
        export_blv(db, &[&["--out", s(&out)][..], &adopt[..]].concat()),
        ""
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let file = blv::check(&text, CheckOptions { full_year: true }).unwrap();
    assert_eq!(file.components, blv::Components::Hdzf);
    assert_eq!((file.iaga.as_str(), file.year), ("TST", 2026));
    assert_eq!(file.adopted.len(), 365);
    assert_eq!(file.adopted[194].continuity, blv::Continuity::Discontinuity);
    assert!(
        file.comments
            .join(" ")
            .contains("2026-07-14 (fluxgate replaced)")
    );

    let range = DateRange::parse("2026-01-01", "2026-12-31").unwrap();
    let rt = runtime();
    let rows = rt.block_on(async {
        let store = Store::open_read_only(db).await.unwrap();
        load_sets(&store, &range).await.unwrap().0
    });
    let good: Vec<_> = rows.iter().filter(|r| r.is_good()).collect();
    assert!(good.len() < rows.len(), "some sets are flagged");
    assert_eq!(file.observed.len(), good.len());
    for (line, row) in file.observed.iter().zip(&good) {
        assert_eq!(line.day, row.day_of_year());
        for k in 0..4 {
            let v = component_value(row, k).unwrap();
            assert_eq!(
                line.values[k],
                Value::Number(format!("{v:.2}").parse().unwrap())
            );
        }
    }
    // difluxd's own checker accepts it, warning-free.
    let checked = success(&difluxd(&["check-blv", s(&out)], None));
    assert!(
        checked.ends_with(&format!(
            "TST2026.BLV: IBFV2.00 HDZF TST 2026: {} observed, 365 adopted days, 0 warnings\n",
            good.len()
        )),
        "{checked}"
    );
    // Standard output when no --out is given: the same file.
    assert_eq!(export_blv(db, &adopt), text);
}

/// Runs `difluxd import-magpy FILE --db DB --variometer-dir DIR --iaga CODE` with `extra`
/// arguments.
fn import_magpy(
    file: &Path,
    db: &Path,
    variometer_dir: &str,
    iaga: &str,
    extra: &[&str],
) -> std::process::Output {
    let args = [
        &[
            "import-magpy",
            s(file),
            "--db",
            s(db),
            "--variometer-dir",
            variometer_dir,
            "--iaga",
            iaga,
        ][..],
        extra,
    ]
    .concat();
    difluxd(&args, None)
}

/// Runs `difluxd export --db DB --format FORMAT --from FROM --to TO` with `extra` arguments.
fn export(db: &Path, format: &str, from: &str, to: &str, extra: &[&str]) -> std::process::Output {
    let args = [
        &[
            "export",
            "--db",
            s(db),
            "--format",
            format,
            "--from",
            from,
            "--to",
            to,
        ][..],
        extra,
    ]
    .concat();
    difluxd(&args, None)
}

/// `difluxd export --format blv` of `db` for 2026 with extra arguments; the text.
fn export_blv(db: &Path, extra: &[&str]) -> String {
    success(&export(db, "blv", "2026-01-01", "2026-12-31", extra))
}

#[test]
fn blv_with_one_observed_value_per_day() {
    let db = year_db();
    let rows = runtime().block_on(async {
        let store = Store::open_read_only(db).await.unwrap();
        let range = DateRange::parse("2026-01-01", "2026-12-31").unwrap();
        load_sets(&store, &range).await.unwrap().0
    });
    let good: Vec<_> = rows.iter().filter(|r| r.is_good()).collect();
    for (option, by_mean) in [("daily-mean", true), ("nearest=00:00", false)] {
        let text = export_blv(db, &["--blv-observed", option]);
        let file = blv::check(&text, CheckOptions { full_year: true }).unwrap();
        let days: Vec<u16> = file.observed.iter().map(|o| o.day).collect();
        assert!(
            days.windows(2).all(|w| w[0] < w[1]),
            "{option}: one line a day"
        );
        assert!(file.comments.join(" ").contains("one line per day"));
        for line in &file.observed {
            let sets: Vec<_> = good
                .iter()
                .filter(|r| r.day_of_year() == line.day)
                .collect();
            let expected = if by_mean {
                sets.iter()
                    .map(|r| component_value(r, 0).unwrap())
                    .sum::<f64>()
                    / sets.len() as f64
            } else {
                // The year's nights have their sets after midnight: the first is nearest.
                component_value(sets[0], 0).unwrap()
            };
            let Value::Number(n0) = line.values[0] else {
                panic!("N0 of day {}", line.day)
            };
            assert!((n0 - expected).abs() <= 0.005, "{option} day {}", line.day);
        }
        assert_eq!(
            file.observed.len(),
            good.iter()
                .map(|r| r.day_of_year())
                .collect::<std::collections::BTreeSet<_>>()
                .len()
        );
    }
    let e = failure(&export(
        db,
        "blv",
        "2026-01-01",
        "2026-12-31",
        &["--blv-observed", "nearest=25:00"],
    ));
    assert!(
        e.contains("not every-set, daily-mean or nearest=HH:MM"),
        "{e}"
    );
}

#[test]
fn a_discontinuity_after_the_last_set_leaves_no_empty_adopted_segment() {
    let dir = tmp("empty-segment");
    let db = dir.join("short.sqlite");
    runtime().block_on(async {
        let store = Store::open(&db).await.unwrap();
        // Sets on days 1-300 only.
        synthetic::write_year(&store, &YearSpec::default(), 0..300)
            .await
            .unwrap();
        store.close().await;
    });
    let config = dir.join("adopt.toml");
    std::fs::write(
        &config,
        "[[discontinuity]]\nat = \"2026-11-16\"\nreason = \"fluxgate replaced\"\n",
    )
    .unwrap();
    let text = export_blv(&db, &["--adopt-config", s(&config)]);
    let checked = blv::check_all(&text, CheckOptions::default());
    assert!(checked.is_ok(), "{:?}", checked.problems);
    let file = checked.file.unwrap();
    // Day 320 (2026-11-16) opens a segment without sets: left out, and said so.
    assert_eq!(file.adopted.last().unwrap().day, 319);
    assert!(
        file.comments
            .join(" ")
            .contains("Adopted baselines of days 320-365 left out")
    );
    // The only remark: the year is not complete.
    assert_eq!(checked.problems.len(), 1, "{:?}", checked.problems);
    assert!(checked.problems[0].message.contains("319 of the 365 days"));
}

#[test]
fn check_blv_reports_every_fault_of_magpys_example7() {
    let out = difluxd(&["check-blv", s(&magpy_dir().join("example7.blv"))], None);
    assert!(!out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("example7.blv:30:1: error: day 45 comes after day 50 (line 29)"),
        "{text}"
    );
    assert!(
        text.contains(
            "example7.blv:575:1: error: the line after the second \"*\" must be \"Comments:\""
        ),
        "{text}"
    );
    assert!(
        text.contains("example7.blv: 2 errors, 0 warnings"),
        "{text}"
    );
    let e = String::from_utf8(out.stderr).unwrap();
    assert!(e.contains("1 of 1 files do not follow IBFV2.00"), "{e}");
    let ok = success(&difluxd(
        &["check-blv", s(&magpy_dir().join("example7-corrected.blv"))],
        None,
    ));
    assert!(
        ok.contains("IBFV2.00 DIF_ DOU 2020: 205 observed, 366 adopted days, 0 warnings"),
        "{ok}"
    );
}

#[test]
fn csv_and_json_hold_every_set() {
    let db = year_db();
    let csv = success(&export(db, "csv", "2026-02-01", "2026-02-28", &[]));
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 28 * 2);
    assert!(lines[0].starts_with("observation_id,instrument,station,set_id"));
    for col in [
        "D_deg",
        "S0_nT",
        "delta_H_nT",
        "epsilon_Z_nT",
        "residual_rms_nT",
        "flags",
    ] {
        assert!(lines[0].split(',').any(|c| c == col), "{col}");
    }
    let json = success(&export(db, "json", "2026-02-01", "2026-02-28", &[]));
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    let sets = doc["sets"].as_array().unwrap();
    assert_eq!(sets.len(), 56);
    assert!(
        sets.iter()
            .all(|s| s["method"] == "exact" && s["instrument"] == "automatic")
    );
    // Night index 55 (2026-02-25) is flagged in the simulated year.
    assert!(
        sets.iter()
            .any(|s| s["good"] == false && s["flags"][0]["code"] == "residual_rms")
    );
}

#[test]
fn plot_has_every_panel_and_series() {
    let db = year_db();
    let out = tmp("plot").join("year.svg");
    success(&difluxd(&["plot", "--db", s(db), "--out", s(&out)], None));
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"));
    for id in [
        "panel-N0",
        "panel-D0",
        "panel-Z0",
        "panel-F0",
        "panel-health",
        "N0-observed",
        "N0-flagged",
        "N0-adopted",
        "D0-observed",
        "Z0-adopted",
        "health-s0",
        "health-delta-h",
        "health-eps-z",
    ] {
        assert!(svg.contains(&format!("id=\"{id}\"")), "{id}");
    }
    assert!(svg.contains("TST baselines, 2026-01-01 to 2026-12-31"));
    assert!(!svg.contains("id=\"diff-"));
}

#[test]
fn report_prints_every_reading_of_the_night() {
    let db = year_db();
    let text = success(&difluxd(
        &["report", "--db", s(db), "--night", "2026-05-02"],
        None,
    ));
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| {
            let mut w = l.split_whitespace();
            let (p, t) = (w.next().unwrap_or(""), w.next().unwrap_or(""));
            p.len() == 2
                && (p.starts_with('D') || p.starts_with('I'))
                && t.len() == 12
                && t.as_bytes()[2] == b':'
        })
        .collect();
    assert_eq!(rows.len(), 16, "{text}");
    for l in &rows {
        // time, φ, β, S, std, n, dips, tilts, variometer, scalar
        assert!(l.split_whitespace().count() >= 15, "{l}");
    }
    for needle in [
        "Observation",
        "instrument automatic",
        "Set 1",
        "Set 2",
        "D [deg]",
        "S0 [nT]",
        "exact (diflux-model 0.1.0)",
        "first-order",
        "quality",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }
}

#[test]
fn a_manual_di_file_imports_and_shows_beside_the_automatic_series() {
    let dir = tmp("manual");
    // The manual set's baselines, to simulate an automatic year around them.
    // MagPy's example6a (WIC, 2018-08-29) with its example5.sec, whose columns are E H Z F.
    let mut vario =
        diflux_formats::variometer::Variometer::new(diflux_formats::variometer::VariometerConfig {
            dir: wic_variometer_dir(),
            pattern: diflux_formats::file_pattern::FilePattern::parse("{iaga}%Y%m%dvsec.sec")
                .unwrap(),
            iaga: "WIC".into(),
            gaps: Default::default(),
        });
    let m = diflux_reports::manual::read(
        &wic_file(),
        &mut vario,
        &Default::default(),
        "WIC",
        jiff::Timestamp::now(),
    )
    .unwrap();
    let manual_baseline = m.exact.baseline.unwrap().params();
    let db = dir.join("wic.sqlite");
    let spec = YearSpec {
        year: 2018,
        station: "WIC".into(),
        baseline: [
            manual_baseline[0] + 0.8,
            manual_baseline[1],
            manual_baseline[2] - 0.5,
        ],
        // Day 241 would be a flagged night of the default spec: none here, and no drift.
        flag_every: 0,
        drift_nt: [0.0, 0.0],
        ..YearSpec::default()
    };
    runtime().block_on(async {
        let store = Store::open(&db).await.unwrap();
        // 2018-07-20 to 2018-09-17 around the manual set of 2018-08-29 (day 241).
        synthetic::write_year(&store, &spec, 200..260)
            .await
            .unwrap();
        store.close().await;
    });

    // Imports the WIC file into `db` (default variometer file names); the printed result.
    let file = wic_file();
    let wic_dir = wic_variometer_dir();
    let import = |db: &Path, extra: &[&str]| -> serde_json::Value {
        serde_json::from_str(&success(&import_magpy(
            &file,
            db,
            s(&wic_dir),
            "WIC",
            extra,
        )))
        .unwrap()
    };
    // A copy without the import, for the strict limits below.
    let db2 = dir.join("wic-strict.sqlite");
    std::fs::copy(&db, &db2).unwrap();
    let doc = import(&db, &[]);
    let imported = &doc["imported"][0];
    assert_eq!(imported["instrument"], "manual");
    assert_eq!(imported["method"], "exact");
    // MagPy 2.0.2's D 4.34346° and I 64.37046° for this file refer to its first reading;
    // ours to the mean time: within 0.01°.
    let d = imported["D_deg"].as_f64().unwrap();
    let i = imported["I_deg"].as_f64().unwrap();
    assert!((d - 4.3435).abs() < 0.01, "D {d}");
    assert!((i - 64.3705).abs() < 0.01, "I {i}");
    // The scale-value reading measured the fluxgate scale value, and it is stored.
    assert_eq!(
        imported["fluxgate_scale"]["scale_readings"], 1,
        "{imported}"
    );
    let k = imported["fluxgate_scale"]["value"].as_f64().unwrap();
    assert!((k - 1.0).abs() < 0.01 && k != 1.0, "{k}");

    let json = success(&export(&db, "json", "2018-07-01", "2018-09-30", &[]));
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    let sets = doc["sets"].as_array().unwrap();
    assert_eq!(sets.len(), 60 * 2 + 1);
    let manual: Vec<_> = sets
        .iter()
        .filter(|s| s["instrument"] == "manual")
        .collect();
    assert_eq!(manual.len(), 1);
    assert_eq!(manual[0]["station"], "WIC");
    assert!((manual[0]["N0_nT"].as_f64().unwrap() - manual_baseline[0]).abs() < 1e-6);

    // The BLV lists the automatic sets only; the manual one is compared, not fitted.
    let blv_text = success(&export(&db, "blv", "2018-07-01", "2018-09-30", &[]));
    let file = blv::check(&blv_text, CheckOptions::default()).unwrap();
    assert_eq!(
        file.observed.len(),
        sets.iter()
            .filter(|s| s["instrument"] == "automatic" && s["good"] == true)
            .count()
    );

    let svg_path = dir.join("wic.svg");
    success(&difluxd(
        &[
            "plot",
            "--db",
            s(&db),
            "--out",
            s(&svg_path),
            "--from",
            "2018-07-01",
            "--to",
            "2018-09-30",
        ],
        None,
    ));
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    for id in [
        "N0-manual",
        "D0-manual",
        "Z0-manual",
        "panel-diff-nT",
        "panel-diff-arcsec",
        "diff-nT-N0",
        "diff-nT-Z0",
        "diff-arcsec-D0",
        "N0-observed",
    ] {
        assert!(svg.contains(&format!("id=\"{id}\"")), "{id}");
    }
    assert!(svg.contains("Automatic minus manual DI"));

    let report = success(&difluxd(
        &["report", "--db", s(&db), "--night", "2018-08-29"],
        None,
    ));
    assert!(report.contains("instrument manual"), "{report}");
    assert!(
        report.contains("Automatic minus manual baselines"),
        "{report}"
    );
    assert!(report.contains("MarkUp"), "{report}");
    // The simulated series sits 0.8 nT above the manual N0 and 0.5 nT below its Z0, plus
    // its seasonal term and 0.3 nT noise.
    let diff: Vec<f64> = report
        .lines()
        .find(|l| l.trim_start().starts_with("manual ") && l.contains("2018-08-29T07:"))
        .unwrap()
        .split_whitespace()
        .skip(3)
        .take(3)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((diff[0] - 0.8).abs() < 1.5, "dN0 {diff:?}");
    assert!((diff[2] + 0.5).abs() < 1.5, "dZ0 {diff:?}");
    // Within the default 5 nT of the automatic nights before it: not flagged.
    assert_eq!(
        imported["quality_flags"],
        serde_json::json!([]),
        "{imported}"
    );

    // With the station's own [quality] limits (here 0.1 nT for a baseline jump) the same
    // file is judged against the automatic nights before it, and the flag is stored.
    let strict = dir.join("strict.toml");
    let config = std::fs::read_to_string(root().join("config/simulated.toml")).unwrap();
    std::fs::write(
        &strict,
        config.replace("max_baseline_jump_nt = 5.0", "max_baseline_jump_nt = 0.1"),
    )
    .unwrap();
    let doc = import(&db2, &["--config", s(&strict)]);
    let flags = doc["imported"][0]["quality_flags"].as_array().unwrap();
    assert!(
        flags.iter().any(|f| f["code"] == "baseline_jump"),
        "{flags:?}"
    );
    let json = success(&export(&db2, "json", "2018-08-29", "2018-08-29", &[]));
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    let manual: Vec<_> = doc["sets"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["instrument"] == "manual")
        .collect();
    assert_eq!(manual.len(), 1);
    let manual = manual[0];
    assert!(
        manual["flags"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f["code"] == "baseline_jump"),
        "{manual}"
    );

    // The same content again, under another name: said, and not stored twice.
    let copy = dir.join("copy-of-wic.txt");
    std::fs::copy(wic_file(), &copy).unwrap();
    let out = import_magpy(&copy, &db2, s(&wic_dir), "WIC", &[]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let doc: serde_json::Value = serde_json::from_str(&success(&out)).unwrap();
    assert_eq!(doc["imported"], serde_json::json!([]), "{doc}");
    assert_eq!(
        doc["already_imported"][0]["first_imported_from"],
        wic_file().display().to_string()
    );
    assert!(
        stderr.contains("already imported (the same content, from")
            && stderr.contains("not stored again"),
        "{stderr}"
    );
    let json = success(&export(&db2, "json", "2018-08-29", "2018-08-29", &[]));
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(
        doc["sets"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["instrument"] == "manual")
            .count(),
        1
    );
}

#[test]
fn errors_are_clear() {
    let db = year_db();
    let missing = tmp("errors").join("none.sqlite");
    let e = failure(&export(&missing, "csv", "2026-01-01", "2026-01-31", &[]));
    assert!(
        e.contains("does not exist") && e.contains("none.sqlite"),
        "{e}"
    );
    assert!(!missing.exists(), "a missing database is not created");
    // The variometer files' names use the configuration's one pattern syntax.
    let manual_db = tmp("errors").join("manual.sqlite");
    let e = failure(&import_magpy(
        &nxy_file(),
        &manual_db,
        s(variometer_dir()),
        "NXY",
        &["--pattern", "{IAGA}{yyyymmdd}vsec.sec"],
    ));
    assert!(
        e.contains("--pattern") && e.contains("braces are only allowed in {iaga} and {IAGA}"),
        "{e}"
    );
    assert!(!manual_db.exists(), "nothing is stored");
    let e = failure(&export(db, "csv", "2026-02-30", "2026-03-31", &[]));
    assert!(e.contains("bad date \"2026-02-30\""), "{e}");
    let e = failure(&export(db, "blv", "2030-01-01", "2030-12-31", &[]));
    assert!(
        e.contains("no complete observation with an exact result from 2030-01-01 to 2030-12-31"),
        "{e}"
    );
    let e = failure(&export(db, "blv", "2026-01-01", "2025-12-31", &[]));
    assert!(e.contains("reversed"), "{e}");
    let e = failure(&difluxd(
        &["report", "--db", s(db), "--night", "2027-01-01"],
        None,
    ));
    assert!(e.contains("no observation started on 2027-01-01"), "{e}");
    let e = failure(&difluxd(
        &["report", "--db", s(db), "--night", "01/02/2026"],
        None,
    ));
    assert!(e.contains("bad date"), "{e}");
    let e = failure(&difluxd(&["plot", "--db", s(db), "--out", "x.png"], None));
    assert!(e.contains("SVG"), "{e}");
    let bad_config = tmp("errors-config").join("adopt.toml");
    std::fs::write(&bad_config, "[adopt]\ndegre = 2\n").unwrap();
    let e = failure(&export(
        db,
        "blv",
        "2026-01-01",
        "2026-12-31",
        &["--adopt-config", s(&bad_config)],
    ));
    assert!(e.contains("adopt.toml") && e.contains("degre"), "{e}");
    let e = failure(&import_magpy(
        &nxy_file(),
        &missing,
        "/nonexistent",
        "NXY",
        &[],
    ));
    assert!(
        e.contains("variometer directory /nonexistent does not exist"),
        "{e}"
    );
    let e = failure(&import_magpy(
        &nxy_file(),
        &missing,
        s(variometer_dir()),
        "NXY",
        &[],
    ));
    // The default pattern names lower-case files; the message names the file it looked for.
    assert!(e.contains("nxy20150204vsec.sec"), "{e}");
    assert!(!missing.exists(), "a failed import stores nothing");
}

#[test]
fn boundary_dates_and_the_database_as_output_are_answered_rightly() {
    let db = year_db();
    // The last days there are: the range still holds the year, not nothing from 1970.
    for to in ["9999-12-30", "9999-12-31"] {
        let csv = success(&export(db, "csv", "2026-01-01", to, &[]));
        assert!(csv.lines().count() > 365, "to {to}: {csv}");
    }
    // A reversed range is refused by reprocess as by export.
    let config = root().join("config/simulated.toml");
    let e = failure(&difluxd(
        &[
            "reprocess",
            "--config",
            s(&config),
            "--db",
            s(db),
            "--from",
            "2026-02-01",
            "--to",
            "2026-01-01",
        ],
        None,
    ));
    assert!(e.contains("reversed"), "{e}");
    // --out naming the database, by its name or through a link, is refused and leaves it whole.
    let dir = tmp("out-over-db");
    let copy = dir.join("copy.sqlite");
    std::fs::copy(db, &copy).unwrap();
    let link = dir.join("export.csv");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&copy, &link).unwrap();
    let before = std::fs::read(&copy).unwrap();
    let january_to =
        |out: &Path| export(&copy, "csv", "2026-01-01", "2026-01-31", &["--out", s(out)]);
    for out in [&copy, &link, &dir.join("copy.sqlite-wal")] {
        let e = failure(&january_to(out));
        assert!(e.contains("is the database"), "{}: {e}", out.display());
    }
    assert!(
        std::fs::read(&copy).unwrap() == before,
        "the database changed"
    );
    // Another path gets the export, and no temporary file is left beside it.
    let out = dir.join("january.csv");
    success(&january_to(&out));
    assert!(std::fs::read_to_string(&out).unwrap().lines().count() > 31);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp") || n.ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
