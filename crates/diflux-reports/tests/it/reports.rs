//! A simulated year in a temporary database: the BLV passes the strict checker and carries
//! the database's values, CSV and JSON hold every set, the SVG every panel and series, and
//! the night report every reading.

use diflux_formats::blv::{self, CheckOptions};
use diflux_formats::iaga2002::Value;
use diflux_reports::adoption::component_value;
use diflux_reports::synthetic::{self, YearSpec};
use diflux_reports::{AdoptFile, DateRange, adopt, export, load_sets, plot, report};
use diflux_store::Store;

async fn year_db(spec: &YearSpec) -> (tempfile::TempDir, Store) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("year.sqlite")).await.unwrap();
    let days = u32::from(blv::days_in_year(spec.year));
    let n = synthetic::write_year(&store, spec, 0..days).await.unwrap();
    assert_eq!(n, days as usize * spec.sets_per_night as usize);
    (dir, store)
}

fn round2(v: f64) -> f64 {
    format!("{v:.2}").parse().unwrap()
}

#[tokio::test]
async fn a_year_exports_plots_and_reports() {
    let spec = YearSpec::default();
    let (_dir, store) = year_db(&spec).await;
    let range = DateRange::parse("2026-01-01", "2026-12-31").unwrap();
    let (rows, observations) = load_sets(&store, &range).await.unwrap();
    assert_eq!(observations, 365);
    assert_eq!(rows.len(), 730);
    let flagged = rows.iter().filter(|r| !r.is_good()).count();
    assert_eq!(
        flagged,
        2 * (0..365)
            .filter(|d| synthetic::is_flagged(&spec, *d))
            .count()
    );
    assert!(flagged >= 18, "{flagged}");

    let config = AdoptFile::parse(
        "[adopt]\nmethod = \"spline\"\nknot_spacing_days = 60\n\n[[discontinuity]]\n\
         at = \"2026-07-14\"\nreason = \"fluxgate replaced\"\n",
        "test.toml",
    )
    .unwrap();
    let a = adopt(&rows, &config).unwrap();
    assert_eq!(a.components.len(), 4);
    for c in &a.components {
        let fit = c.fit.as_ref().unwrap();
        assert_eq!(fit.segments.len(), 2);
        let flagged_in_fit: usize = fit.segments.iter().map(|s| s.flagged).sum();
        assert_eq!(flagged_in_fit, flagged, "{}", c.component.id);
    }
    // The fit follows the truth within the noise.
    let n0 = a.components[0].fit.as_ref().unwrap();
    let t = diflux_model::time::unix_seconds(synthetic::night_start(&spec, 100));
    let truth = synthetic::true_baseline(&spec, 100.0 / 365.0);
    assert!((n0.value_at(t).unwrap() - truth[0]).abs() < 0.3);

    // BLV: strict full-year check, values from the database.
    let text = export::blv(&rows, &a, &range, &Default::default()).unwrap();
    let file = blv::check(&text, CheckOptions { full_year: true }).unwrap();
    assert_eq!(file.iaga, "TST");
    assert_eq!(file.year, 2026);
    assert_eq!(file.components, blv::Components::Hdzf);
    assert_eq!(file.adopted.len(), 365);
    let good: Vec<_> = rows.iter().filter(|r| r.is_good()).collect();
    assert_eq!(file.observed.len(), good.len());
    for (line, row) in file.observed.iter().zip(&good) {
        for k in 0..4 {
            assert_eq!(
                line.values[k],
                Value::Number(round2(component_value(row, k).unwrap())),
                "set {} component {k}",
                row.set_id
            );
        }
    }
    let mut delta_f = Vec::new();
    for day in &file.adopted {
        let noon = diflux_adopt::calendar::unix_from_doy(2026, f64::from(day.day) + 0.5);
        for k in 0..4 {
            assert_eq!(
                day.values[k],
                Value::Number(round2(a.value_at(k, noon).unwrap())),
                "day {} component {k}",
                day.day
            );
        }
        // ΔF recovers the scalar baseline the readings were made with (about −1.2 nT);
        // a day whose sets are all flagged has none.
        if synthetic::is_flagged(&spec, u32::from(day.day) - 1) {
            assert_eq!(day.delta_f, Value::Missing, "day {}", day.day);
        } else {
            let Value::Number(df) = day.delta_f else {
                panic!("day {} without ΔF", day.day)
            };
            // Each day's sets scatter by their repeatability (0.3 nT in N0 and Z0).
            assert!((df + 1.2).abs() < 1.5, "day {} ΔF {df}", day.day);
            delta_f.push(df);
        }
        let d = if day.day == 195 {
            blv::Continuity::Discontinuity
        } else {
            blv::Continuity::Continuous
        };
        assert_eq!(day.continuity, d, "day {}", day.day);
    }
    let mean_delta_f = delta_f.iter().sum::<f64>() / delta_f.len() as f64;
    assert!((mean_delta_f + 1.2).abs() < 0.1, "mean ΔF {mean_delta_f}");
    let comments = file.comments.join(" ");
    assert!(comments.contains("spline"), "{comments}");
    assert!(
        comments.contains("2026-07-14 (fluxgate replaced)"),
        "{comments}"
    );
    assert!(
        comments.contains(&format!("{} flagged sets not listed", flagged)),
        "{comments}"
    );

    // CSV and JSON: every set, every column.
    let csv = export::csv(&rows);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 731);
    assert_eq!(lines[0], export::COLUMNS.join(","));
    for (line, row) in lines[1..].iter().zip(&rows) {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), export::COLUMNS.len(), "{line}");
        assert_eq!(fields[3], row.set_id.to_string());
        assert_eq!(fields[8], "exact");
        assert_eq!(fields[38], row.is_good().to_string());
        if !row.is_good() {
            assert_eq!(fields[39], "residual_rms:bad");
        }
    }
    let json: serde_json::Value = serde_json::from_str(&export::json(&rows, &range)).unwrap();
    let sets = json["sets"].as_array().unwrap();
    assert_eq!(sets.len(), 730);
    for (j, row) in sets.iter().zip(&rows) {
        for c in export::COLUMNS {
            assert!(j.get(*c).is_some(), "{c} missing");
        }
        assert_eq!(j["set_id"], row.set_id);
        // serde_json's default parser may be one unit in the last place off.
        let s0 = j["S0_nT"].as_f64().unwrap();
        assert!((s0 - row.result.s0_nt.unwrap()).abs() < 1e-12, "{s0}");
    }

    // The plot: every panel and series, parsed as XML.
    let svg = plot::svg(&rows, &a, &range).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let ids: Vec<&str> = doc
        .descendants()
        .filter_map(|n| n.attribute("id"))
        .collect();
    for id in [
        "panel-N0",
        "panel-D0",
        "panel-Z0",
        "panel-F0",
        "panel-health",
        "N0-observed",
        "N0-flagged",
        "N0-adopted",
        "D0-adopted",
        "Z0-flagged",
        "health-s0",
        "health-delta-h",
        "health-eps-z",
    ] {
        assert!(ids.contains(&id), "{id} not in {ids:?}");
    }
    assert!(
        !ids.iter().any(|i| i.starts_with("diff-")),
        "no manual sets, no difference panel"
    );

    // The night report: every reading of every set.
    let day = jiff::civil::date(2026, 3, 14);
    let text = report::night(&store, day).await.unwrap();
    let obs = report::load_night(&store, day).await.unwrap();
    assert_eq!(obs.len(), 1);
    for set in &obs[0].record.sets {
        for r in &set.readings {
            let line = text
                .lines()
                .find(|l| {
                    l.trim_start().starts_with(&r.position)
                        && l.contains(&r.started_at.strftime("%H:%M:%S%.3f").to_string())
                })
                .unwrap_or_else(|| panic!("reading {} not in\n{text}", r.position));
            assert!(
                line.contains(&format!("{:.2}", r.scalar_f_nt.unwrap())),
                "{line}"
            );
        }
        assert!(text.contains(&format!("Set {} (id {})", set.set_index + 1, set.id)));
    }
    assert!(text.contains("exact (diflux-model 0.1.0)"));
    assert!(text.contains("first-order (diflux-model 0.1.0)"));
    let e = report::night(&store, jiff::civil::date(2027, 1, 1))
        .await
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("no observation started on 2027-01-01"),
        "{e}"
    );
}

#[tokio::test]
async fn flagged_sets_are_reported_and_ranges_checked() {
    let spec = YearSpec {
        flag_every: 5,
        ..YearSpec::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("part.sqlite")).await.unwrap();
    synthetic::write_year(&store, &spec, 0..40).await.unwrap();
    let night = jiff::civil::date(2026, 1, 3); // day index 2: flagged
    let text = report::night(&store, night).await.unwrap();
    assert!(text.contains("BAD"), "{text}");
    assert!(text.contains("flag [exact bad] residual_rms"), "{text}");

    let range = DateRange::parse("2026-01-01", "2026-02-28").unwrap();
    let (rows, _) = load_sets(&store, &range).await.unwrap();
    let a = adopt(&rows, &AdoptFile::default()).unwrap();
    // A partial year writes the range's days only; the strict full-year check refuses it.
    let text = export::blv(&rows, &a, &range, &Default::default()).unwrap();
    let file = blv::check(&text, CheckOptions::default()).unwrap();
    assert_eq!(file.adopted.len(), 59);
    assert!(blv::check(&text, CheckOptions { full_year: true }).is_err());
    // Days after the last set: the line is held (the default extrapolation), ΔF missing.
    assert_eq!(file.adopted[50].delta_f, Value::Missing);
    let several = DateRange::parse("2025-12-01", "2026-01-31").unwrap();
    let e = export::blv(&rows, &a, &several, &Default::default()).unwrap_err();
    assert!(e.to_string().contains("one year"), "{e}");
    let bad = AdoptFile::parse("[adopt]\nmethod = \"cubic\"\n", "bad.toml").unwrap_err();
    assert!(bad.to_string().contains("bad.toml"), "{bad}");
    let bad = AdoptFile::parse("[[discontinuity]]\nat = \"soon\"\n", "d.toml").unwrap_err();
    assert!(bad.to_string().contains("discontinuity 1"), "{bad}");
}

#[tokio::test]
async fn an_xyz_series_writes_xyzf_in_nanotesla() {
    let spec = YearSpec {
        orientation: diflux_store::VarOrientation::Xyz,
        baseline: [20_870.0, -75.0, 43_210.0],
        sets_per_night: 1,
        ..YearSpec::default()
    };
    let (_dir, store) = year_db(&spec).await;
    let range = DateRange::parse("2026-01-01", "2026-12-31").unwrap();
    let (rows, _) = load_sets(&store, &range).await.unwrap();
    let a = adopt(&rows, &AdoptFile::default()).unwrap();
    let file = blv::check(
        &export::blv(&rows, &a, &range, &Default::default()).unwrap(),
        CheckOptions { full_year: true },
    )
    .unwrap();
    assert_eq!(file.components, blv::Components::Xyzf);
    let good: Vec<_> = rows.iter().filter(|r| r.is_good()).collect();
    assert_eq!(file.observed.len(), good.len());
    for (line, row) in file.observed.iter().zip(&good) {
        let diflux_store::Baselines::Xyz { y_nt, .. } = row.result.baselines else {
            panic!("not XYZ")
        };
        // Y0 in nT as stored, not converted to an angle.
        assert_eq!(line.values[1], Value::Number(round2(y_nt)));
    }
    let svg = plot::svg(&rows, &a, &range).unwrap();
    for id in [
        "panel-X0",
        "panel-Y0",
        "panel-Z0",
        "X0-adopted",
        "Y0-observed",
    ] {
        assert!(svg.contains(&format!("id=\"{id}\"")), "{id}");
    }
}
