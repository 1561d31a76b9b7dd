//! `scalar.source = "files"`: F for every reading from the station's scalar IAGA-2002 files.
//! Missing, stale or interrupted files end in a clear message naming the file and the time and
//! a recorded failed attempt, never in a stored baseline.

use crate::support::{attempt, config_for, nothing_stored};
use diflux_config::{Cadence, Config, FilePattern, Scalar, ScalarSource};
use diflux_formats::iaga2002::{self, Header, IagaFile, Sample, Value};
use diflux_model::time::timestamp;
use diflux_station::observation::Outcome;
use diflux_station::{Stage, describe};
use diflux_store::{ReadingKind, Status};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Writes a scalar magnetometer's daily IAGA-2002 files for station SIM into `dir`, named by
/// `pattern` (the configuration's syntax): one sample every cadence from `from` to `to` (Unix
/// seconds), F = `f(t)` (`None`: coded missing), the vector columns not observed. Each file is
/// replaced whole (written beside it, then renamed): a reader never sees half of one.
fn write_scalar_files(
    dir: &Path,
    pattern: &str,
    cadence: Cadence,
    from: f64,
    to: f64,
    f: impl Fn(f64) -> Option<f64>,
) {
    std::fs::create_dir_all(dir).unwrap();
    let pattern = FilePattern::parse(pattern).unwrap();
    let step = cadence.interval().as_secs();
    let mut days: BTreeMap<jiff::civil::Date, Vec<Sample>> = BTreeMap::new();
    let mut second = (from as i64).div_euclid(step) * step + step;
    while (second as f64) <= to {
        let time = jiff::Timestamp::from_second(second).unwrap();
        let day = jiff::tz::TimeZone::UTC.to_datetime(time).date();
        let value = f(second as f64).map_or(Value::Missing, Value::Number);
        days.entry(day).or_default().push(Sample {
            time,
            values: [
                Value::NotObserved,
                Value::NotObserved,
                Value::NotObserved,
                value,
            ],
        });
        second += step;
    }
    let interval = match cadence {
        Cadence::Second => "1-second (instantaneous)",
        Cadence::Minute => "1-minute",
    };
    for (day, samples) in days {
        let mandatory = [
            "IAGA-2002",
            "test helper",
            "Simulated Station",
            "SIM",
            "48.265",
            "16.318",
            "1045",
            "XYZF",
            "F",
            "1 second",
            interval,
            "variation",
        ]
        .map(String::from);
        let file = IagaFile {
            header: Header {
                mandatory,
                other: vec![],
                comments: vec!["Overhauser magnetometer at its own pier.".into()],
            },
            columns: ["SIMX", "SIMY", "SIMZ", "SIMF"].map(String::from),
            elements: ['X', 'Y', 'Z', 'F'],
            samples,
            truncated: None,
        };
        let path = pattern.path(dir, day, "SIM");
        let part = path.with_extension("part");
        std::fs::write(&part, iaga2002::write(&file).unwrap()).unwrap();
        std::fs::rename(&part, &path).unwrap();
    }
}

/// The bench's station with F from the files in `dir`.
fn with_scalar_files(
    bench: &crate::support::Bench,
    dir: &Path,
    cadence: Cadence,
    file_pattern: Option<&str>,
) -> Config {
    let mut config = config_for(bench);
    config.scalar = Scalar {
        source: ScalarSource::Files,
        directory: Some(dir.to_path_buf()),
        file_pattern: file_pattern.map(String::from),
        cadence: Some(cadence),
        max_staleness_s: 300.0,
    };
    assert_eq!(config.check(), vec![]);
    config
}

/// The file the configuration names for the UTC day of Unix time `t`.
fn file_for(pattern: &str, t: f64) -> PathBuf {
    let day = jiff::tz::TimeZone::UTC.to_datetime(timestamp(t)).date();
    PathBuf::from(FilePattern::parse(pattern).unwrap().file_name(day, "SIM"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_reading_takes_its_f_from_the_scalar_files() {
    let bench = crate::support::start("scalar-files", 20.0).await;
    let truth = bench.sim.truth();
    let start = bench.sim.clock().now_s();
    // The files read this much more than the magnetometer on the device bus, so that F from
    // the files cannot be mistaken for the device's.
    const OFFSET_NT: f64 = 7.0;
    let dir = bench.dir.path().join("scalar-files");
    let pattern = Cadence::Minute.default_pattern();
    // One-minute files written as a station's logger writes them: behind the clock (here by
    // 30 s), so that the last readings' F is only there some time after the sequence ends.
    let write_upto = {
        let (dir, truth) = (dir.clone(), truth.clone());
        move |now: f64| {
            write_scalar_files(
                &dir,
                pattern,
                Cadence::Minute,
                start - 1800.0,
                now - 30.0,
                |t| Some(truth.scalar_at(t) + OFFSET_NT),
            )
        }
    };
    write_upto(start);
    let writing = Arc::new(AtomicBool::new(true));
    let writer = {
        let (writing, clock) = (writing.clone(), bench.sim.clock());
        std::thread::spawn(move || {
            while writing.load(Ordering::Relaxed) {
                write_upto(clock.now_s());
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        })
    };
    let config = with_scalar_files(&bench, &dir, Cadence::Minute, None);
    let (outcome, store) = attempt(&bench, &config, "files.sqlite").await;
    writing.store(false, Ordering::Relaxed);
    writer.join().unwrap();
    let Outcome::Complete {
        id,
        sets,
        prediction,
        ..
    } = outcome
    else {
        panic!("{outcome:?}")
    };
    // The first night points with the files' newest F (30 s behind the clock) at the DI pier.
    let f_newest = truth.scalar_at(start - 30.0) + OFFSET_NT + config.pier.delta_f_nt;
    assert!(
        (f_newest - 50_000.0).abs() > 2.0,
        "the test cannot tell the files' F from the fallback"
    );
    assert!(
        (prediction.intensity - f_newest).abs() < 1.0,
        "predicted F {} vs the files' newest {f_newest}",
        prediction.intensity
    );
    for set in &sets {
        let r = set.exact.as_ref().expect("the set reduces");
        // F at the DI pier = the files' F + ΔF; the simulator's true F is OFFSET_NT lower.
        let f_true = truth.field_at(r.reference_time).intensity;
        assert!(
            (r.field.intensity - f_true - OFFSET_NT).abs() < 0.5,
            "F {} vs true {f_true}",
            r.field.intensity
        );
        for reading in &set.record.readings {
            let m = &reading.measurement;
            let f = m.scalar_nt.expect("F for every reading");
            // Interpolated between the minutes either side (written to 0.01 nT).
            let t0 = (m.time / 60.0).floor() * 60.0;
            let (f0, f1) = (truth.scalar_at(t0), truth.scalar_at(t0 + 60.0));
            let want = f0 + (f1 - f0) * (m.time - t0) / 60.0 + OFFSET_NT;
            assert!(
                (f - want).abs() < 0.01,
                "{}: {f} vs {want}",
                reading.position
            );
        }
    }
    // The values used are the ones stored with the raw readings.
    let stored = store.observation(id).await.unwrap().unwrap();
    let readings: Vec<_> = stored
        .sets
        .iter()
        .flat_map(|s| &s.readings)
        .filter(|r| {
            matches!(
                r.kind,
                ReadingKind::Declination | ReadingKind::Inclination | ReadingKind::Scale
            )
        })
        .collect();
    let used: Vec<_> = sets
        .iter()
        .flat_map(|s| &s.record.readings)
        .map(|r| r.measurement.scalar_nt)
        .collect();
    assert_eq!(
        readings.iter().map(|r| r.scalar_f_nt).collect::<Vec<_>>(),
        used
    );
    assert!(store.last_good_result().await.unwrap().is_some());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_or_stale_scalar_file_fails_the_pre_check() {
    let bench = crate::support::start("scalar-missing", 20.0).await;
    let dir = bench.dir.path().join("scalar-files");
    std::fs::create_dir_all(&dir).unwrap();
    let pattern = "{iaga}%Y%m%dpsec.sec";
    let config = with_scalar_files(&bench, &dir, Cadence::Second, Some(pattern));

    let (outcome, store) = attempt(&bench, &config, "missing.sqlite").await;
    match outcome {
        Outcome::Failed { stage, error } => {
            let reason = describe(&error);
            assert_eq!(stage, Stage::PreCheck);
            assert!(reason.starts_with("scalar: no F in "), "{reason}");
            let today = file_for(pattern, bench.sim.clock().now_s());
            assert!(
                reason.contains(&dir.join(today).display().to_string()),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);

    // A file whose newest F is an hour old.
    let now = bench.sim.clock().now_s();
    write_scalar_files(&dir, pattern, Cadence::Second, now - 5400.0, now, |t| {
        (t < now - 3600.0).then_some(48_000.0)
    });
    let (outcome, store) = attempt(&bench, &config, "stale.sqlite").await;
    match outcome {
        Outcome::Failed { stage, error } => {
            let reason = describe(&error);
            assert_eq!(stage, Stage::PreCheck);
            assert!(reason.starts_with("scalar: newest F at "), "{reason}");
            assert!(reason.contains("s old (limit 300 s)"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gap_in_the_scalar_files_fails_the_observation_and_stores_no_baseline() {
    let bench = crate::support::start("scalar-gap", 20.0).await;
    let truth = bench.sim.truth();
    let now = bench.sim.clock().now_s();
    let dir = bench.dir.path().join("scalar-files");
    let pattern = "{iaga}%Y%m%dpsec.sec";
    // Fresh when the observation starts, then an outage of an hour and a half.
    write_scalar_files(
        &dir,
        pattern,
        Cadence::Second,
        now - 600.0,
        now + 7200.0,
        |t| (t <= now || t >= now + 5400.0).then(|| truth.scalar_at(t)),
    );
    let config = with_scalar_files(&bench, &dir, Cadence::Second, Some(pattern));
    let (outcome, store) = attempt(&bench, &config, "gap.sqlite").await;
    match outcome {
        Outcome::Failed { stage, error } => {
            let reason = describe(&error);
            assert_eq!(stage, Stage::Scalar);
            assert!(reason.starts_with("scalar: no F at "), "{reason}");
            let file = file_for(pattern, now);
            assert!(
                reason.contains(&file.display().to_string()),
                "{reason} does not name {}",
                file.display()
            );
            assert!(reason.ends_with("(set 1, reading D1)"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(nothing_stored(&store).await, 1);
    let last = store.last_observation().await.unwrap().unwrap();
    assert_eq!(last.status, Status::Failed);
}
