//! The semantic pass: every value out of range, every bad schedule expression and every
//! inconsistency, each with its key path.

use std::path::{Path, PathBuf};

use crate::*;

/// A number with its unit, if it has one.
fn with_unit(value: f64, unit: &str) -> String {
    if unit.is_empty() {
        value.to_string()
    } else {
        format!("{value} {unit}")
    }
}

/// Collects semantic problems with their key paths.
struct Checker {
    errors: Vec<ConfigError>,
}

impl Checker {
    fn err(&mut self, path: &str, reason: impl Into<String>) {
        self.errors.push(ConfigError::new(path, reason));
    }

    /// `value` must be finite and within `[lo, hi]`.
    fn range(&mut self, path: &str, value: f64, lo: f64, hi: f64, unit: &str) {
        if !value.is_finite() {
            self.err(path, format!("{value} is not a finite number"));
        } else if value < lo || value > hi {
            self.err(
                path,
                format!(
                    "{} is outside the allowed range {lo} to {}",
                    with_unit(value, unit),
                    with_unit(hi, unit)
                ),
            );
        }
    }

    /// `value` must be finite, strictly positive and at most `hi`.
    fn positive(&mut self, path: &str, value: f64, hi: f64, unit: &str) {
        if !value.is_finite() {
            self.err(path, format!("{value} is not a finite number"));
        } else if value <= 0.0 || value > hi {
            self.err(
                path,
                format!(
                    "{} must be greater than 0 and at most {}",
                    with_unit(value, unit),
                    with_unit(hi, unit)
                ),
            );
        }
    }

    fn int_range(&mut self, path: &str, value: u32, lo: u32, hi: u32, unit: &str) {
        if value < lo || value > hi {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            self.err(
                path,
                format!("{value}{unit} is outside the allowed range {lo} to {hi}{unit}"),
            );
        }
    }

    fn pattern(&mut self, path: &str, parsed: Result<FilePattern, PatternError>) {
        if let Err(e) = parsed {
            self.err(path, e.to_string());
        }
    }
}

impl Config {
    /// Every semantic problem (ranges, units, time zone, schedule expressions, consistency);
    /// empty when the configuration is usable. Touches no file.
    pub fn check(&self) -> Vec<ConfigError> {
        let mut c = Checker { errors: Vec::new() };

        let s = &self.station;
        if s.name.trim().is_empty() {
            c.err("station.name", "must not be empty");
        } else if s.name.chars().count() > 45 {
            c.err(
                "station.name",
                format!(
                    "{:?} is {} characters long; IAGA-2002 headers allow at most 45",
                    s.name,
                    s.name.chars().count()
                ),
            );
        }
        if !(s.iaga_code.len() == 3 && s.iaga_code.bytes().all(|b| b.is_ascii_uppercase())) {
            c.err(
                "station.iaga_code",
                format!(
                    "{:?} is not a three-letter upper-case IAGA code",
                    s.iaga_code
                ),
            );
        }
        c.range("station.latitude_deg", s.latitude_deg, -90.0, 90.0, "°");
        c.range("station.longitude_deg", s.longitude_deg, -180.0, 360.0, "°");
        c.range("station.elevation_m", s.elevation_m, -500.0, 9000.0, "m");
        if let Err(e) = self.time_zone() {
            c.errors.push(e);
        }

        let i = &self.instrument;
        c.positive(
            "instrument.fluxgate_linear_range_nt",
            i.fluxgate_linear_range_nt,
            100_000.0,
            "nT",
        );
        if i.residual_sign != 1 && i.residual_sign != -1 {
            c.err(
                "instrument.residual_sign",
                format!(
                    "{} must be 1 or -1 (the sign of the probe's output, fixed by its wiring)",
                    i.residual_sign
                ),
            );
        }
        if let Some(e) = removed_polarity(&self.devices, i.residual_sign) {
            c.errors.push(e);
        }
        c.range("instrument.settle_time_s", i.settle_time_s, 0.0, 600.0, "s");
        c.positive("instrument.max_tilt_arcsec", i.max_tilt_arcsec, 3600.0, "″");
        c.range(
            "instrument.inclinometer_interval_s",
            i.inclinometer_interval_s,
            0.01,
            60.0,
            "s",
        );
        c.positive("instrument.stop_band_arcmin", i.stop_band_arcmin, 60.0, "′");
        c.range("instrument.fluxgate_scale", i.fluxgate_scale, 0.9, 1.1, "");

        let m = &self.mark;
        if !(m.azimuth_deg.is_finite() && (0.0..360.0).contains(&m.azimuth_deg)) {
            c.err(
                "mark.azimuth_deg",
                format!("{} ° must be at least 0 and less than 360 °", m.azimuth_deg),
            );
        }
        c.positive("mark.scan_width_arcmin", m.scan_width_arcmin, 600.0, "′");
        c.int_range("mark.scan_steps", m.scan_steps, 3, 1001, "");
        c.positive(
            "mark.fine_scan_width_arcmin",
            m.fine_scan_width_arcmin,
            600.0,
            "′",
        );
        if m.fine_scan_width_arcmin.is_finite()
            && m.scan_width_arcmin.is_finite()
            && m.fine_scan_width_arcmin >= m.scan_width_arcmin
        {
            c.err(
                "mark.fine_scan_width_arcmin",
                format!(
                    "{} ′ must be narrower than mark.scan_width_arcmin ({} ′): the wide scan is the fallback when the fine one misses the mark",
                    m.fine_scan_width_arcmin, m.scan_width_arcmin
                ),
            );
        }
        c.int_range("mark.fine_scan_steps", m.fine_scan_steps, 3, 1001, "");
        c.range("mark.settle_time_s", m.settle_time_s, 0.0, 600.0, "s");
        if let Some(circle) = m.expected_circle_deg
            && !(circle.is_finite() && (0.0..360.0).contains(&circle))
        {
            c.errors.push(ConfigError::new(
                "mark.expected_circle_deg",
                format!("{circle} is outside [0, 360)"),
            ));
        }

        c.range(
            "pier.delta_f_nt",
            self.pier.delta_f_nt,
            -1000.0,
            1000.0,
            "nT",
        );

        let v = &self.variometer;
        if v.directory.as_os_str().is_empty() {
            c.err("variometer.directory", "must not be empty");
        }
        c.pattern("variometer.file_pattern", v.pattern());
        c.positive(
            "variometer.max_staleness_s",
            v.max_staleness_s,
            86_400.0,
            "s",
        );

        let sc = &self.scalar;
        if sc.source == ScalarSource::Files {
            match &sc.directory {
                None => c.err(
                    "scalar.directory",
                    "is required when scalar.source = \"files\"",
                ),
                Some(d) if d.as_os_str().is_empty() => {
                    c.err("scalar.directory", "must not be empty")
                }
                Some(_) => {}
            }
            match sc.cadence {
                None => c.err(
                    "scalar.cadence",
                    "is required when scalar.source = \"files\"",
                ),
                Some(cad) => c.pattern("scalar.file_pattern", sc.pattern(cad)),
            }
        } else {
            let src = match sc.source {
                ScalarSource::Device => "device",
                _ => "variometer",
            };
            for (key, set) in [
                ("scalar.directory", sc.directory.is_some()),
                ("scalar.file_pattern", sc.file_pattern.is_some()),
                ("scalar.cadence", sc.cadence.is_some()),
            ] {
                if set {
                    c.err(
                        key,
                        format!(
                            "is only used with scalar.source = \"files\", not {src:?}; remove it"
                        ),
                    );
                }
            }
        }
        c.positive("scalar.max_staleness_s", sc.max_staleness_s, 86_400.0, "s");

        let q = &self.quality;
        c.positive(
            "quality.max_residual_rms_nt",
            q.max_residual_rms_nt,
            100.0,
            "nT",
        );
        c.positive(
            "quality.max_offset_difference_nt",
            q.max_offset_difference_nt,
            1000.0,
            "nT",
        );
        c.positive(
            "quality.max_epsilon_z_difference_nt",
            q.max_epsilon_z_difference_nt,
            1000.0,
            "nT",
        );
        c.positive(
            "quality.max_baseline_jump_nt",
            q.max_baseline_jump_nt,
            10_000.0,
            "nT",
        );
        c.positive(
            "quality.max_scale_difference",
            q.max_scale_difference,
            0.5,
            "",
        );

        let sch = &self.schedule;
        if sch.times.is_empty() {
            c.err("schedule.times", "needs at least one time or expression");
        }
        for (k, t) in sch.times.iter().enumerate() {
            if let Err(e) = CronExpr::parse(t) {
                c.err(&format!("schedule.times[{k}]"), e.to_string());
            }
        }
        c.int_range(
            "schedule.retry_interval_min",
            sch.retry_interval_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.retry_window_min",
            sch.retry_window_min,
            0,
            1440,
            "min",
        );
        c.int_range("schedule.max_attempts", sch.max_attempts, 1, 20, "");
        if sch.max_attempts > 1 && sch.retry_interval_min > sch.retry_window_min {
            c.err(
                "schedule.retry_interval_min",
                format!(
                    "{} min is longer than schedule.retry_window_min ({} min), so no retry could ever start; \
                     lengthen the window or set schedule.max_attempts = 1",
                    sch.retry_interval_min, sch.retry_window_min
                ),
            );
        }
        c.int_range(
            "schedule.missed_window_min",
            sch.missed_window_min,
            0,
            10_080,
            "min",
        );
        let d = &sch.disturbance;
        c.positive(
            "schedule.disturbance.threshold_nt",
            d.threshold_nt,
            100_000.0,
            "nT",
        );
        c.int_range(
            "schedule.disturbance.window_min",
            d.window_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.disturbance.postpone_step_min",
            d.postpone_step_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.disturbance.postpone_max_min",
            d.postpone_max_min,
            0,
            1440,
            "min",
        );
        if d.action == DisturbanceAction::Postpone && d.postpone_max_min < d.postpone_step_min {
            c.err(
                "schedule.disturbance.postpone_max_min",
                format!(
                    "{} min is shorter than schedule.disturbance.postpone_step_min ({} min), so a run could never be postponed",
                    d.postpone_max_min, d.postpone_step_min
                ),
            );
        }

        let p = &self.plan;
        c.int_range(
            "plan.sets_per_observation",
            p.sets_per_observation,
            1,
            20,
            "",
        );
        c.int_range(
            "plan.readings_per_position",
            p.readings_per_position,
            1,
            20,
            "",
        );
        c.positive("plan.fluxgate_average_s", p.fluxgate_average_s, 60.0, "s");
        // Closer than 5′ the change of S is too small to measure the scale (the reduction
        // refuses such a reading); beyond 2° the reading leaves the near-zero regime.
        let offset = p.scale_offset_arcmin;
        if !(offset == 0.0 || (5.0..=120.0).contains(&offset)) {
            c.err(
                "plan.scale_offset_arcmin",
                format!("{offset} ′ must be 0 (no scale readings) or from 5 to 120 ′"),
            );
        }
        let interval = p.scale_interval_days;
        c.range(
            "plan.scale_interval_days",
            interval,
            0.0,
            RECENT_DAYS as f64,
            "d",
        );
        if interval > 0.0 && offset == 0.0 {
            c.err(
                "plan.scale_interval_days",
                format!(
                    "{interval} d needs scale readings to measure the scale value now and then, \
                     but plan.scale_offset_arcmin is 0"
                ),
            );
        }
        c.range(
            "plan.first_night.declination_deg",
            p.first_night.declination_deg,
            -180.0,
            180.0,
            "°",
        );
        c.range(
            "plan.first_night.inclination_deg",
            p.first_night.inclination_deg,
            -90.0,
            90.0,
            "°",
        );

        if self.database.path.as_os_str().is_empty() {
            c.err("database.path", "must not be empty");
        }
        if let Err(reason) = check_log_filter(&self.logging.level) {
            c.err("logging.level", reason);
        }
        c.errors
    }

    /// Problems with the paths as seen from this machine: the variometer (and scalar files)
    /// directory must exist, and the database's directory must exist. Separate from
    /// [`Config::check`] so that a configuration can be checked on another machine.
    pub fn check_paths(&self) -> Vec<ConfigError> {
        let mut c = Checker { errors: Vec::new() };
        let mut dir = |key: &str, d: &Path| match std::fs::metadata(d) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => c.err(key, format!("{} is not a directory", d.display())),
            Err(e) => c.err(key, format!("{}: {e}", d.display())),
        };
        dir("variometer.directory", &self.variometer.directory);
        if let (ScalarSource::Files, Some(d)) = (self.scalar.source, &self.scalar.directory) {
            dir("scalar.directory", d);
        }
        let parent = match self.database.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        dir("database.path", &parent);
        c.errors
    }
}

/// `devices.fluxgate.polarity` was a second sign of the fluxgate output, multiplied with
/// `instrument.residual_sign`. It was merged into that key, and an old file that still has it
/// must not lose a sign flip silently: the message says which `residual_sign` gives the sign
/// that was applied before. (The `[devices]` section would reject it too, but only as an
/// unknown field.)
fn removed_polarity(devices: &toml::Table, residual_sign: i64) -> Option<ConfigError> {
    let polarity = devices.get("fluxgate")?.as_table()?.get("polarity")?;
    let what_to_do = match polarity.as_integer() {
        Some(p @ (1 | -1)) if residual_sign == 1 || residual_sign == -1 => format!(
            "remove it and set instrument.residual_sign = {} (instrument.residual_sign {} \
             times polarity {}: the sign that was applied)",
            p * residual_sign,
            residual_sign,
            p
        ),
        _ => "remove it and set instrument.residual_sign to the sign of the probe as mounted"
            .to_string(),
    };
    Some(ConfigError::new(
        "devices.fluxgate.polarity",
        format!(
            "is no longer a key: the sign of the fluxgate output is instrument.residual_sign \
             alone; {what_to_do}"
        ),
    ))
}

/// Checks a log filter: `level` or `target=level` items, comma separated.
fn check_log_filter(filter: &str) -> Result<(), String> {
    const LEVELS: [&str; 6] = ["trace", "debug", "info", "warn", "error", "off"];
    let is_level = |l: &str| LEVELS.iter().any(|x| x.eq_ignore_ascii_case(l.trim()));
    if filter.trim().is_empty() {
        return Err("must not be empty (use \"info\" for the usual amount of output)".into());
    }
    for item in filter.split(',') {
        let item = item.trim();
        let (target, level) = match item.split_once('=') {
            Some((t, l)) => (Some(t.trim()), l),
            None => (None, item),
        };
        if let Some(t) = target
            && (t.is_empty()
                || !t
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == ':' || ch == '-'))
        {
            return Err(format!("{item:?}: {t:?} is not a module target"));
        }
        if !is_level(level) {
            return Err(format!(
                "{item:?}: {:?} is not a level (trace, debug, info, warn, error, off)",
                level.trim()
            ));
        }
    }
    Ok(())
}
