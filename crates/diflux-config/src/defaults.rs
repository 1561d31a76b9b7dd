//! Default values of optional keys (documented in `docs/configuration.md`).

use std::path::PathBuf;

use diflux_schedule::{DisturbanceAction, MissedRunPolicy};

use crate::LogFormat;

/// `instrument.settle_time_s`.
pub fn settle_time_s() -> f64 {
    3.0
}
/// `instrument.inclinometer_interval_s`.
pub fn inclinometer_interval_s() -> f64 {
    0.25
}
/// `instrument.stop_band_arcmin`.
pub fn stop_band_arcmin() -> f64 {
    10.0
}
/// `mark.scan_width_arcmin`.
pub fn scan_width_arcmin() -> f64 {
    30.0
}
/// `mark.scan_steps`.
pub fn scan_steps() -> u32 {
    31
}
/// `mark.fine_scan_width_arcmin`: ±3′, six beam widths of a 60″ laser return, which holds
/// the mark when last night's reading is within about ±2.7′ of tonight's.
pub fn fine_scan_width_arcmin() -> f64 {
    6.0
}
/// `mark.fine_scan_steps`: 60″ apart with the default width, one σ of a 60″ beam, so five
/// stops see the beam above a tenth of its peak.
pub fn fine_scan_steps() -> u32 {
    7
}
/// `mark.settle_time_s`.
pub fn mark_settle_time_s() -> f64 {
    0.5
}
/// `variometer.max_staleness_s` and `scalar.max_staleness_s`.
pub fn max_staleness_s() -> f64 {
    300.0
}
/// `schedule.retry_interval_min`.
pub fn retry_interval_min() -> u32 {
    10
}
/// `schedule.retry_window_min`.
pub fn retry_window_min() -> u32 {
    60
}
/// `schedule.max_attempts`.
pub fn max_attempts() -> u32 {
    3
}
/// `schedule.missed`.
pub fn missed() -> MissedRunPolicy {
    MissedRunPolicy::RunLatest
}
/// `schedule.missed_window_min`.
pub fn missed_window_min() -> u32 {
    120
}
/// `schedule.disturbance.action`.
pub fn disturbance_action() -> DisturbanceAction {
    DisturbanceAction::Off
}
/// `schedule.disturbance.threshold_nt`.
pub fn disturbance_threshold_nt() -> f64 {
    50.0
}
/// `schedule.disturbance.window_min`.
pub fn disturbance_window_min() -> u32 {
    30
}
/// `schedule.disturbance.postpone_step_min`.
pub fn postpone_step_min() -> u32 {
    30
}
/// `schedule.disturbance.postpone_max_min`.
pub fn postpone_max_min() -> u32 {
    180
}
/// `plan.sets_per_observation`.
pub fn sets_per_observation() -> u32 {
    1
}
/// `plan.readings_per_position`.
pub fn readings_per_position() -> u32 {
    1
}
/// `plan.fluxgate_average_s`.
pub fn fluxgate_average_s() -> f64 {
    1.0
}
/// `plan.scale_offset_arcmin`.
pub fn scale_offset_arcmin() -> f64 {
    30.0
}
/// `instrument.fluxgate_scale`.
pub fn fluxgate_scale() -> f64 {
    1.0
}
/// `database.path`.
pub fn database_path() -> PathBuf {
    PathBuf::from("difluxd.sqlite")
}
/// `logging.level`.
pub fn log_level() -> String {
    "info".to_string()
}
/// `logging.format`.
pub fn log_format() -> LogFormat {
    LogFormat::Auto
}
/// `quality.max_residual_rms_nt`.
pub fn max_residual_rms_nt() -> f64 {
    1.0
}
/// `quality.max_offset_difference_nt`.
pub fn max_offset_difference_nt() -> f64 {
    2.0
}
/// `quality.max_epsilon_z_difference_nt`.
pub fn max_epsilon_z_difference_nt() -> f64 {
    3.0
}
/// `quality.max_baseline_jump_nt`.
pub fn max_baseline_jump_nt() -> f64 {
    5.0
}
/// `quality.max_scale_difference`: about five times the difference the readings' noise
/// gives at a 30′ offset (0.03 nT on 240 and 440 nT).
pub fn max_scale_difference() -> f64 {
    0.001
}
