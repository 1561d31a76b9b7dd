//! The set-file format: the shipped examples stay reducible and true, and every malformed file
//! gets an error that names the field.

use diflux_formats::setfile::{
    MarkFile, MarkReadingFile, SetFile, SetFileError, WriteOptions, parse,
};
use diflux_model::angles::{ARCMIN, ARCSEC, DEG};
use diflux_model::paper::{SplitMix64, random_errors, synthetic_set, table3_field, table5_errors};
use diflux_model::synthetic::synthetic_set_with_variometer;
use diflux_model::{Baseline, Method, reduce};
use std::path::PathBuf;

fn examples_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/sets")
}

/// Unix time of 2019-05-01T22:00:00Z, the night of the seed's field test.
const NIGHT: f64 = 1_556_748_000.0;

/// A mark at true azimuth 7.965° read at circle 187.1203° (upright) and 7.1211° (inverted).
fn mark() -> (MarkFile, f64) {
    let mark = MarkFile {
        azimuth_deg: 7.965,
        readings: vec![
            MarkReadingFile {
                phi_deg: 187.1203,
                beta_deg: 0.0,
            },
            MarkReadingFile {
                phi_deg: 7.1211,
                beta_deg: 180.0,
            },
        ],
    };
    let offset = 7.965 * DEG - (187.1203 + 187.1211) / 2.0 * DEG;
    (mark, offset)
}

fn variometer(t: f64) -> [f64; 3] {
    let s = t - NIGHT;
    [
        12.1 + 3.0 * (s / 400.0).sin(),
        -3.2 + 2.0 * (s / 250.0).cos(),
        4.5 - 0.004 * s,
    ]
}

/// The examples shipped in `examples/sets`, with the truth they were made from.
fn examples() -> Vec<(&'static str, SetFile, Option<Baseline>)> {
    let (mark, offset) = mark();
    let mut table5 = synthetic_set(&table3_field(), &table5_errors());
    for r in &mut table5.readings {
        r.time += NIGHT;
    }
    let table5 = SetFile::from_reading_set(
        &table5,
        &WriteOptions {
            mark: None,
            circle_offset: 0.0,
            delta_f_nt: 0.0,
        },
    );

    let hez = Baseline::Hez {
        n0: 30_310.0,
        d0: -5.37 * DEG,
        z0: 43_650.0,
    };
    let mut errors = random_errors(&mut SplitMix64::new(2019), 10.0 * ARCMIN);
    errors.instrument.offset_nt = 57.8;
    let night = synthetic_set_with_variometer(&hez, variometer, &errors, NIGHT + 63.0, 41.0, 1);
    let night_hez = SetFile::from_reading_set(
        &night,
        &WriteOptions {
            mark: Some(mark.clone()),
            circle_offset: offset,
            delta_f_nt: -1.0,
        },
    );

    let xyz = Baseline::Xyz {
        x0: 30_192.3,
        y0: -2_836.9,
        z0: 43_655.4,
    };
    let errors = random_errors(&mut SplitMix64::new(2020), 10.0 * ARCMIN);
    let night = synthetic_set_with_variometer(&xyz, variometer, &errors, NIGHT + 1800.0, 30.0, 2);
    let night_xyz = SetFile::from_reading_set(
        &night,
        &WriteOptions {
            mark: Some(mark),
            circle_offset: offset,
            delta_f_nt: 2.5,
        },
    );
    vec![
        ("table5.json", table5, None),
        ("night-hez.json", night_hez, Some(hez)),
        ("night-xyz.json", night_xyz, Some(xyz)),
    ]
}

#[test]
fn shipped_examples_are_current_and_reduce_to_their_truth() {
    let update = std::env::var_os("UPDATE_EXAMPLES").is_some();
    for (name, file, truth) in examples() {
        let path = examples_dir().join(name);
        let text = serde_json::to_string_pretty(&file).unwrap() + "\n";
        if update {
            std::fs::write(&path, &text).unwrap();
        }
        let shipped = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (run with UPDATE_EXAMPLES=1)", path.display()));
        let parsed = parse(&shipped).unwrap();
        let set = parsed.to_reading_set().unwrap();
        for method in [Method::Exact, Method::FirstOrder] {
            let r = reduce(&set, method).unwrap();
            if let Some(b) = truth {
                let got = r.baseline.unwrap().params();
                let want = b.params();
                // The JSON keeps 15+ significant digits, so exact stays exact.
                let tol = if method == Method::Exact { 1e-4 } else { 2.0 };
                assert!(
                    (got[0] - want[0]).abs() < tol,
                    "{name} {method:?}: {got:?} vs {want:?}"
                );
                let second = match b {
                    Baseline::Hez { .. } => (got[1] - want[1]) / ARCSEC,
                    Baseline::Xyz { .. } => got[1] - want[1],
                };
                assert!(second.abs() < tol, "{name} {method:?}: {got:?} vs {want:?}");
                assert!(
                    (got[2] - want[2]).abs() < tol,
                    "{name} {method:?}: {got:?} vs {want:?}"
                );
            } else {
                let truth = table3_field();
                let tol = if method == Method::Exact { 1e-3 } else { 1.0 };
                assert!(((r.field.declination - truth.declination) / ARCSEC).abs() < tol);
                assert!(((r.field.inclination - truth.inclination) / ARCSEC).abs() < tol);
            }
        }
        assert_eq!(
            shipped, text,
            "{name} is stale: run the tests with UPDATE_EXAMPLES=1"
        );
    }
}

fn base_json() -> serde_json::Value {
    serde_json::to_value(&examples().remove(1).1).unwrap()
}

fn error_of(v: &serde_json::Value) -> String {
    let text = serde_json::to_string(v).unwrap();
    let reduced = parse(&text)
        .and_then(|f| f.to_reading_set())
        .and_then(|set| reduce(&set, Method::Exact).map_err(SetFileError::from));
    match reduced {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_files_name_the_field() {
    type Mutation = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(Mutation, &str)> = vec![
        (
            Box::new(|v| v["readings"][2]["phi_deg"] = 400.0.into()),
            "readings[2].phi_deg: 400 is out of range",
        ),
        (
            Box::new(|v| v["readings"][0]["kind"] = "X".into()),
            "readings[0].kind: \"X\" is neither",
        ),
        (
            Box::new(|v| v["readings"][1]["position"] = "I9".into()),
            "readings[1].position: \"I9\" is not one of",
        ),
        (
            Box::new(|v| v["readings"][1]["position"] = "I1".into()),
            "readings[1].position: I1 is not a position of kind \"D\"",
        ),
        (
            Box::new(|v| v["readings"][3]["time"] = "yesterday".into()),
            "readings[3].time: \"yesterday\" is not an RFC 3339 time",
        ),
        (
            Box::new(|v| v["readings"][4]["tilt_a_arcsec"] = 9000.0.into()),
            "readings[4].tilt_a_arcsec",
        ),
        (
            Box::new(|v| v["readings"][5]["f_nT"] = 5.0.into()),
            "readings[5].f_nT: 5 is out of range",
        ),
        (
            Box::new(|v| {
                v["readings"][6].as_object_mut().unwrap().remove("var");
            }),
            "readings[6].var: missing",
        ),
        (
            Box::new(|v| v["readings"][6]["var"]["x"] = 1.0.into()),
            "readings[6].var.x: not a component of an HEZ variometer",
        ),
        (
            Box::new(|v| {
                v["readings"][6]["var"].as_object_mut().unwrap().remove("e");
            }),
            "readings[6].var.e: missing",
        ),
        (
            Box::new(|v| v["variometer"]["orientation"] = "HDZ".into()),
            "variometer.orientation: \"HDZ\" is neither",
        ),
        (
            Box::new(|v| v["readings"] = serde_json::json!([])),
            "readings: the set has no readings",
        ),
        (
            Box::new(|v| {
                for r in v["readings"].as_array_mut().unwrap() {
                    r.as_object_mut().unwrap().remove("f_nT");
                }
            }),
            "no reading carries f_nT",
        ),
        (
            Box::new(|v| v["mark"]["readings"][1]["phi_deg"] = 20.0.into()),
            "mark: reading 0 is 6.440° from the mean",
        ),
        (
            Box::new(|v| v["readings"][2]["tilt_a_arcesc"] = 1.0.into()),
            "unknown field `tilt_a_arcesc`",
        ),
        (
            Box::new(|v| {
                v["readings"].as_array_mut().unwrap().remove(2);
            }),
            "no reading in position D3",
        ),
        (
            Box::new(|v| v["readings"][4]["s_nT"] = 3000.0.into()),
            "does not fit the others",
        ),
    ];
    for (mutate, expected) in cases {
        let mut v = base_json();
        mutate(&mut v);
        let err = error_of(&v);
        assert!(err.contains(expected), "expected {expected:?} in: {err}");
    }
}

#[test]
fn readings_far_apart_in_time_are_refused() {
    let mut v = base_json();
    v["readings"][3]["time"] = "2030-06-01T00:00:00Z".into();
    let err = error_of(&v);
    assert!(
        err.contains("readings[3].time: 2030-06-01T00:00:00Z is "),
        "{err}"
    );
    assert!(
        err.contains("the readings of one set lie within 6 h"),
        "{err}"
    );
}

#[test]
fn long_and_huge_bad_values_are_echoed_short() {
    let long = "X".repeat(1_000_000);
    type Mutation = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(Mutation, &str)> = vec![
        (
            Box::new(|v| v["readings"][2]["phi_deg"] = 1e308.into()),
            "readings[2].phi_deg: 1e308 is out of range [-360, 360]",
        ),
        (
            Box::new(|v| v["readings"][6]["var"]["h"] = (-1e308).into()),
            "readings[6].var.h: -1e308 is out of range",
        ),
        (
            Box::new(move |v| v["readings"][0]["kind"] = long.clone().into()),
            "… (1000000 characters) is neither \"D\" nor \"I\"",
        ),
        (
            Box::new(|v| v["readings"][0]["phi_deg"] = "Y".repeat(1_000_000).into()),
            "(1000",
        ),
    ];
    for (mutate, expected) in cases {
        let mut v = base_json();
        mutate(&mut v);
        let err = error_of(&v);
        assert!(err.contains(expected), "expected {expected:?} in: {err}");
        assert!(err.len() < 300, "{} characters: {err}", err.len());
    }
}

#[test]
fn both_methods_refuse_a_reading_far_off() {
    // One S off by 24 000 nT: the first-order answer would put D half a turn away.
    let mut v = base_json();
    let s = v["readings"][4]["s_nT"].as_f64().unwrap();
    v["readings"][4]["s_nT"] = (s + 24_000.0).into();
    let set = parse(&serde_json::to_string(&v).unwrap())
        .and_then(|f| f.to_reading_set())
        .unwrap();
    for method in [Method::Exact, Method::FirstOrder] {
        let err = reduce(&set, method).unwrap_err().to_string();
        assert!(err.contains("does not fit the others"), "{method:?}: {err}");
    }
}

#[test]
fn syntax_errors_give_line_and_column() {
    let err = parse("{\n  \"readings\": [\n    {\"kind\": \"D\",,}\n  ]\n}").unwrap_err();
    let SetFileError::Syntax { line, column, .. } = err else {
        panic!("{err}")
    };
    assert_eq!((line, column), (3, 18));
}

#[test]
fn result_json_has_the_documented_fields() {
    let file = examples().remove(1).1;
    let set = file.to_reading_set().unwrap();
    let r = reduce(&set, Method::Exact).unwrap();
    let v = diflux_formats::setfile::result_json(&r, file.circle_offset().unwrap());
    for key in [
        "D_deg",
        "I_deg",
        "F_nT",
        "H_nT",
        "Z_nT",
        "reference_time",
        "sensor_offset_nT",
        "delta_h_nT",
        "epsilon_z_nT",
        "residual_rms_nT",
        "uncertainty",
        "baseline",
        "d_half",
        "i_half",
        "positions",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    for key in ["N0_nT", "D0_deg", "Z0_nT"] {
        assert!(v["baseline"][key].is_number(), "baseline.{key}");
    }
    // The reading nearest the mean time (22:03:26.5) of the set.
    assert_eq!(v["reference_time"], "2019-05-01T22:03:06.000Z");
}

#[test]
fn scale_readings_round_trip_and_are_checked() {
    let b = Baseline::Hez {
        n0: 27_100.0,
        d0: -5.0 * DEG,
        z0: 41_900.0,
    };
    let errors = random_errors(&mut SplitMix64::new(21), 10.0 * ARCMIN);
    let set = synthetic_set_with_variometer(&b, variometer, &errors, NIGHT, 40.0, 1);
    let set = diflux_model::synthetic::with_scale(
        set,
        1.002,
        &[(diflux_model::Position::I1, -30.0 * ARCMIN)],
        8.0,
        &errors,
        &b,
        variometer,
    );
    let options = WriteOptions {
        mark: None,
        circle_offset: 0.0,
        delta_f_nt: 0.0,
    };
    let file = SetFile::from_reading_set(&set, &options);
    assert_eq!(file.readings.iter().filter(|r| r.scale_reading).count(), 1);
    let text = serde_json::to_string_pretty(&file).unwrap();
    assert!(text.contains("\"scale_reading\": true"), "{text}");
    let back = parse(&text).unwrap().to_reading_set().unwrap();
    assert_eq!((back.readings.len(), back.scale_readings.len()), (8, 1));
    let r = reduce(&back, Method::Exact).unwrap();
    assert!(
        (r.fluxgate_scale.value - 1.002).abs() < 1e-6,
        "{:?}",
        r.fluxgate_scale
    );

    // An assumed scale out of range, and a file of scale readings only, are refused by name.
    let mut bad = file.clone();
    bad.fluxgate_scale = Some(2.0);
    let e = bad.to_reading_set().unwrap_err().to_string();
    assert!(e.contains("fluxgate_scale"), "{e}");
    let mut bad = file;
    for r in &mut bad.readings {
        r.scale_reading = true;
    }
    let e = bad.to_reading_set().unwrap_err().to_string();
    assert!(e.contains("scale reading"), "{e}");
}
