//! The metrics and the page of a synthetic station whose last night was flagged bad: the
//! baselines come from the good night before, the flags of the last observation are counted
//! and shown.

use diflux_reports::synthetic::{YearSpec, is_flagged, write_year};
use diflux_store::{Baselines, Store};
use diflux_web::{DeviceLink, Monitor, StationInfo, SyncBacklog, metrics, page};

/// The samples of `text` whose name and labels start with `prefix`, as (line, value).
fn samples<'a>(text: &'a str, prefix: &str) -> Vec<(&'a str, f64)> {
    text.lines()
        .filter(|l| l.starts_with(prefix))
        .map(|l| {
            let (name, value) = l.rsplit_once(' ').unwrap();
            (name, value.parse().unwrap())
        })
        .collect()
}

fn one(text: &str, prefix: &str) -> f64 {
    let found = samples(text, prefix);
    assert_eq!(found.len(), 1, "{prefix}: {found:?}\n{text}");
    found[0].1
}

#[tokio::test]
async fn a_flagged_last_night_keeps_the_good_baselines_and_counts_its_flags() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("year.sqlite")).await.unwrap();
    let spec = YearSpec::default();
    // Nights 0 to 18: night 18 is the first flagged one.
    assert!(is_flagged(&spec, 18) && (0..18).all(|d| !is_flagged(&spec, d)));
    write_year(&store, &spec, 0..19).await.unwrap();
    let backlog = SyncBacklog::default();
    let monitor = Monitor::new(
        store.clone(),
        StationInfo {
            code: "TST".into(),
            name: "Test".into(),
            version: "9.9.9".into(),
        },
        vec![DeviceLink {
            name: "fluxgate".into(),
            link: "/dev/ttyX".into(),
        }],
        backlog.clone(),
    );
    let status = monitor.status().await.unwrap();
    let text = metrics::render(&status);

    // The good sets, oldest first, from the store itself.
    let last = store.last_observation().await.unwrap().unwrap();
    let mut good = Vec::new();
    for o in store
        .observations_between(jiff::Timestamp::UNIX_EPOCH, last.started_at)
        .await
        .unwrap()
    {
        for set in store.sets(o.id).await.unwrap() {
            let r = set
                .results
                .iter()
                .rev()
                .find(|r| r.result.method == "exact")
                .unwrap();
            assert!(r.result.is_good());
            good.push(r.result.clone());
        }
    }
    let (newest, before) = (&good[good.len() - 1], &good[good.len() - 2]);
    let Baselines::Hez { h_nt, d_rad, .. } = newest.baselines else {
        panic!("HEZ");
    };
    let Baselines::Hez { h_nt: h0, .. } = before.baselines else {
        panic!("HEZ");
    };
    let n0 = one(
        &text,
        "diflux_baseline_nanotesla{station=\"TST\",component=\"N0\"}",
    );
    assert_eq!(n0, h_nt);
    let change = one(
        &text,
        "diflux_baseline_change_nanotesla{station=\"TST\",component=\"N0\"}",
    );
    assert!((change - (h_nt - h0)).abs() < 1e-9, "{change}");
    let d0 = one(
        &text,
        "diflux_baseline_degrees{station=\"TST\",component=\"D0\"}",
    );
    assert!((d0 - d_rad.to_degrees()).abs() < 1e-12, "{d0}");
    assert_eq!(
        one(&text, "diflux_fluxgate_offset_nanotesla{"),
        newest.s0_nt.unwrap()
    );
    let bad = one(
        &text,
        "diflux_last_observation_flags{station=\"TST\",severity=\"bad\"}",
    );
    assert!(bad >= 2.0, "both sets of the last night are flagged: {bad}");
    assert_eq!(
        one(
            &text,
            "diflux_last_observation_status{station=\"TST\",status=\"complete\"}"
        ),
        1.0
    );
    // Every night's observation ended complete.
    let complete = store
        .observation_keys()
        .await
        .unwrap()
        .iter()
        .filter(|k| k.status == diflux_store::Status::Complete)
        .count();
    assert_eq!(complete, 19);
    for (status, n) in [("complete", 19.0), ("aborted", 0.0), ("failed", 0.0)] {
        let name = format!("diflux_observations_total{{station=\"TST\",status=\"{status}\"}}");
        assert_eq!(one(&text, &name), n, "{status}");
    }
    assert!(
        text.contains("# TYPE diflux_observations_total counter"),
        "{text}"
    );
    // No daemon ever ran on this database, and no sync reported yet.
    assert!(samples(&text, "diflux_daemon_state").is_empty(), "{text}");
    assert!(
        samples(&text, "diflux_sync_backlog_observations").is_empty(),
        "{text}"
    );
    assert_eq!(
        one(&text, "diflux_info{station=\"TST\",version=\"9.9.9\"}"),
        1.0
    );

    backlog.set(7);
    let status = monitor.status().await.unwrap();
    let text = metrics::render(&status);
    assert_eq!(one(&text, "diflux_sync_backlog_observations{"), 7.0);

    let html = page::render(&status);
    assert!(html.contains("Test (TST)"), "{html}");
    assert!(html.contains("<tr class=\"bad\">"), "{html}");
    assert!(html.contains("(bad)</span>"), "{html}");
    assert!(html.contains("7 observations"), "{html}");
    let plot = &html[html.find("<div id=\"plot\">").expect("the plot")..];
    assert!(plot.starts_with("<div id=\"plot\"><svg"), "{plot}");
    assert!(
        html.contains("Baselines, 2026-01-01 to 2026-01-19"),
        "{html}"
    );
}
