//! The parsers of outside input against mutated files (`diflux-fuzz`): reduce sets,
//! IAGA-2002, MagPy DI and IBFV2.00, each from valid files of the repository. No case may
//! panic or hang, and an error must name a line of the file.
//!
//! The suite runs proptest's default number of cases (a few seconds); a longer campaign sets
//! the count, e.g. `PROPTEST_CASES=200000 cargo test --release -p diflux-formats --test it fuzz`.

use diflux_formats::blv::{self, CheckOptions};
use diflux_formats::magpy::{self, ImportOptions};
use diflux_formats::setfile;
use diflux_formats::variometer::{VarioValues, VariometerError, VariometerSource};
use diflux_formats::{iaga2002, magpy::MagpyDi};
use diflux_fuzz::{edits, line_count, mutate};
use diflux_model::{Method, Orientation, reduce};
use jiff::Timestamp;
use proptest::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

use crate::common;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn examples_dir() -> &'static Path {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    DIR.get_or_init(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/sets"))
}

/// The head of the repository's day of one-second data: the header and ten minutes.
fn iaga_seed() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let text = read(&common::magpy_dir().join("variometer/wic20180829vsec.sec"));
        text.lines().take(640).map(|l| format!("{l}\n")).collect()
    })
}

/// A variometer that gives the same values at every instant, so that an imported set's
/// errors come from the DI file alone.
struct Steady;

impl VariometerSource for Steady {
    fn vector_at(&mut self, _t: Timestamp) -> Result<VarioValues, VariometerError> {
        Ok(VarioValues {
            elements: ['H', 'E', 'Z'],
            orientation: Orientation::Hez,
            vector: [12.0, -3.0, 4.0],
        })
    }

    fn scalar_at(&mut self, _t: Timestamp) -> Result<Option<f64>, VariometerError> {
        Ok(Some(48_000.0))
    }
}

/// Reduces a set file as `difluxd reduce` does: parse, check, then both methods. Every
/// value of a reduction that is accepted is a finite number.
fn reduce_text(text: &str) {
    let Ok(file) = setfile::parse(text) else {
        return;
    };
    if file.check().is_err() {
        return;
    }
    let Ok(set) = file.to_reading_set() else {
        return;
    };
    for method in [Method::Exact, Method::FirstOrder] {
        if let Ok(r) = reduce(&set, method) {
            for v in [r.field.declination, r.field.inclination, r.field.intensity] {
                assert!(v.is_finite(), "{method:?} accepted a set and gave {v}");
            }
        }
    }
}

proptest! {
    #[test]
    fn fuzz_reduce_sets(which in 0usize..3, edits in edits()) {
        let name = ["table5.json", "night-hez.json", "night-xyz.json"][which];
        let seed = read(&examples_dir().join(name));
        reduce_text(&mutate(&seed, &edits));
    }

    #[test]
    fn fuzz_iaga2002(edits in edits()) {
        let text = mutate(iaga_seed(), &edits);
        if let Err(e) = iaga2002::parse(&text, "fuzzed.sec") {
            prop_assert!(e.line <= line_count(&text) + 1, "line {} of {}: {}", e.line, line_count(&text), e.reason);
        }
    }

    #[test]
    fn fuzz_magpy_di(which in 0usize..5, edits in edits()) {
        let names = [
            "2015-02-04_19-02-00_2_NXY.txt",
            "2020-03-03_18-17-00_A_SXY.txt",
            "example6a.txt",
            "example6b.txt",
            "A2_WIC_contradicting_i_faces.txt",
        ];
        let seed = read(&common::magpy_dir().join("difiles").join(names[which]));
        let text = mutate(&seed, &edits);
        match magpy::parse(&text, "fuzzed.txt") {
            Err(e) => prop_assert!(e.line <= line_count(&text) + 1, "line {}: {}", e.line, e.reason),
            Ok(di) => import(&di, &text),
        }
    }

    #[test]
    fn fuzz_blv(corrected in any::<bool>(), edits in edits()) {
        let name = if corrected { "example7-corrected.blv" } else { "example7.blv" };
        let seed = read(&common::magpy_dir().join(name));
        let text = mutate(&seed, &edits);
        let checked = blv::check_all(&text, CheckOptions::default());
        let lines = line_count(&text);
        for p in &checked.problems {
            prop_assert!(p.line >= 1 && p.line <= lines + 1, "line {} of {lines}: {}", p.line, p.message);
            prop_assert!(p.column >= 1, "column {} at line {}: {}", p.column, p.line, p.message);
        }
    }
}

/// Imports a parsed DI file against a steady variometer and reduces what it gives.
fn import(di: &MagpyDi, text: &str) {
    match magpy::to_set_file(di, &mut Steady, &ImportOptions::default()) {
        Ok((set, _report)) => {
            let json = serde_json::to_string(&set).expect("a set file serializes");
            reduce_text(&json);
        }
        Err(e) => {
            let message = e.to_string();
            assert!(
                message.len() < 2_000 + text.len() / 10,
                "an import error of {} characters",
                message.len()
            );
        }
    }
}
