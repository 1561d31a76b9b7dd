//! Summaries of the nights' results and the tables printed from them.

use std::fmt::Write;

use crate::{Errors, NightOutcome, NightResult};

/// RMS, largest absolute value and mean of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Values summarised (non-finite ones are left out).
    pub n: usize,
    /// Root mean square.
    pub rms: f64,
    /// Largest absolute value.
    pub max_abs: f64,
    /// Mean (the bias).
    pub mean: f64,
}

impl Summary {
    /// Summarises the finite values of `values`; NaN fields when there are none.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self {
                n: 0,
                rms: f64::NAN,
                max_abs: f64::NAN,
                mean: f64::NAN,
            };
        }
        let n = v.len() as f64;
        Self {
            n: v.len(),
            rms: (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
            max_abs: v.iter().fold(0.0, |m: f64, x| m.max(x.abs())),
            mean: v.iter().sum::<f64>() / n,
        }
    }
}

/// Picks one error of a reduction.
pub type Column = fn(&Errors) -> f64;

/// The columns of an accuracy table.
pub const ACCURACY_COLUMNS: [(&str, Column); 6] = [
    ("D (″)", |e| e.d_arcsec),
    ("I (″)", |e| e.i_arcsec),
    ("F (nT)", |e| e.f_nt),
    ("N0 (nT)", |e| e.n0_nt),
    ("D0 (″)", |e| e.d0_arcsec),
    ("Z0 (nT)", |e| e.z0_nt),
];

/// Which reduction of a night.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    /// The exact reduction.
    Exact,
    /// The first-order reduction.
    FirstOrder,
}

fn pick(r: &NightResult, which: Which) -> Option<&Errors> {
    match which {
        Which::Exact => r.exact.as_ref().ok(),
        Which::FirstOrder => r.first_order.as_ref().ok(),
    }
}

/// The nights that completed.
pub fn completed(outcomes: &[NightOutcome]) -> Vec<&NightResult> {
    outcomes.iter().filter_map(|o| o.as_ref().ok()).collect()
}

/// Summary of one column of one reduction over the completed nights.
pub fn column(outcomes: &[NightOutcome], which: Which, f: Column) -> Summary {
    Summary::of(
        completed(outcomes)
            .into_iter()
            .filter_map(|r| pick(r, which))
            .map(f),
    )
}

/// How many nights failed, and how many completed nights had no result for `which`.
pub fn failures(outcomes: &[NightOutcome], which: Which) -> (usize, usize) {
    let failed = outcomes.iter().filter(|o| o.is_err()).count();
    let unreduced = completed(outcomes)
        .into_iter()
        .filter(|r| pick(r, which).is_none())
        .count();
    (failed, unreduced)
}

fn cell(s: Summary) -> String {
    format!("{:.2} / {:.2} ({:+.2})", s.rms, s.max_abs, s.mean)
}

/// A Markdown accuracy table: one row per (label, outcomes, reduction), cells
/// "RMS / max |error| (mean)".
pub fn accuracy_table(rows: &[(String, &[NightOutcome], Which)]) -> String {
    let mut s = String::new();
    let _ = write!(s, "| case | nights |");
    for (name, _) in ACCURACY_COLUMNS {
        let _ = write!(s, " {name} |");
    }
    s.push('\n');
    s.push_str("|---|---|");
    for _ in ACCURACY_COLUMNS {
        s.push_str("---|");
    }
    s.push('\n');
    for (label, outcomes, which) in rows {
        let (failed, unreduced) = failures(outcomes, *which);
        let ok = outcomes.len() - failed - unreduced;
        let mut nights = format!("{ok}");
        if failed + unreduced > 0 {
            let _ = write!(nights, " ({failed} failed, {unreduced} unreduced)");
        }
        let _ = write!(s, "| {label} | {nights} |");
        for (_, f) in ACCURACY_COLUMNS {
            let _ = write!(s, " {} |", cell(column(outcomes, *which, f)));
        }
        s.push('\n');
    }
    s
}

/// A Markdown table of the pointing side of the nights: the circle offset from the mark (it
/// enters D one to one) and the fitted tilt, each as "RMS / max |error| (mean)".
pub fn pointing_table(rows: &[(String, &[NightOutcome])]) -> String {
    let mut s = String::from(
        "| case | circle offset from the mark (″) | tilt A (″) | tilt B (″) |\n|---|---|---|---|\n",
    );
    for (label, outcomes) in rows {
        let done = completed(outcomes);
        let _ = writeln!(
            s,
            "| {label} | {} | {} | {} |",
            cell(Summary::of(done.iter().map(|r| r.circle_offset_arcsec))),
            cell(Summary::of(done.iter().map(|r| r.tilt_arcsec.0))),
            cell(Summary::of(done.iter().map(|r| r.tilt_arcsec.1))),
        );
    }
    s
}

/// Mean, smallest and largest of a sample, for the time table.
fn spread(v: &[f64]) -> String {
    if v.is_empty() {
        return "–".into();
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{mean:.1} ({min:.0}–{max:.0})")
}

/// A Markdown table of instrument time and moves per observation, one row per strategy.
pub fn time_table(rows: &[(String, &[NightOutcome])]) -> String {
    let mut s = String::from(
        "| strategy | nights | instrument time (s) | of which D+I positions (s) | moves, all | moves, D+I positions | rejected readings |\n|---|---|---|---|---|---|---|\n",
    );
    for (label, outcomes) in rows {
        let done = completed(outcomes);
        let failed = outcomes.len() - done.len();
        let t: Vec<f64> = done.iter().map(|r| r.instrument_time_s).collect();
        let tp: Vec<f64> = done.iter().map(|r| r.positions_time_s).collect();
        let m: Vec<f64> = done.iter().map(|r| r.moves as f64).collect();
        let p: Vec<f64> = done.iter().map(|r| r.position_moves as f64).collect();
        let rej: usize = done.iter().map(|r| r.rejected).sum();
        let retried = done.iter().filter(|r| r.attempts > 1).count();
        let mut nights = done.len().to_string();
        if failed > 0 {
            let _ = write!(nights, ", {failed} failed");
        }
        if retried > 0 {
            let _ = write!(nights, ", {retried} rerun after a device timeout");
        }
        let _ = writeln!(
            s,
            "| {label} | {nights} | {} | {} | {} | {} | {rej} |",
            spread(&t),
            spread(&tp),
            spread(&m),
            spread(&p)
        );
    }
    s
}

/// Mean instrument time of the completed nights (s): whole observations, and the D and I
/// positions alone.
pub fn mean_time(outcomes: &[NightOutcome]) -> (f64, f64) {
    let done = completed(outcomes);
    (
        Summary::of(done.iter().map(|r| r.instrument_time_s)).mean,
        Summary::of(done.iter().map(|r| r.positions_time_s)).mean,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_sample() {
        let s = Summary::of([3.0, -4.0, f64::NAN]);
        assert_eq!(s.n, 2);
        assert!((s.rms - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(s.max_abs, 4.0);
        assert_eq!(s.mean, -0.5);
        assert_eq!(Summary::of([]).n, 0);
    }
}
