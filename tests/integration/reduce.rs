//! `difluxd reduce`.

use crate::helpers::{difluxd, failure, root, success};
use serde_json::Value;

#[test]
fn reduces_the_shipped_example_with_baselines() {
    let out = success(&difluxd(&["reduce", "examples/sets/night-hez.json"], None));
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["method"], "exact");
    assert!(
        (v["baseline"]["D0_deg"].as_f64().unwrap() - -5.37).abs() < 1e-6,
        "{v}"
    );
    assert!(
        (v["baseline"]["N0_nT"].as_f64().unwrap() - 30_310.0).abs() < 1e-3,
        "{v}"
    );
    assert!(
        (v["sensor_offset_nT"].as_f64().unwrap() - 57.8).abs() < 1e-3,
        "{v}"
    );
    assert!(v["residual_rms_nT"].as_f64().unwrap() < 1e-6);
}

#[test]
fn reads_standard_input_and_takes_the_method_flag() {
    let text = std::fs::read_to_string(root().join("examples/sets/table5.json")).unwrap();
    let out = success(&difluxd(
        &["reduce", "-", "--method", "first-order"],
        Some(&text),
    ));
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["method"], "first-order");
    // Table 3's D = −322.070′; first-order leaves +0.51″.
    let d_arcmin = v["D_deg"].as_f64().unwrap() * 60.0;
    assert!((d_arcmin - -322.070).abs() * 60.0 < 0.6, "{d_arcmin}");
    assert!(v["residual_rms_nT"].is_null());
}

#[test]
fn bad_sets_fail_with_the_field_named() {
    let text = std::fs::read_to_string(root().join("examples/sets/night-hez.json")).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    v["readings"][3]["beta_deg"] = Value::from(f64::MAX);
    let err = failure(&difluxd(&["reduce", "-"], Some(&v.to_string())));
    assert!(err.contains("<stdin>: readings[3].beta_deg"), "{err}");

    let mut v: Value = serde_json::from_str(&text).unwrap();
    v["readings"].as_array_mut().unwrap().remove(5);
    let err = failure(&difluxd(&["reduce", "-"], Some(&v.to_string())));
    assert!(
        err.contains("cannot be reduced") && err.contains("no reading in position I2"),
        "{err}"
    );

    let err = failure(&difluxd(&["reduce", "no/such/set.json"], None));
    assert!(
        err.contains("cannot read set file no/such/set.json"),
        "{err}"
    );

    let err = failure(&difluxd(&["reduce", "-"], Some("{\"readings\": [")));
    assert!(err.contains("line 1, column"), "{err}");
}
