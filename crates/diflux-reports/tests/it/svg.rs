//! The SVG's structure: every panel, series, axis and point is there, and nothing more.

use diflux_adopt::calendar::unix_from_doy;
use diflux_adopt::{AdoptConfig, Discontinuity, Observation, fit};
use diflux_reports::plot::{
    BaselinePlot, ComponentSeries, DifferenceSeries, Event, HealthSeries, Layout, ObservedPoint,
    PlotError, PointStatus, render_figure,
};
use roxmltree::{Document, Node};

const YEAR: i32 = 2026;

fn t(doy: f64) -> f64 {
    unix_from_doy(YEAR, doy)
}

fn points(
    status: PointStatus,
    days: impl Iterator<Item = u32>,
    value: impl Fn(f64) -> f64,
) -> Vec<ObservedPoint> {
    days.map(|d| {
        let doy = f64::from(d) + 0.9;
        ObservedPoint {
            time: t(doy),
            value: value(doy),
            status,
        }
    })
    .collect()
}

/// A year with known numbers of points of every kind.
fn sample() -> BaselinePlot {
    let mut n0 = points(PointStatus::Used, 1..=300, |d| 20_950.0 + 0.01 * d);
    n0.extend(points(PointStatus::Rejected, [40, 90].into_iter(), |_| {
        20_955.0
    }));
    n0.extend(points(
        PointStatus::Flagged,
        [10, 20, 30].into_iter(),
        |_| 20_948.0,
    ));
    // Far off scale: must still be drawn (as an arrow at the edge) and counted.
    n0.extend(points(PointStatus::Flagged, [50].into_iter(), |_| 30_000.0));
    // Outside the time axis: must not be drawn.
    n0.push(ObservedPoint {
        time: t(-5.0),
        value: 20_950.0,
        status: PointStatus::Used,
    });
    let d0 = points(PointStatus::Used, 1..=200, |d| 3.2 + 1e-4 * d);
    let z0 = points(PointStatus::Used, (1..=365).step_by(7), |_| -152.0);
    BaselinePlot {
        station: "TST".into(),
        title: String::new(),
        subtitle: "adopted by a robust line".into(),
        from: t(1.0),
        to: t(366.0),
        components: vec![
            ComponentSeries {
                id: "N0".into(),
                title: "N0 baseline".into(),
                unit: "nT".into(),
                observed: n0,
                adopted: vec![
                    vec![(t(1.0), 20_950.0), (t(150.0), 20_951.5)],
                    vec![(t(150.0), 20_953.0), (t(366.0), 20_955.0)],
                ],
                manual: vec![
                    (t(15.0), 20_950.2),
                    (t(45.0), 20_950.5),
                    (t(75.0), 20_950.9),
                ],
            },
            ComponentSeries {
                id: "D0".into(),
                title: "D0 baseline".into(),
                unit: "arcmin".into(),
                observed: d0,
                adopted: vec![vec![(t(1.0), 3.2), (t(366.0), 3.24)]],
                manual: vec![],
            },
            ComponentSeries {
                id: "Z0".into(),
                title: "Z0 baseline".into(),
                unit: "nT".into(),
                observed: z0,
                adopted: vec![vec![(t(1.0), -152.0), (t(366.0), -152.0)]],
                manual: vec![(t(100.0), -151.5)],
            },
        ],
        differences: vec![
            DifferenceSeries {
                id: "N0".into(),
                label: "N0".into(),
                unit: "nT".into(),
                points: vec![(t(15.0), -0.2), (t(45.0), 0.1), (t(75.0), 0.3)],
            },
            DifferenceSeries {
                id: "Z0".into(),
                label: "Z0".into(),
                unit: "nT".into(),
                points: vec![(t(100.0), -0.5)],
            },
            DifferenceSeries {
                id: "D0".into(),
                label: "D0".into(),
                unit: "arcsec".into(),
                points: vec![(t(15.0), 2.0), (t(45.0), -1.0)],
            },
        ],
        health: vec![
            HealthSeries {
                id: "s0".into(),
                label: "S0".into(),
                points: (1..=100).map(|d| (t(f64::from(d)), 2.0)).collect(),
            },
            HealthSeries {
                id: "delta-h".into(),
                label: "δ·H".into(),
                points: (1..=90).map(|d| (t(f64::from(d)), -4.0)).collect(),
            },
            HealthSeries {
                id: "eps-z".into(),
                label: "ε·Z".into(),
                points: (1..=80).map(|d| (t(f64::from(d)), 6.0)).collect(),
            },
        ],
        events: vec![Event {
            time: t(150.0),
            label: "fluxgate replaced".into(),
        }],
    }
}

fn by_id<'a, 'i>(doc: &'a Document<'i>, id: &str) -> Node<'a, 'i> {
    doc.descendants()
        .find(|n| n.attribute("id") == Some(id))
        .unwrap_or_else(|| panic!("no element with id {id}"))
}

fn has_class(n: &Node<'_, '_>, class: &str) -> bool {
    n.attribute("class")
        .is_some_and(|c| c.split_whitespace().any(|x| x == class))
}

fn count_class(n: Node<'_, '_>, class: &str) -> usize {
    n.descendants().filter(|d| has_class(d, class)).count()
}

fn texts(n: Node<'_, '_>) -> Vec<String> {
    n.descendants()
        .filter(|d| d.has_tag_name("text"))
        .map(|d| d.text().unwrap_or("").to_string())
        .collect()
}

#[test]
fn every_panel_and_series_with_its_points() {
    let svg = sample().to_svg().unwrap();
    let doc = Document::parse(&svg).unwrap();
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg");
    let panels: Vec<&str> = doc
        .descendants()
        .filter(|n| has_class(n, "panel"))
        .map(|n| n.attribute("id").unwrap())
        .collect();
    assert_eq!(
        panels,
        [
            "panel-N0",
            "panel-D0",
            "panel-Z0",
            "panel-diff-nT",
            "panel-diff-arcsec",
            "panel-health"
        ]
    );
    let expect = [
        ("N0-observed", 300),
        ("N0-rejected", 2),
        ("N0-flagged", 4),
        ("N0-manual", 3),
        ("D0-observed", 200),
        ("D0-rejected", 0),
        ("D0-flagged", 0),
        ("Z0-observed", 53),
        ("Z0-manual", 1),
        ("diff-nT-N0", 3),
        ("diff-nT-Z0", 1),
        ("diff-arcsec-D0", 2),
        ("health-s0", 100),
        ("health-delta-h", 90),
        ("health-eps-z", 80),
    ];
    for (id, count) in expect {
        let g = by_id(&doc, id);
        assert_eq!(count_class(g, "pt"), count, "{id}");
        assert_eq!(
            g.attribute("data-count"),
            Some(count.to_string().as_str()),
            "{id}"
        );
    }
    // The D0 panel has no manual series at all.
    assert!(
        doc.descendants()
            .all(|n| n.attribute("id") != Some("D0-manual"))
    );
    // The off-scale flagged point is an arrow at the edge.
    assert_eq!(count_class(by_id(&doc, "N0-flagged"), "offscale"), 1);
    assert_eq!(count_class(by_id(&doc, "N0-observed"), "offscale"), 0);
    // Adopted lines: one polyline per segment.
    assert_eq!(count_class(by_id(&doc, "N0-adopted"), "line"), 2);
    assert_eq!(count_class(by_id(&doc, "D0-adopted"), "line"), 1);
    // Classes name the kind of each series.
    for (id, class) in [
        ("N0-observed", "observed"),
        ("N0-flagged", "flagged"),
        ("N0-rejected", "rejected"),
        ("N0-manual", "manual"),
        ("N0-adopted", "adopted"),
        ("diff-nT-N0", "difference"),
        ("health-s0", "health"),
    ] {
        assert!(has_class(&by_id(&doc, id), class), "{id}");
    }
}

#[test]
fn axes_titles_and_legends() {
    let svg = sample().to_svg().unwrap();
    let doc = Document::parse(&svg).unwrap();
    let title = by_id(&doc, "title").text().unwrap();
    assert_eq!(title, "TST baselines, 2026-01-01 to 2026-12-31");
    let all = texts(doc.root_element());
    assert!(all.contains(&"adopted by a robust line".to_string()));
    for (panel, label) in [
        ("N0", "N0 (nT)"),
        ("D0", "D0 (arcmin)"),
        ("Z0", "Z0 (nT)"),
        ("diff-nT", "auto − manual (nT)"),
        ("diff-arcsec", "auto − manual (arcsec)"),
        ("health", "S0, δ·H, ε·Z (nT)"),
    ] {
        let axis = by_id(&doc, &format!("y-axis-{panel}"));
        let labels = texts(axis);
        assert!(labels.contains(&label.to_string()), "{panel}: {labels:?}");
        // Tick labels are round numbers, increasing upwards, at least three of them.
        let ticks: Vec<(f64, f64)> = axis
            .descendants()
            .filter(|n| has_class(n, "ticklabel"))
            .map(|n| {
                (
                    n.attribute("y").unwrap().parse::<f64>().unwrap(),
                    n.text().unwrap().parse::<f64>().unwrap(),
                )
            })
            .collect();
        assert!(ticks.len() >= 3, "{panel}");
        assert!(
            ticks.windows(2).all(|w| w[1].1 > w[0].1 && w[1].0 < w[0].0),
            "{panel}"
        );
    }
    // Dates under the last panel only: the twelve months plus January of the next year.
    let months: Vec<String> = texts(by_id(&doc, "x-axis-health"))
        .into_iter()
        .filter(|s| s.len() == 3)
        .collect();
    assert_eq!(
        months,
        [
            "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
            "Jan"
        ]
    );
    let years: Vec<String> = texts(by_id(&doc, "x-axis-health"))
        .into_iter()
        .filter(|s| s.len() == 4)
        .collect();
    assert_eq!(years, ["2026", "2027"]);
    assert!(texts(by_id(&doc, "x-axis-N0")).is_empty());
    assert_eq!(by_id(&doc, "x-axis-label").text(), Some("Date (UTC)"));
    // Legends list the non-empty series of each panel.
    let legend = |panel: &str| -> Vec<String> {
        by_id(&doc, &format!("legend-{panel}"))
            .descendants()
            .filter(|n| has_class(n, "legend-item"))
            .map(|n| n.attribute("data-series").unwrap().to_string())
            .collect()
    };
    assert_eq!(
        legend("N0"),
        [
            "N0-observed",
            "N0-rejected",
            "N0-flagged",
            "N0-manual",
            "N0-adopted"
        ]
    );
    assert_eq!(legend("D0"), ["D0-observed", "D0-adopted"]);
    assert_eq!(
        legend("health"),
        ["health-s0", "health-delta-h", "health-eps-z"]
    );
    assert_eq!(count_class(by_id(&doc, "legend-N0"), "pt"), 0);
    // The event line crosses every panel, its label is written once.
    assert_eq!(count_class(doc.root_element(), "event"), 6);
    assert_eq!(all.iter().filter(|s| *s == "fluxgate replaced").count(), 1);
}

#[test]
fn points_lie_inside_their_frames() {
    let svg = sample().to_svg().unwrap();
    let doc = Document::parse(&svg).unwrap();
    for panel in doc.descendants().filter(|n| has_class(n, "panel")) {
        let frame = panel.descendants().find(|n| has_class(n, "frame")).unwrap();
        let num = |n: &Node<'_, '_>, a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
        let (x, y) = (num(&frame, "x"), num(&frame, "y"));
        let (w, h) = (num(&frame, "width"), num(&frame, "height"));
        for c in panel
            .descendants()
            .filter(|n| n.has_tag_name("circle") && has_class(n, "pt"))
        {
            let (cx, cy) = (num(&c, "cx"), num(&c, "cy"));
            assert!(
                cx >= x && cx <= x + w && cy >= y && cy <= y + h,
                "{cx},{cy}"
            );
        }
    }
}

#[test]
fn from_adopted_fit() {
    let mut obs: Vec<Observation> = (1..=100)
        .map(|d| Observation::at_doy(YEAR, f64::from(d), 5.0 + 0.01 * f64::from(d), "auto"))
        .collect();
    obs[10].flagged = true;
    obs[20].value += 3.0;
    obs.push(Observation::at_doy(YEAR, 50.5, 5.8, "manual"));
    let cfg = AdoptConfig {
        sources: vec!["auto".into()],
        ..AdoptConfig::default()
    };
    let disc = [Discontinuity {
        time: t(60.0),
        reason: "pier".into(),
    }];
    let a = fit(&obs, &disc, &cfg).unwrap();
    let from = t(1.0);
    let to = t(101.0);
    let c = ComponentSeries::from_adopted("X0", "X0", "nT", &a, from, to);
    let count = |s: PointStatus| c.observed.iter().filter(|p| p.status == s).count();
    assert_eq!(count(PointStatus::Used), 98);
    assert_eq!(count(PointStatus::Rejected), 1);
    assert_eq!(count(PointStatus::Flagged), 1);
    assert_eq!(c.manual, vec![(t(50.5), 5.8)]);
    assert_eq!(c.adopted.len(), 2);
    let d = DifferenceSeries::from_adopted("X0", "X0", "nT", &a, 1.0);
    assert_eq!(d.points.len(), 1);
    // Adopted at day 50.5 is 5.505: automatic minus manual = −0.295.
    assert!((d.points[0].1 + 0.295).abs() < 1e-6, "{:?}", d.points);
    let plot = BaselinePlot {
        station: "TST".into(),
        from,
        to,
        components: vec![c],
        differences: vec![d],
        ..BaselinePlot::default()
    };
    let svg = plot.to_svg().unwrap();
    let doc = Document::parse(&svg).unwrap();
    assert_eq!(count_class(by_id(&doc, "X0-observed"), "pt"), 98);
    assert_eq!(count_class(by_id(&doc, "X0-manual"), "pt"), 1);
    assert_eq!(count_class(by_id(&doc, "diff-nT-X0"), "pt"), 1);
    // Short span: day ticks, not months.
    let dates = texts(by_id(&doc, "x-axis-diff-nT"));
    assert!(dates.iter().any(|s| s.ends_with(" Jan")), "{dates:?}");
}

#[test]
fn deterministic_and_errors() {
    let p = sample();
    assert_eq!(p.to_svg().unwrap(), p.to_svg().unwrap());
    let mut bad = sample();
    bad.to = bad.from;
    assert!(matches!(bad.to_svg(), Err(PlotError::BadRange { .. })));
    let empty = BaselinePlot {
        from: 0.0,
        to: 1.0,
        ..BaselinePlot::default()
    };
    assert_eq!(empty.to_svg(), Err(PlotError::Empty));
    let mut dup = sample();
    dup.components[1].id = "N0".into();
    assert!(matches!(dup.to_svg(), Err(PlotError::DuplicateId(id)) if id == "panel-N0"));
    // Text is escaped.
    let mut odd = sample();
    odd.components[0].title = "N0 <old> & \"new\"".into();
    let svg = render_figure(&odd.figure(), &Layout::default()).unwrap();
    let doc = Document::parse(&svg).unwrap();
    assert!(texts(doc.root_element()).contains(&"N0 <old> & \"new\"".to_string()));
}

#[test]
fn committed_example_is_complete() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/example-baselines.svg"
    );
    let svg = std::fs::read_to_string(path).unwrap();
    let doc = Document::parse(&svg).unwrap();
    for id in ["N0", "D0", "Z0", "F0"] {
        by_id(&doc, &format!("panel-{id}"));
        assert!(count_class(by_id(&doc, &format!("{id}-observed")), "pt") > 300);
        assert!(count_class(by_id(&doc, &format!("{id}-flagged")), "pt") > 0);
        assert!(count_class(by_id(&doc, &format!("{id}-manual")), "pt") > 0);
        assert_eq!(
            count_class(by_id(&doc, &format!("{id}-adopted")), "line"),
            2
        );
    }
    for id in ["panel-diff-nT", "panel-diff-arcsec", "panel-health"] {
        by_id(&doc, id);
    }
}
