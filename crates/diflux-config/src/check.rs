//! The semantic pass: every value out of range, every bad schedule expression and every
//! inconsistency, each with its key path. Each section checks its own keys; the checks that
//! look at the file system are apart, so that a configuration can be checked on another
//! machine.

use std::path::{Path, PathBuf};

use diflux_schedule::{CronExpr, DisturbanceAction};

use crate::*;

/// Formats a number with its unit, if it has one.
fn with_unit(value: f64, unit: &str) -> String {
    if unit.is_empty() {
        value.to_string()
    } else {
        format!("{value} {unit}")
    }
}

/// Collects the issues of the daemon's sections, with the checks they share.
#[derive(Default)]
pub(crate) struct Checker {
    issues: Vec<Issue>,
}

impl Checker {
    fn err(&mut self, path: &str, reason: impl Into<String>) {
        self.issues.push(Issue::new(path, reason));
    }

    /// Checks that `value` is finite and within `[lo, hi]`.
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

    /// Checks that `value` is finite, strictly positive and at most `hi`.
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

    /// Checks that the whole number `value` is within `[lo, hi]`.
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

    /// Checks that `dir` is a directory on this machine.
    fn directory(&mut self, path: &str, dir: &Path) {
        match std::fs::metadata(dir) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => self.err(path, format!("{} is not a directory", dir.display())),
            Err(e) => self.err(path, format!("{}: {e}", dir.display())),
        }
    }
}

impl Config {
    /// Finds every semantic problem (ranges, units, time zone, schedule expressions,
    /// consistency); the list is empty when the configuration is usable. It touches no file.
    pub fn check(&self) -> Vec<Issue> {
        let mut c = Checker::default();
        self.station.check(&mut c);
        if let Err(e) = self.time_zone() {
            c.issues.extend(e.issues);
        }
        self.instrument.check(&mut c);
        self.mark.check(&mut c);
        c.range(
            "pier.delta_f_nt",
            self.pier.delta_f_nt,
            -1000.0,
            1000.0,
            "nT",
        );
        self.variometer.check(&mut c);
        self.scalar.check(&mut c);
        self.quality.check(&mut c);
        self.schedule.check(&mut c);
        self.schedule.disturbance.check(&mut c);
        self.plan.check(&mut c);
        if self.database.path.as_os_str().is_empty() {
            c.err("database.path", "must not be empty");
        }
        if let Err(reason) = check_log_filter(&self.logging.level) {
            c.err("logging.level", reason);
        }
        c.issues
    }

    /// Finds the problems of the paths as seen from this machine: the variometer (and scalar
    /// files) directory must exist, and so must the database's directory. It is apart from
    /// [`Config::check`] so that a configuration can be checked on another machine.
    pub fn check_paths(&self) -> Vec<Issue> {
        let mut c = Checker::default();
        c.directory("variometer.directory", &self.variometer.directory);
        if let (ScalarSource::Files, Some(d)) = (self.scalar.source, &self.scalar.directory) {
            c.directory("scalar.directory", d);
        }
        let parent = match self.database.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        c.directory("database.path", &parent);
        c.issues
    }
}

impl Station {
    fn check(&self, c: &mut Checker) {
        let length = self.name.chars().count();
        if self.name.trim().is_empty() {
            c.err("station.name", "must not be empty");
        } else if length > 45 {
            c.err(
                "station.name",
                format!(
                    "{:?} is {length} characters long; IAGA-2002 headers allow at most 45",
                    self.name
                ),
            );
        }
        let code = &self.iaga_code;
        if !(code.len() == 3 && code.bytes().all(|b| b.is_ascii_uppercase())) {
            c.err(
                "station.iaga_code",
                format!("{code:?} is not a three-letter upper-case IAGA code"),
            );
        }
        c.range("station.latitude_deg", self.latitude_deg, -90.0, 90.0, "°");
        c.range(
            "station.longitude_deg",
            self.longitude_deg,
            -180.0,
            360.0,
            "°",
        );
        c.range("station.elevation_m", self.elevation_m, -500.0, 9000.0, "m");
    }
}

impl Instrument {
    fn check(&self, c: &mut Checker) {
        c.positive(
            "instrument.fluxgate_linear_range_nt",
            self.fluxgate_linear_range_nt,
            100_000.0,
            "nT",
        );
        if self.residual_sign != 1 && self.residual_sign != -1 {
            c.err(
                "instrument.residual_sign",
                format!(
                    "{} must be 1 or -1 (the sign of the probe's output, fixed by its wiring)",
                    self.residual_sign
                ),
            );
        }
        c.range(
            "instrument.settle_time_s",
            self.settle_time_s,
            0.0,
            600.0,
            "s",
        );
        c.positive(
            "instrument.max_tilt_arcsec",
            self.max_tilt_arcsec,
            3600.0,
            "″",
        );
        c.range(
            "instrument.inclinometer_interval_s",
            self.inclinometer_interval_s,
            0.01,
            60.0,
            "s",
        );
        c.positive(
            "instrument.stop_band_arcmin",
            self.stop_band_arcmin,
            60.0,
            "′",
        );
        c.range(
            "instrument.fluxgate_scale",
            self.fluxgate_scale,
            0.9,
            1.1,
            "",
        );
    }
}

impl Mark {
    fn check(&self, c: &mut Checker) {
        if !(self.azimuth_deg.is_finite() && (0.0..360.0).contains(&self.azimuth_deg)) {
            c.err(
                "mark.azimuth_deg",
                format!(
                    "{} ° must be at least 0 and less than 360 °",
                    self.azimuth_deg
                ),
            );
        }
        c.positive("mark.scan_width_arcmin", self.scan_width_arcmin, 600.0, "′");
        c.int_range("mark.scan_steps", self.scan_steps, 3, 1001, "");
        c.positive(
            "mark.fine_scan_width_arcmin",
            self.fine_scan_width_arcmin,
            600.0,
            "′",
        );
        if self.fine_scan_width_arcmin.is_finite()
            && self.scan_width_arcmin.is_finite()
            && self.fine_scan_width_arcmin >= self.scan_width_arcmin
        {
            c.err(
                "mark.fine_scan_width_arcmin",
                format!(
                    "{} ′ must be narrower than mark.scan_width_arcmin ({} ′): the wide scan is the fallback when the fine one misses the mark",
                    self.fine_scan_width_arcmin, self.scan_width_arcmin
                ),
            );
        }
        c.int_range("mark.fine_scan_steps", self.fine_scan_steps, 3, 1001, "");
        c.range("mark.settle_time_s", self.settle_time_s, 0.0, 600.0, "s");
        if let Some(circle) = self.expected_circle_deg
            && !(circle.is_finite() && (0.0..360.0).contains(&circle))
        {
            c.err(
                "mark.expected_circle_deg",
                format!("{circle} is outside [0, 360)"),
            );
        }
    }
}

impl Variometer {
    fn check(&self, c: &mut Checker) {
        if self.directory.as_os_str().is_empty() {
            c.err("variometer.directory", "must not be empty");
        }
        c.pattern("variometer.file_pattern", self.pattern());
        c.positive(
            "variometer.max_staleness_s",
            self.max_staleness_s,
            86_400.0,
            "s",
        );
    }
}

impl Scalar {
    fn check(&self, c: &mut Checker) {
        if self.source == ScalarSource::Files {
            self.check_files(c);
        } else {
            let source = match self.source {
                ScalarSource::Device => "device",
                _ => "variometer",
            };
            for (key, set) in [
                ("scalar.directory", self.directory.is_some()),
                ("scalar.file_pattern", self.file_pattern.is_some()),
                ("scalar.cadence", self.cadence.is_some()),
            ] {
                if set {
                    c.err(
                        key,
                        format!(
                            "is only used with scalar.source = \"files\", not {source:?}; remove it"
                        ),
                    );
                }
            }
        }
        c.positive(
            "scalar.max_staleness_s",
            self.max_staleness_s,
            86_400.0,
            "s",
        );
    }

    /// Checks the keys that `source = "files"` needs.
    fn check_files(&self, c: &mut Checker) {
        match &self.directory {
            None => c.err(
                "scalar.directory",
                "is required when scalar.source = \"files\"",
            ),
            Some(d) if d.as_os_str().is_empty() => c.err("scalar.directory", "must not be empty"),
            Some(_) => {}
        }
        match self.cadence {
            None => c.err(
                "scalar.cadence",
                "is required when scalar.source = \"files\"",
            ),
            Some(cadence) => c.pattern("scalar.file_pattern", self.pattern(cadence)),
        }
    }
}

impl Quality {
    fn check(&self, c: &mut Checker) {
        for (key, value, hi, unit) in [
            ("max_residual_rms_nt", self.max_residual_rms_nt, 100.0, "nT"),
            (
                "max_offset_difference_nt",
                self.max_offset_difference_nt,
                1000.0,
                "nT",
            ),
            (
                "max_epsilon_z_difference_nt",
                self.max_epsilon_z_difference_nt,
                1000.0,
                "nT",
            ),
            (
                "max_baseline_jump_nt",
                self.max_baseline_jump_nt,
                10_000.0,
                "nT",
            ),
            ("max_scale_difference", self.max_scale_difference, 0.5, ""),
        ] {
            c.positive(&format!("quality.{key}"), value, hi, unit);
        }
    }
}

impl ScheduleConfig {
    fn check(&self, c: &mut Checker) {
        if self.times.is_empty() {
            c.err("schedule.times", "needs at least one time or expression");
        }
        for (k, t) in self.times.iter().enumerate() {
            if let Err(e) = CronExpr::parse(t) {
                c.err(&format!("schedule.times[{k}]"), e.to_string());
            }
        }
        c.int_range(
            "schedule.retry_interval_min",
            self.retry_interval_min,
            1,
            1440,
            "min",
        );
        c.int_range(
            "schedule.retry_window_min",
            self.retry_window_min,
            0,
            1440,
            "min",
        );
        c.int_range("schedule.max_attempts", self.max_attempts, 1, 20, "");
        if self.max_attempts > 1 && self.retry_interval_min > self.retry_window_min {
            c.err(
                "schedule.retry_interval_min",
                format!(
                    "{} min is longer than schedule.retry_window_min ({} min), so no retry could ever start; \
                     lengthen the window or set schedule.max_attempts = 1",
                    self.retry_interval_min, self.retry_window_min
                ),
            );
        }
        c.int_range(
            "schedule.missed_window_min",
            self.missed_window_min,
            0,
            10_080,
            "min",
        );
    }
}

impl Disturbance {
    fn check(&self, c: &mut Checker) {
        c.positive(
            "schedule.disturbance.threshold_nt",
            self.threshold_nt,
            100_000.0,
            "nT",
        );
        for (key, value, lo) in [
            ("window_min", self.window_min, 1),
            ("postpone_step_min", self.postpone_step_min, 1),
            ("postpone_max_min", self.postpone_max_min, 0),
        ] {
            c.int_range(
                &format!("schedule.disturbance.{key}"),
                value,
                lo,
                1440,
                "min",
            );
        }
        if self.action == DisturbanceAction::Postpone
            && self.postpone_max_min < self.postpone_step_min
        {
            c.err(
                "schedule.disturbance.postpone_max_min",
                format!(
                    "{} min is shorter than schedule.disturbance.postpone_step_min ({} min), so a run could never be postponed",
                    self.postpone_max_min, self.postpone_step_min
                ),
            );
        }
    }
}

impl Plan {
    fn check(&self, c: &mut Checker) {
        c.int_range(
            "plan.sets_per_observation",
            self.sets_per_observation,
            1,
            20,
            "",
        );
        c.int_range(
            "plan.readings_per_position",
            self.readings_per_position,
            1,
            20,
            "",
        );
        c.positive(
            "plan.fluxgate_average_s",
            self.fluxgate_average_s,
            60.0,
            "s",
        );
        self.check_scale(c);
        c.range(
            "plan.first_night.declination_deg",
            self.first_night.declination_deg,
            -180.0,
            180.0,
            "°",
        );
        c.range(
            "plan.first_night.inclination_deg",
            self.first_night.inclination_deg,
            -90.0,
            90.0,
            "°",
        );
    }

    /// Checks the scale readings' offset and how long a measured scale value stands for.
    fn check_scale(&self, c: &mut Checker) {
        // Closer than 5′ the change of S is too small to measure the scale (the reduction
        // refuses such a reading); beyond 2° the reading leaves the near-zero regime.
        let offset = self.scale_offset_arcmin;
        if !(offset == 0.0 || (5.0..=120.0).contains(&offset)) {
            c.err(
                "plan.scale_offset_arcmin",
                format!("{offset} ′ must be 0 (no scale readings) or from 5 to 120 ′"),
            );
        }
        let interval = self.scale_interval_days;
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
    }
}

/// Explains `devices.fluxgate.polarity`, a key that no longer exists.
///
/// It was a second sign of the fluxgate output, multiplied with `instrument.residual_sign`,
/// and was merged into that key. An old file that still has it must not lose a sign flip
/// silently, so the issue says which `residual_sign` gives the sign applied before. The
/// `[devices]` section's owner rejects the key too, but only as an unknown field, and needs
/// the daemon's sections to say more.
pub(crate) fn removed_polarity(document: &Document<'_>, residual_sign: i64) -> Option<Issue> {
    const KEY: &str = "devices.fluxgate.polarity";
    let polarity = document.value(KEY)?;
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
    Some(Issue::new(
        KEY,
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
