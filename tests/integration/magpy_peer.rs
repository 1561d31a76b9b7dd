//! MagPy (PyPI `geomagpy` 2.0.2) as a peer: it reads difluxd's BLV and IAGA-2002 files, its
//! BLV passes difluxd's checker, and its DI reduction agrees with difluxd's import.
//!
//! MagPy runs in the virtual environment `scripts/test.sh` creates in the build directory
//! (`target/magpy-venv`), through the scripts of `tests/magpy/`, which print JSON. Its
//! interpreter is `$DIFLUX_MAGPY_PYTHON`, else `target/magpy-venv/bin/python`. Without it these
//! tests fail saying so; `DIFLUX_SKIP_MAGPY=1` skips them (and says that too).

use crate::exports::year_db;
use crate::helpers::{difluxd, root, runtime, s, scratch, success};
use diflux_formats::blv::{self, CheckOptions};
use diflux_formats::iaga2002::{self, Header, IagaFile, Sample, Value};
use diflux_reports::{AdoptFile, DateRange, adopt, load_sets};
use diflux_store::Store;
use serde_json::Value as Json;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The Python of the MagPy environment; `None` (after saying so) when the run skips MagPy.
pub(crate) fn magpy_python() -> Option<PathBuf> {
    let python = std::env::var_os("DIFLUX_MAGPY_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_TARGET_TMPDIR"))
                .parent()
                .expect("the build directory")
                .join("magpy-venv/bin/python")
        });
    if python.exists() {
        return Some(python);
    }
    if std::env::var_os("DIFLUX_SKIP_MAGPY").is_some_and(|v| v == "1") {
        eprintln!("MagPy checks skipped (DIFLUX_SKIP_MAGPY=1)");
        return None;
    }
    panic!(
        "MagPy (PyPI geomagpy 2.0.2) not found at {}: run scripts/test.sh, which creates that \
         virtual environment, or set DIFLUX_MAGPY_PYTHON (DIFLUX_SKIP_MAGPY=1 skips these checks)",
        python.display()
    );
}

/// Runs `tests/magpy/SCRIPT` with `args`; the JSON of its last line of output (MagPy prints
/// its own progress before it).
fn magpy(python: &Path, script: &str, args: &[&Path]) -> Json {
    let out = Command::new(python)
        .arg(root().join("tests/magpy").join(script))
        .args(args)
        .env("MPLBACKEND", "Agg")
        .output()
        .expect("python starts");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{script} failed: {}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{script}: {e}: {last}"))
}

fn tmp(name: &str) -> PathBuf {
    scratch("magpy-peer", name)
}

fn f(v: &Json) -> Option<f64> {
    v.as_f64()
}

#[test]
fn magpy_reads_the_blv_of_a_simulated_year_as_difluxd_computed_it() {
    let Some(python) = magpy_python() else {
        return;
    };
    let db = year_db();
    let dir = tmp("blv");
    let config = dir.join("adopt.toml");
    std::fs::write(
        &config,
        "[adopt]\nmethod = \"spline\"\nknot_spacing_days = 45\n\n[[discontinuity]]\n\
         at = \"2026-07-14T10:00:00Z\"\nreason = \"fluxgate replaced\"\n",
    )
    .unwrap();
    let out = dir.join("TST2026.BLV");
    success(&difluxd(
        &[
            "export",
            "--db",
            s(db),
            "--format",
            "blv",
            "--from",
            "2026-01-01",
            "--to",
            "2026-12-31",
            "--adopt-config",
            s(&config),
            "--blv-observed",
            "daily-mean",
            "--out",
            s(&out),
        ],
        None,
    ));
    let read = magpy(&python, "read_blv.py", &[&out]);
    assert_eq!(read["components"], "HDZF");
    assert_eq!(read["station"], "TST");

    // difluxd's values: its JSON export's sets and its adoption, not its BLV parser.
    let json: Json = serde_json::from_str(&success(&difluxd(
        &[
            "export",
            "--db",
            s(db),
            "--format",
            "json",
            "--from",
            "2026-01-01",
            "--to",
            "2026-12-31",
        ],
        None,
    )))
    .unwrap();
    let mut days: std::collections::BTreeMap<String, Vec<[f64; 4]>> = Default::default();
    for set in json["sets"].as_array().unwrap() {
        if set["good"] != true || set["instrument"] != "automatic" {
            continue;
        }
        let day = set["reference_time"].as_str().unwrap()[..10].to_string();
        days.entry(day).or_default().push([
            f(&set["N0_nT"]).unwrap(),
            f(&set["D0_arcmin"]).unwrap(),
            f(&set["Z0_nT"]).unwrap(),
            f(&set["F0_nT"]).unwrap(),
        ]);
    }
    let observed = read["observed"].as_array().unwrap();
    assert_eq!(observed.len(), days.len(), "MagPy keeps one line per day");
    for (row, (day, sets)) in observed.iter().zip(&days) {
        assert_eq!(&row[0].as_str().unwrap()[..10], day);
        let mean = |k: usize| sets.iter().map(|v| v[k]).sum::<f64>() / sets.len() as f64;
        // The file rounds to 0.01 (nT, and minutes of arc for D, which MagPy makes degrees).
        assert!((f(&row[1]).unwrap() - mean(0)).abs() <= 0.0051, "{day} N0");
        assert!(
            (f(&row[2]).unwrap() * 60.0 - mean(1)).abs() <= 0.0051,
            "{day} D0"
        );
        assert!((f(&row[3]).unwrap() - mean(2)).abs() <= 0.0051, "{day} Z0");
        assert!((f(&row[4]).unwrap() - mean(3)).abs() <= 0.0051, "{day} F0");
    }

    let rows = runtime().block_on(async {
        let store = Store::open_read_only(db).await.unwrap();
        let range = DateRange::parse("2026-01-01", "2026-12-31").unwrap();
        load_sets(&store, &range).await.unwrap().0
    });
    let a = adopt(&rows, &AdoptFile::read(&config).unwrap()).unwrap();
    let daily: Vec<Vec<diflux_adopt::DailyValue>> = (0..4)
        .map(|c| a.components[c].fit.as_ref().unwrap().daily_values(2026))
        .collect();
    // MagPy marks a discontinuity with an empty row at the day's midnight: left out here.
    let adopted: Vec<&Json> = read["adopted"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| !r[0].as_str().unwrap().ends_with("T00:00:00"))
        .collect();
    assert_eq!(adopted.len(), 365);
    for (k, row) in adopted.iter().enumerate() {
        let ours = |c: usize| daily[c][k].value.unwrap();
        assert!(
            (f(&row[1]).unwrap() - ours(0)).abs() <= 0.0051,
            "day {}",
            k + 1
        );
        assert!(
            (f(&row[2]).unwrap() * 60.0 - ours(1)).abs() <= 0.0051,
            "day {}",
            k + 1
        );
        assert!(
            (f(&row[3]).unwrap() - ours(2)).abs() <= 0.0051,
            "day {}",
            k + 1
        );
        assert!(
            (f(&row[4]).unwrap() - ours(3)).abs() <= 0.0051,
            "day {}",
            k + 1
        );
        let flag = if daily[0][k].continuity == diflux_adopt::Continuity::Discontinuous {
            "d"
        } else {
            "c"
        };
        assert_eq!(row[6], flag, "day {}", k + 1);
    }
    // Several sets a day went into those daily lines.
    let good = rows.iter().filter(|r| r.is_good()).count();
    assert!(
        good > days.len(),
        "several sets a day: {good} sets, {} days",
        days.len()
    );
}

#[test]
fn magpy_reads_the_iaga2002_writers_samples() {
    let Some(python) = magpy_python() else {
        return;
    };
    let mut header = Header::default();
    for (k, v) in [
        "IAGA-2002",
        "difluxd test",
        "Test Station",
        "TST",
        "48.265",
        "16.318",
        "1045",
        "HEZF",
        "HEZ",
        "1-second",
        "1-second (instantaneous)",
        "variation",
    ]
    .iter()
    .enumerate()
    {
        header.mandatory[k] = v.to_string();
    }
    header.comments = vec!["written by difluxd's IAGA-2002 writer".into()];
    let t0: jiff::Timestamp = "2026-03-01T00:00:00Z".parse().unwrap();
    let samples: Vec<Sample> = (0..120)
        .filter(|k| k % 17 != 5)
        .map(|k| {
            let x = f64::from(k);
            Sample {
                time: t0 + jiff::SignedDuration::from_secs(i64::from(k)),
                values: [
                    Value::Number(20_912.0 + 0.37 * x),
                    if k == 7 {
                        Value::Missing
                    } else {
                        Value::Number(-12.5 + 0.01 * x)
                    },
                    Value::Number(43_021.55 - 0.2 * x),
                    if k % 10 == 0 {
                        Value::Number(48_031.0 + 0.11 * x)
                    } else {
                        Value::NotObserved
                    },
                ],
            }
        })
        .collect();
    let file = IagaFile {
        header,
        columns: ["TSTH".into(), "TSTE".into(), "TSTZ".into(), "TSTF".into()],
        elements: ['H', 'E', 'Z', 'F'],
        samples,
        truncated: None,
    };
    let path = tmp("iaga").join("tst20260301vsec.sec");
    std::fs::write(&path, iaga2002::write(&file).unwrap()).unwrap();
    let read = magpy(&python, "read_iaga.py", &[&path]);
    assert_eq!(read["station"], "TST");
    let got = read["samples"].as_array().unwrap();
    assert_eq!(got.len(), file.samples.len());
    for (row, sample) in got.iter().zip(&file.samples) {
        let t: jiff::Timestamp =
            format!("{}Z", row[0].as_str().unwrap().trim_end_matches("+00:00"))
                .parse()
                .unwrap();
        assert_eq!(t, sample.time);
        for c in 0..4 {
            // The file holds two decimals.
            let written = sample.values[c]
                .number()
                .map(|v| format!("{v:.2}").parse::<f64>().unwrap());
            assert_eq!(f(&row[c + 1]), written, "{} column {c}", sample.time);
        }
    }
}

#[test]
fn a_blv_written_by_magpy_passes_check_blv() {
    let Some(python) = magpy_python() else {
        return;
    };
    let data = root().join("tests/data/magpy");
    let dir = tmp("magpy-blv");
    let written = magpy(
        &python,
        "write_blv.py",
        &[
            &data.join("difiles/example6a.txt"),
            &data.join("difiles/example6b.txt"),
            &data.join("variometer/wic20180829vsec.sec"),
            Path::new("WIC"),
            &dir,
        ],
    );
    let path = PathBuf::from(written.as_str().unwrap());
    let out = success(&difluxd(&["check-blv", s(&path)], None));
    assert!(
        out.contains("IBFV2.00 HDZF WIC 2018: 2 observed, 365 adopted days"),
        "{out}"
    );
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(blv::check(&text, CheckOptions { full_year: true }).is_ok());
}

#[test]
fn magpy_and_difluxd_reduce_the_wic_di_files_alike() {
    let Some(python) = magpy_python() else {
        return;
    };
    let data = root().join("tests/data/magpy");
    let vario = data.join("variometer/wic20180829vsec.sec");
    for file in ["example6a.txt", "example6b.txt"] {
        let di = data.join("difiles").join(file);
        let theirs = magpy(&python, "di_analysis.py", &[&di, &vario]);
        let db = tmp(file).join("manual.sqlite");
        let ours: Json = serde_json::from_str(&success(&difluxd(
            &[
                "import-magpy",
                s(&di),
                "--db",
                s(&db),
                "--variometer-dir",
                s(&data.join("variometer")),
                "--iaga",
                "WIC",
            ],
            None,
        )))
        .unwrap();
        let b = &ours["imported"][0]["baseline"];
        let dn0 = f(&b["N0_nT"]).unwrap() - f(&theirs["H_base_nT"]).unwrap();
        let dd0 = (f(&b["D0_deg"]).unwrap() - f(&theirs["D_base_deg"]).unwrap()) * 3600.0;
        let dz0 = f(&b["Z0_nT"]).unwrap() - f(&theirs["Z_base_nT"]).unwrap();
        let k = f(&ours["imported"][0]["fluxgate_scale"]["value"]).unwrap();
        println!(
            "{file}: ours − MagPy: N0 {dn0:+.3} nT, D0 {dd0:+.2}″, Z0 {dz0:+.3} nT; scale value \
             ours {k:.4} (1/k {:.4}), MagPy {:.4}",
            1.0 / k,
            f(&theirs["scale_value"]).unwrap()
        );
        assert!(
            dn0.abs() < 0.1 && dz0.abs() < 0.1,
            "{file}: N0 {dn0} Z0 {dz0}"
        );
        assert!(dd0.abs() < 1.0, "{file}: D0 {dd0}″");
    }
}
