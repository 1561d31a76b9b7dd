//! Parsing and checking the daemon configuration: every error class names its key.

use diflux_config::{
    Cadence, Config, ConfigError, Document, FilePattern, Location, Orientation, PositionOrder,
    Quality, SIMULATED_TOML, ScalarSource,
};
use diflux_schedule::{DisturbanceAction, MissedRunPolicy};
use jiff::civil::date;

const EXAMPLE_TOML: &str = include_str!("../../../config/station.example.toml");

/// Parses `text`, expecting failure, and returns the errors.
fn errors(text: &str) -> ConfigError {
    match Config::from_toml(text) {
        Ok(_) => panic!("expected errors for:\n{text}"),
        Err(e) => e,
    }
}

/// The simulated configuration with one substring replaced (which must occur).
fn edit(from: &str, to: &str) -> String {
    assert!(
        SIMULATED_TOML.contains(from),
        "{from:?} not in simulated.toml"
    );
    SIMULATED_TOML.replacen(from, to, 1)
}

/// The simulated configuration as a table, changed by `f`, written back to TOML.
fn with_table(f: impl FnOnce(&mut toml::Table)) -> String {
    let mut t: toml::Table = SIMULATED_TOML.parse().unwrap();
    f(&mut t);
    toml::to_string(&t).unwrap()
}

fn section<'a>(t: &'a mut toml::Table, name: &str) -> &'a mut toml::Table {
    t.get_mut(name).unwrap().as_table_mut().unwrap()
}

#[test]
fn simulated_config_is_valid_and_built_in() {
    let c = Config::simulated();
    assert!(c.check().is_empty());
    assert_eq!(c.station.iaga_code, "SIM");
    assert_eq!(c.variometer.orientation, Orientation::Hez);
    assert_eq!(c.scalar.source, ScalarSource::Device);
    assert_eq!(c.source_text(), SIMULATED_TOML);
    // Written back out, it parses to the same configuration.
    let again = Config::from_toml(&c.to_toml()).unwrap();
    assert_eq!(again.station, c.station);
    assert_eq!(again.schedule, c.schedule);
    assert_eq!(again.plan, c.plan);
    assert_eq!(again.instrument, c.instrument);
}

#[test]
fn example_config_is_valid() {
    let c = Config::from_toml(EXAMPLE_TOML).unwrap_or_else(|e| panic!("{e}"));
    assert!(c.check().is_empty());
    assert_eq!(c.variometer.orientation, Orientation::Xyz);
    assert_eq!(c.variometer.cadence, Cadence::Second);
    assert_eq!(c.schedule.missed, MissedRunPolicy::RunLatest);
    c.schedule().unwrap();
}

#[test]
fn defaults_fill_optional_keys() {
    let text = with_table(|t| {
        section(t, "instrument").remove("settle_time_s");
        section(t, "instrument").remove("stop_band_arcmin");
        section(t, "mark").remove("scan_steps");
        section(t, "schedule").remove("disturbance");
        section(t, "schedule").remove("missed");
        section(t, "plan").remove("sets_per_observation");
        t.remove("database");
        t.remove("logging");
        t.remove("devices");
        t.remove("sim");
    });
    let c = Config::from_toml(&text).unwrap();
    assert_eq!(c.instrument.settle_time_s, 3.0);
    assert_eq!(c.instrument.stop_band_arcmin, 10.0);
    assert_eq!(c.mark.scan_steps, 31);
    assert_eq!(c.schedule.disturbance.action, DisturbanceAction::Off);
    assert_eq!(c.schedule.missed, MissedRunPolicy::RunLatest);
    assert_eq!(c.plan.sets_per_observation, 1);
    assert_eq!(c.database.path, std::path::PathBuf::from("difluxd.sqlite"));
    assert_eq!(c.logging.level, "info");
}

#[test]
fn quality_limits_are_keys_with_todays_defaults_and_checked_ranges() {
    let defaults = Quality {
        max_residual_rms_nt: 1.0,
        max_offset_difference_nt: 2.0,
        max_epsilon_z_difference_nt: 3.0,
        max_baseline_jump_nt: 5.0,
        max_scale_difference: 0.001,
    };
    assert_eq!(Quality::default(), defaults);
    assert_eq!(Config::simulated().quality, defaults);
    let c = Config::from_toml(&with_table(|t| {
        t.remove("quality");
    }))
    .unwrap();
    assert_eq!(c.quality, defaults);
    let c = Config::from_toml(&with_table(|t| {
        let q = section(t, "quality");
        q.clear();
        q.insert("max_baseline_jump_nt".into(), 8.into());
    }))
    .unwrap();
    assert_eq!(
        c.quality,
        Quality {
            max_baseline_jump_nt: 8.0,
            ..defaults
        }
    );

    let e = errors(&edit("max_baseline_jump_nt", "max_baseline_jump"));
    assert_eq!(e.paths(), ["quality.max_baseline_jump"]);
    assert!(
        e.to_string()
            .contains("unknown field `max_baseline_jump`, expected one of `max_residual_rms_nt`"),
        "{e}"
    );

    let e = errors(&with_table(|t| {
        let q = section(t, "quality");
        q.insert("max_residual_rms_nt".into(), 0.into());
        q.insert("max_offset_difference_nt".into(), f64::NAN.into());
        q.insert("max_epsilon_z_difference_nt".into(), (-3.0).into());
        q.insert("max_baseline_jump_nt".into(), 1e6.into());
        q.insert("max_scale_difference".into(), 0.0.into());
    }));
    assert_eq!(
        e.paths(),
        [
            "quality.max_residual_rms_nt",
            "quality.max_offset_difference_nt",
            "quality.max_epsilon_z_difference_nt",
            "quality.max_baseline_jump_nt",
            "quality.max_scale_difference",
        ],
        "{e}"
    );
    let msg = e.to_string();
    for want in [
        "quality.max_residual_rms_nt: 0 nT must be greater than 0 and at most 100 nT",
        "quality.max_offset_difference_nt: NaN is not a finite number",
        "quality.max_epsilon_z_difference_nt: -3 nT must be greater than 0 and at most 1000 nT",
        "quality.max_baseline_jump_nt: 1000000 nT must be greater than 0 and at most 10000 nT",
        "quality.max_scale_difference: 0 must be greater than 0 and at most 0.5",
    ] {
        assert!(msg.contains(want), "missing {want:?} in:\n{msg}");
    }
    assert!(e.issues.iter().all(|x| x.location.is_some()), "{e}");
}

#[test]
fn toml_syntax_errors_give_line_and_column() {
    let e = errors(&edit("[instrument]\n", "[instrument\n"));
    assert_eq!(e.issues.len(), 1);
    let msg = e.to_string();
    assert!(msg.starts_with("line 15, column 12: "), "{msg}");
    assert!(msg.contains("unclosed table"), "{msg}");

    let e = errors(&edit("residual_sign = 1", "residual_sign = = 1"));
    assert_eq!(e.issues[0].location.map(|l| l.line), Some(17), "{e}");
}

#[test]
fn unknown_keys_are_errors_at_every_level() {
    let e = errors(&format!("colour = \"blue\"\n{SIMULATED_TOML}"));
    assert_eq!(e.paths(), ["colour"]);
    assert!(
        e.to_string()
            .starts_with("colour: unknown field `colour`, expected one of `station`")
    );
    assert_eq!(e.issues[0].location, Some(Location { line: 1, column: 1 }));

    let e = errors(&edit(
        "residual_sign = 1\n",
        "residual_sign = 1\nresidual_sing = 1\n",
    ));
    assert_eq!(e.paths(), ["instrument.residual_sing"]);
    assert!(
        e.to_string()
            .contains("expected one of `fluxgate_linear_range_nt`, `residual_sign`")
    );

    let e = errors(&edit(
        "action = \"postpone\"",
        "action = \"postpone\"\nthreshold = 3",
    ));
    assert_eq!(e.paths(), ["schedule.disturbance.threshold"]);

    let e = errors(&edit("declination_deg", "declination = 1\ndeclination_deg"));
    assert_eq!(e.paths(), ["plan.first_night.declination"]);
}

#[test]
fn the_merged_fluxgate_polarity_is_refused_with_the_sign_to_use() {
    let fluxgate = "serial = { port = \"/tmp/diflux-sim/fluxgate\" }\n";
    let e = errors(&edit(fluxgate, &format!("{fluxgate}polarity = -1\n")));
    assert_eq!(e.paths(), ["devices.fluxgate.polarity"]);
    let msg = e.to_string();
    assert!(
        msg.contains("the sign of the fluxgate output is instrument.residual_sign alone")
            && msg.contains(
                "set instrument.residual_sign = -1 (instrument.residual_sign 1 times polarity -1"
            ),
        "{msg}"
    );
    let line = SIMULATED_TOML[..SIMULATED_TOML.find(fluxgate).unwrap()]
        .matches('\n')
        .count()
        + 2;
    assert_eq!(e.issues[0].location.map(|l| l.line), Some(line), "{e}");

    // Two flips cancel; a polarity of 1 is still refused (the key is gone).
    let text = edit(fluxgate, &format!("{fluxgate}polarity = -1\n")).replacen(
        "residual_sign = 1",
        "residual_sign = -1",
        1,
    );
    let msg = errors(&text).to_string();
    assert!(msg.contains("set instrument.residual_sign = 1 "), "{msg}");
    let msg = errors(&edit(fluxgate, &format!("{fluxgate}polarity = 1\n"))).to_string();
    assert!(msg.contains("set instrument.residual_sign = 1 "), "{msg}");
    let msg = errors(&edit(
        fluxgate,
        &format!("{fluxgate}polarity = \"reversed\"\n"),
    ))
    .to_string();
    assert!(
        msg.contains("set instrument.residual_sign to the sign of the probe as mounted"),
        "{msg}"
    );
}

#[test]
fn wrong_types_and_missing_keys_name_the_key() {
    let e = errors(&edit("times = [\"01:00\", \"03:00\"]", "times = \"01:00\""));
    assert_eq!(e.paths(), ["schedule.times"]);
    assert!(
        e.to_string()
            .contains("invalid type: string \"01:00\", expected a sequence")
    );

    let e = errors(&edit(
        "times = [\"01:00\", \"03:00\"]",
        "times = [\"01:00\", 3]",
    ));
    assert_eq!(e.paths(), ["schedule.times[1]"]);

    let e = errors(&edit("orientation = \"HEZ\"", "orientation = \"HDZ\""));
    assert_eq!(e.paths(), ["variometer.orientation"]);
    assert!(
        e.to_string()
            .contains("unknown variant `HDZ`, expected `HEZ` or `XYZ`")
    );

    let e = errors(&edit("residual_sign = 1\n", ""));
    assert_eq!(e.paths(), ["instrument"]);
    assert!(e.to_string().contains("missing field `residual_sign`"));

    let e = errors(&with_table(|t| {
        t.remove("pier");
    }));
    assert!(e.to_string().contains("missing field `pier`"), "{e}");

    let e = errors(&edit("scan_steps = 31", "scan_steps = -3"));
    assert_eq!(e.paths(), ["mark.scan_steps"]);
}

#[test]
fn mark_scan_keys_have_defaults_and_ranges() {
    let c = Config::from_toml(&with_table(|t| {
        let m = section(t, "mark");
        for key in ["fine_scan_width_arcmin", "fine_scan_steps", "settle_time_s"] {
            m.remove(key);
        }
    }))
    .unwrap();
    assert_eq!(
        (
            c.mark.fine_scan_width_arcmin,
            c.mark.fine_scan_steps,
            c.mark.settle_time_s
        ),
        (6.0, 7, 0.5)
    );
    assert_eq!(
        c.mark,
        Config::simulated().mark,
        "simulated.toml sets the defaults"
    );

    let e = errors(&with_table(|t| {
        let m = section(t, "mark");
        m.insert("fine_scan_width_arcmin".into(), 0.0.into());
        m.insert("fine_scan_steps".into(), 2.into());
        m.insert("settle_time_s".into(), (-1.0).into());
    }));
    assert_eq!(
        e.paths(),
        [
            "mark.fine_scan_width_arcmin",
            "mark.fine_scan_steps",
            "mark.settle_time_s"
        ]
    );
    let msg = e.to_string();
    assert!(
        msg.contains("mark.settle_time_s: -1 s is outside the allowed range 0 to 600 s"),
        "{msg}"
    );

    // The fine window must be narrower than the wide scan it falls back to.
    let e = errors(&edit(
        "fine_scan_width_arcmin = 6.0",
        "fine_scan_width_arcmin = 30.0",
    ));
    assert_eq!(e.paths(), ["mark.fine_scan_width_arcmin"]);
    assert!(
        e.to_string()
            .contains("narrower than mark.scan_width_arcmin"),
        "{e}"
    );
}

#[test]
fn bad_schedule_time_is_reported_with_index_and_line() {
    let e = errors(&edit(
        "times = [\"01:00\", \"03:00\"]",
        "times = [\"01:00\", \"25:00\"]",
    ));
    assert_eq!(
        e.to_string(),
        "schedule.times[1]: \"25:00\" is not a valid time: hour 25 is outside 0-23 (line 48, column 19)"
    );
    let e = errors(&edit(
        "times = [\"01:00\", \"03:00\"]",
        "times = [\"0 1 * * MON-XYZ\"]",
    ));
    assert_eq!(e.paths(), ["schedule.times[0]"]);
    let e = errors(&edit("times = [\"01:00\", \"03:00\"]", "times = []"));
    assert_eq!(e.paths(), ["schedule.times"]);
}

#[test]
fn check_reports_all_problems_at_once() {
    let text = with_table(|t| {
        let s = section(t, "station");
        s.insert("iaga_code".into(), "sim".into());
        s.insert("latitude_deg".into(), 91.0.into());
        s.insert("timezone".into(), "Europe/Atlantis".into());
        s.insert("name".into(), "x".repeat(50).into());
        let i = section(t, "instrument");
        i.insert("residual_sign".into(), 0.into());
        i.insert("fluxgate_linear_range_nt".into(), (-5.0).into());
        i.insert("max_tilt_arcsec".into(), f64::NAN.into());
        section(t, "mark").insert("azimuth_deg".into(), 360.0.into());
        section(t, "mark").insert("scan_steps".into(), 2.into());
        section(t, "pier").insert("delta_f_nt".into(), 5000.0.into());
        section(t, "variometer").insert("file_pattern".into(), "{iaga}.sec".into());
        section(t, "scalar").insert("directory".into(), "/data/f".into());
        let sch = section(t, "schedule");
        sch.insert(
            "times".into(),
            toml::Value::Array(vec!["01:00".into(), "24:30".into(), "0 0 31 2 *".into()]),
        );
        sch.insert("retry_interval_min".into(), 90.into());
        let d = sch.get_mut("disturbance").unwrap().as_table_mut().unwrap();
        d.insert("postpone_max_min".into(), 10.into());
        section(t, "plan").insert("sets_per_observation".into(), 0.into());
        section(t, "plan")
            .get_mut("first_night")
            .unwrap()
            .as_table_mut()
            .unwrap()
            .insert("inclination_deg".into(), 95.0.into());
        section(t, "logging").insert("level".into(), "info,diflux=loud".into());
    });
    let e = errors(&text);
    assert_eq!(
        e.paths(),
        [
            "station.name",
            "station.iaga_code",
            "station.latitude_deg",
            "station.timezone",
            "instrument.fluxgate_linear_range_nt",
            "instrument.residual_sign",
            "instrument.max_tilt_arcsec",
            "mark.azimuth_deg",
            "mark.scan_steps",
            "pier.delta_f_nt",
            "variometer.file_pattern",
            "scalar.directory",
            "schedule.times[1]",
            "schedule.times[2]",
            "schedule.retry_interval_min",
            "schedule.disturbance.postpone_max_min",
            "plan.sets_per_observation",
            "plan.first_night.inclination_deg",
            "logging.level",
        ],
        "{e}"
    );
    let msg = e.to_string();
    for want in [
        "station.latitude_deg: 91 ° is outside the allowed range -90 to 90 °",
        "instrument.residual_sign: 0 must be 1 or -1",
        "station.iaga_code: \"sim\" is not a three-letter upper-case IAGA code",
        "scalar.directory: is only used with scalar.source = \"files\", not \"device\"",
        "schedule.retry_interval_min: 90 min is longer than schedule.retry_window_min (60 min)",
        "logging.level: \"diflux=loud\": \"loud\" is not a level",
        "variometer.file_pattern: \"{iaga}.sec\" is not a usable file name pattern: daily files need the date",
        "instrument.max_tilt_arcsec: NaN is not a finite number",
    ] {
        assert!(msg.contains(want), "missing {want:?} in:\n{msg}");
    }
    // Every error in the file is located.
    assert!(e.issues.iter().all(|x| x.location.is_some()), "{e}");
}

#[test]
fn scalar_files_need_directory_and_cadence() {
    let text = edit("source = \"device\"", "source = \"files\"");
    let e = errors(&text);
    assert_eq!(e.paths(), ["scalar.directory", "scalar.cadence"]);
    let ok = edit(
        "source = \"device\"",
        "source = \"files\"\ndirectory = \"/data/f\"\ncadence = \"minute\"",
    );
    let c = Config::from_toml(&ok).unwrap();
    assert_eq!(c.scalar.cadence, Some(Cadence::Minute));
}

#[test]
fn load_names_the_file() {
    let dir = std::env::temp_dir().join(format!("diflux-config-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("nope.toml");
    let msg = Config::load(&missing).unwrap_err().to_string();
    assert!(
        msg.starts_with(&format!("{}: cannot read the file:", missing.display())),
        "{msg}"
    );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, edit("residual_sign = 1", "residual_sign = 2")).unwrap();
    let msg = Config::load(&bad).unwrap_err().to_string();
    assert_eq!(
        msg,
        format!(
            "{}: instrument.residual_sign: 2 must be 1 or -1 (the sign of the probe's output, \
             fixed by its wiring) (line 17, column 17)",
            bad.display()
        )
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn path_problems_are_located_and_reported_with_the_values() {
    let dir = std::env::temp_dir().join(format!("diflux-config-test-{}", std::process::id()));
    let text = edit(
        "directory = \"difluxd-sim/variometer\"",
        &format!(
            "directory = {:?}",
            dir.join("missing").display().to_string()
        ),
    );
    let document = Document::parse(&text).unwrap();
    // The values alone are fine: the file may be meant for another machine.
    Config::from_document(&document).unwrap();
    let e = Config::from_document_for_this_machine(&document)
        .unwrap_err()
        .in_file(std::path::Path::new("station.toml"));
    assert_eq!(e.paths(), ["variometer.directory"]);
    assert!(
        e.to_string()
            .starts_with("station.toml: variometer.directory: "),
        "{e}"
    );
    assert_eq!(e.issues[0].location.map(|l| l.line), Some(38));

    // A bad value and a missing directory are reported together; an empty path once.
    let text = text
        .replacen("residual_sign = 1", "residual_sign = 2", 1)
        .replacen("path = \"difluxd-sim.sqlite\"", "path = \"\"", 1);
    let e = Config::from_document_for_this_machine(&Document::parse(&text).unwrap()).unwrap_err();
    assert_eq!(
        e.paths(),
        [
            "instrument.residual_sign",
            "database.path",
            "variometer.directory"
        ]
    );
    assert_eq!(e.issues[1].reason, "must not be empty");
}

#[test]
fn check_paths_looks_at_the_file_system() {
    let dir = std::env::temp_dir().join(format!("diflux-config-paths-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("var")).unwrap();
    let mut c = Config::simulated();
    c.variometer.directory = dir.join("var");
    c.database.path = dir.join("db.sqlite");
    assert!(c.check_paths().is_empty(), "{:?}", c.check_paths());
    c.variometer.directory = dir.join("missing");
    c.database.path = dir.join("nodir/db.sqlite");
    let paths: Vec<String> = c.check_paths().into_iter().map(|e| e.path).collect();
    assert_eq!(paths, ["variometer.directory", "database.path"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn derived_policies() {
    let c = Config::simulated();
    let s = c.schedule().unwrap();
    assert_eq!(s.exprs().len(), 2);
    // 01:00 Europe/Vienna (CET in December) is 00:00 UTC.
    let next = s.next_after("2026-12-12T08:00Z".parse().unwrap()).unwrap();
    assert_eq!(next, "2026-12-13T00:00Z".parse().unwrap());
    let r = c.retry_policy();
    assert_eq!(
        (r.interval.as_secs(), r.window.as_secs(), r.max_attempts),
        (600, 3600, 3)
    );
    let (d, window) = c.disturbance_policy();
    assert_eq!(d.action, DisturbanceAction::Postpone);
    assert_eq!(window.as_secs(), 1800);
    let (m, w) = c.missed_policy();
    assert_eq!((m, w.as_secs()), (MissedRunPolicy::RunLatest, 7200));
}

#[test]
fn file_patterns() {
    let p = Config::simulated().variometer.pattern().unwrap();
    assert_eq!(
        p.file_name(date(2026, 12, 12), "SIM"),
        "sim20261212vsec.sec"
    );
    let p = FilePattern::parse("%Y/{IAGA}%y%j.min").unwrap();
    assert_eq!(p.file_name(date(2026, 2, 3), "sim"), "2026/SIM26034.min");
    assert_eq!(
        p.path(std::path::Path::new("/data"), date(2026, 2, 3), "sim"),
        std::path::PathBuf::from("/data/2026/SIM26034.min")
    );
    assert_eq!(
        FilePattern::parse("100%%_%Y%m%d")
            .unwrap()
            .file_name(date(2026, 1, 5), "x"),
        "100%_20260105"
    );
    for (bad, why) in [
        ("", "it is empty"),
        ("/abs/%Y%m%d", "relative"),
        ("../%Y%m%d", ".."),
        ("%Y%m%H", "%H is not supported"),
        ("%Y%m%d%", "lone %"),
        ("{station}%Y%m%d", "braces"),
        ("%Y%m.sec", "daily files need the date"),
    ] {
        let e = FilePattern::parse(bad).unwrap_err().to_string();
        assert!(e.contains(why), "{bad:?}: {e}");
    }
}

#[test]
fn the_other_sections_are_valid_for_their_owners() {
    // The example's [devices] is a real installation's, with a laser mark detector.
    let example = Document::parse(EXAMPLE_TOML).unwrap();
    let devices = example.section("devices").expect("a [devices] section");
    let devices =
        diflux_devices::DevicesConfig::from_section(&devices).unwrap_or_else(|e| panic!("{e}"));
    assert!(devices.mark_detector.is_some());
    assert!(example.section("sim").is_none());

    // The simulated station's [devices] are those of the standalone simulator, for
    // `difluxd probe`; its [sim] is empty, the simulator's defaults.
    let simulated = Document::parse(SIMULATED_TOML).unwrap();
    diflux_devices::DevicesConfig::from_section(&simulated.section("devices").unwrap())
        .unwrap_or_else(|e| panic!("{e}"));
    let sim = diflux_sim::SimConfig::from_section(&simulated.section("sim").unwrap())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sim, diflux_sim::SimConfig::default());
}

#[test]
fn the_daemon_sections_accept_the_other_sections_without_reading_them() {
    // A bad [devices] or [sim] value is its owner's to report, not the daemon's.
    let text = edit("[sim]", "[sim]\nseed = \"not a number\"").replacen(
        "unit = 1 }",
        "unit = 1, colour = 3 }",
        1,
    );
    Config::from_toml(&text).unwrap_or_else(|e| panic!("{e}"));
    // Written back, the daemon's sections leave the others out.
    let written = Config::simulated().to_toml();
    assert!(written.contains("[station]"), "{written}");
    assert!(
        !written.contains("devices") && !written.contains("[sim]"),
        "{written}"
    );
}

#[test]
fn scale_offset_is_zero_or_within_its_range() {
    let key = "scale_offset_arcmin = 30.0";
    let e = errors(&edit(key, "scale_offset_arcmin = 3.0"));
    assert_eq!(e.paths(), ["plan.scale_offset_arcmin"]);
    assert!(
        e.to_string()
            .contains("3 ′ must be 0 (no scale readings) or from 5 to 120 ′"),
        "{e}"
    );
    let off = Config::from_toml(&edit(key, "scale_offset_arcmin = 0.0")).unwrap();
    assert_eq!(off.plan.scale_offset_arcmin, 0.0);
    let e = errors(&edit(
        "[instrument]\n",
        "[instrument]\nfluxgate_scale = 1.5\n",
    ));
    assert_eq!(e.paths(), ["instrument.fluxgate_scale"]);
}

#[test]
fn a_scale_interval_is_within_the_recent_days_and_needs_scale_readings() {
    let key = "scale_offset_arcmin = 30.0";
    let week = Config::from_toml(&edit(
        key,
        "scale_offset_arcmin = 30.0\nscale_interval_days = 7",
    ))
    .unwrap();
    assert_eq!(week.plan.scale_interval_days, 7.0);
    assert_eq!(
        Config::simulated().plan.scale_interval_days,
        0.0,
        "every observation"
    );
    let e = errors(&edit(
        key,
        "scale_offset_arcmin = 30.0\nscale_interval_days = 30",
    ));
    assert_eq!(e.paths(), ["plan.scale_interval_days"]);
    assert!(
        e.to_string()
            .contains("30 d is outside the allowed range 0 to 14 d"),
        "{e}"
    );
    let e = errors(&edit(
        key,
        "scale_offset_arcmin = 0.0\nscale_interval_days = 7",
    ));
    assert_eq!(e.paths(), ["plan.scale_interval_days"]);
    assert!(
        e.to_string().contains("plan.scale_offset_arcmin is 0"),
        "{e}"
    );
}

#[test]
fn the_order_of_the_positions_is_one_of_two_names() {
    let key = "order = \"halves\"";
    assert_eq!(Config::simulated().plan.order, PositionOrder::Halves);
    let one = Config::from_toml(&edit(key, "order = \"one-tour\"")).unwrap();
    assert_eq!(one.plan.order, PositionOrder::OneTour);
    let unset = Config::from_toml(&edit(key, "")).unwrap();
    assert_eq!(unset.plan.order, PositionOrder::Halves);
    let e = errors(&edit(key, "order = \"faces\""));
    let msg = e.to_string();
    assert!(msg.contains("plan.order"), "{msg}");
    assert!(
        msg.contains("`halves`, `one-tour`") || msg.contains("`halves` or `one-tour`"),
        "{msg}"
    );
}
