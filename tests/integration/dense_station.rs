//! The built-in simulated station (`config/simulated.toml`) with a dense schedule: one
//! observation of one set every few instrument minutes, short retry and missed-run windows,
//! no disturbance rule. The daemon tests and the soak benchmark (`benches/soak.rs`, which
//! includes this file) run `difluxd run --simulate` on it.

use std::path::Path;

/// How the dense schedule is laid out, in instrument minutes.
pub struct DenseSchedule {
    /// Minutes between two scheduled observations.
    pub every_min: u32,
    /// Minutes between retries of a failed observation.
    pub retry_interval_min: u32,
    /// Minutes after its slot within which a failed observation is retried.
    pub retry_window_min: u32,
}

/// The text of `config/simulated.toml` (read from `root`) with `schedule`, one set per
/// observation, and `sim` (the keys of a `[sim]` section, e.g. its seed, clock and faults)
/// at the head of its `[sim]` section.
pub fn dense_station(root: &Path, schedule: &DenseSchedule, sim: &str) -> String {
    let text = std::fs::read_to_string(root.join("config/simulated.toml")).unwrap();
    let replace = |text: String, from: &str, to: &str| {
        assert!(text.contains(from), "config/simulated.toml has no {from:?}");
        text.replacen(from, to, 1)
    };
    let mut text = replace(
        text,
        "times = [\"01:00\", \"03:00\"]",
        &format!("times = [\"*/{} * * * *\"]", schedule.every_min),
    );
    for (from, to) in [
        (
            "retry_interval_min = 10",
            format!("retry_interval_min = {}", schedule.retry_interval_min),
        ),
        (
            "retry_window_min = 60",
            format!("retry_window_min = {}", schedule.retry_window_min),
        ),
        ("missed_window_min = 120", "missed_window_min = 10".into()),
        ("action = \"postpone\"", "action = \"off\"".into()),
        (
            "sets_per_observation = 2",
            "sets_per_observation = 1".into(),
        ),
    ] {
        text = replace(text, from, &to);
    }
    replace(text, "[sim]\n", &format!("[sim]\n{sim}"))
}
