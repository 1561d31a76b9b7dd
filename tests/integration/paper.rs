//! `difluxd paper`.

use crate::helpers::{difluxd, success};

#[test]
fn prints_table5_and_the_sweeps() {
    let out = success(&difluxd(&["paper", "--grid", "5", "--sets", "20"], None));
    assert!(
        out.contains("| D | 57.796, -159.026, 84.885, -163.247 | +0.510″"),
        "{out}"
    );
    assert!(
        out.contains("| I | 19.190, -77.791, 9.107, 130.206 | +0.037″"),
        "{out}"
    );
    assert!(out.contains("Δφ1, Δφ2 → D | 900.0″"), "{out}");
    for bound in ["±10′", "±30′", "±60′"] {
        assert!(out.contains(&format!("| {bound} |")), "{out}");
    }
}
