//! What is stored: observations, plans, sets, readings, results, flags and attempts.

use jiff::Timestamp;

/// Database id of an observation.
pub type ObservationId = i64;

/// State of an observation row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Started and not finished (or the daemon died: see [`crate::Store::recover`]).
    Running,
    /// Finished, with all its readings and results.
    Complete,
    /// Stopped by a shutdown or found running after a crash; no readings kept.
    Aborted,
    /// Stopped by a device, data or reduction problem; no readings kept.
    Failed,
}

/// Why an observation was started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// At its scheduled time.
    Schedule,
    /// A retry after a failed attempt.
    Retry,
    /// A run missed while the daemon was down, caught up at start-up.
    CatchUp,
    /// Later than scheduled because of a disturbed field.
    Postponed,
    /// Requested by an operator.
    Manual,
}

/// Outcome of an attempt that produced no complete observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Something went wrong (bad config, a device not answering, missing data).
    Failed,
    /// Interrupted (shutdown, or a crash found at start-up).
    Aborted,
    /// Deliberately not run (disturbed field, missed while the daemon was down).
    Skipped,
    /// Put off to a later time (disturbed field).
    Postponed,
}

/// Where the plan's predicted null came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanBasis {
    /// The last good baseline plus the variometer.
    LastBaseline,
    /// The configuration's first-night values (no baseline yet).
    Configured,
}

/// What a reading measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadingKind {
    /// Pointing at the azimuth mark.
    Mark,
    /// One of the four declination positions.
    Declination,
    /// One of the four inclination positions.
    Inclination,
    /// A deliberate offset for the fluxgate scale value.
    Scale,
}

/// Severity of a quality flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Worth a look; the result still counts as a good baseline.
    Warning,
    /// The result is not a good baseline.
    Bad,
}

macro_rules! text_enum {
    ($t:ty { $($v:ident = $s:literal),+ $(,)? }) => {
        impl $t {
            /// The text stored in the database.
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$v => $s),+ }
            }
            /// Parses the stored text.
            pub fn parse(s: &str) -> Option<Self> {
                match s { $($s => Some(Self::$v),)+ _ => None }
            }
        }
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

text_enum!(Status { Running = "running", Complete = "complete", Aborted = "aborted", Failed = "failed" });
text_enum!(Trigger {
    Schedule = "schedule",
    Retry = "retry",
    CatchUp = "catch-up",
    Postponed = "postponed",
    Manual = "manual",
});
text_enum!(Outcome { Failed = "failed", Aborted = "aborted", Skipped = "skipped", Postponed = "postponed" });
text_enum!(PlanBasis { LastBaseline = "last-baseline", Configured = "configured" });
text_enum!(ReadingKind {
    Mark = "mark",
    Declination = "declination",
    Inclination = "inclination",
    Scale = "scale",
});
text_enum!(Severity { Warning = "warning", Bad = "bad" });

/// What [`crate::Store::begin_observation`] records before the instrument moves.
#[derive(Debug, Clone, PartialEq)]
pub struct NewObservation {
    /// The scheduled run this serves (`None` for a manual run).
    pub scheduled_at: Option<Timestamp>,
    /// Why it runs.
    pub trigger: Trigger,
    /// 1 for the first attempt at this scheduled run, 2 for the first retry, ...
    pub attempt: u32,
    /// When it started.
    pub started_at: Timestamp,
    /// IAGA code of the station.
    pub station: String,
    /// The whole configuration text it runs with.
    pub config_text: String,
    /// The daemon's version.
    pub software_version: String,
}

/// A finished observation, written in one transaction by
/// [`crate::Store::finish_observation`].
#[derive(Debug, Clone, PartialEq)]
pub struct CompletedObservation {
    /// When it ended.
    pub ended_at: Timestamp,
    /// Instrument time the whole observation took, seconds.
    pub instrument_time_s: f64,
    /// Motor moves it took.
    pub moves: u32,
    /// The plan it followed.
    pub plan: Plan,
    /// The sets measured, each with readings and results.
    pub sets: Vec<SetRecord>,
}

/// The plan of an observation.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Where the predicted null came from.
    pub basis: PlanBasis,
    /// Predicted declination, radians.
    pub predicted_d_rad: f64,
    /// Predicted inclination, radians.
    pub predicted_i_rad: f64,
    /// Sets planned.
    pub sets: u32,
    /// Readings planned at each stop.
    pub readings_per_position: u32,
    /// Every planned stop.
    pub positions: Vec<PlannedPosition>,
}

/// One planned stop.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPosition {
    /// The set it belongs to (0-based).
    pub set_index: u32,
    /// Position name (`MarkUp`, `D1`, ..., `I4`).
    pub position: String,
    /// Target vertical-axis angle, radians.
    pub phi_rad: f64,
    /// Target horizontal-axis angle, radians.
    pub beta_rad: f64,
}

/// One measured set with its readings and reduction results.
#[derive(Debug, Clone, PartialEq)]
pub struct SetRecord {
    /// Index of the set within the observation (0-based).
    pub set_index: u32,
    /// First reading's start.
    pub started_at: Timestamp,
    /// Last reading's end.
    pub ended_at: Timestamp,
    /// Every reading, in the order taken.
    pub readings: Vec<Reading>,
    /// Results (usually one per method).
    pub results: Vec<SetResult>,
}

/// Averaged fluxgate output at one stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluxgateStats {
    /// Mean, nT.
    pub mean_nt: f64,
    /// Standard deviation of the samples, nT.
    pub std_nt: f64,
    /// Number of samples.
    pub n: u32,
}

/// Orientation of variometer components.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarOrientation {
    /// H, E, Z.
    Hez,
    /// X, Y, Z.
    Xyz,
}
text_enum!(VarOrientation { Hez = "HEZ", Xyz = "XYZ" });

/// The variometer's three components at a reading's time, nT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VariometerSample {
    /// HEZ or XYZ.
    pub orientation: VarOrientation,
    /// H or X.
    pub h_x_nt: f64,
    /// E or Y.
    pub e_y_nt: f64,
    /// Z.
    pub z_nt: f64,
}

/// One raw reading.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// Position name (`MarkUp`, `D1`, ...).
    pub position: String,
    /// What it measures.
    pub kind: ReadingKind,
    /// Start of the averaging interval.
    pub started_at: Timestamp,
    /// End of it.
    pub ended_at: Timestamp,
    /// Vertical-axis encoder, radians.
    pub phi_rad: f64,
    /// Horizontal-axis encoder, radians.
    pub beta_rad: f64,
    /// Fluxgate statistics (`None` for mark readings).
    pub fluxgate: Option<FluxgateStats>,
    /// Inclinometer dip along the sensor azimuth, radians.
    pub dip_along_rad: Option<f64>,
    /// Inclinometer dip across it, radians.
    pub dip_across_rad: Option<f64>,
    /// Inclinometer readings the dips average (`None` where there are no dips, and in
    /// readings stored before schema 4, which took one).
    pub inclinometer_reads: Option<u32>,
    /// Tilt (A, B) used for this reading, radians.
    pub tilt_rad: Option<(f64, f64)>,
    /// Variometer values used for this reading.
    pub variometer: Option<VariometerSample>,
    /// Scalar F used (pier difference not added), nT.
    pub scalar_f_nt: Option<f64>,
    /// Whether a re-point preceded this reading.
    pub repointed: bool,
    /// Further raw data as JSON text (e.g. the laser scan).
    pub detail: Option<String>,
}

/// Baselines of one set, in the variometer's orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Baselines {
    /// HEZ variometer: H0 (nT), D0 (radians), Z0 (nT).
    Hez {
        /// H0, nT.
        h_nt: f64,
        /// D0, radians.
        d_rad: f64,
        /// Z0, nT.
        z_nt: f64,
    },
    /// XYZ variometer: X0, Y0, Z0 (nT).
    Xyz {
        /// X0, nT.
        x_nt: f64,
        /// Y0, nT.
        y_nt: f64,
        /// Z0, nT.
        z_nt: f64,
    },
}

/// A quality flag raised on a result.
#[derive(Debug, Clone, PartialEq)]
pub struct QualityFlag {
    /// Short code (`residual-rms`, `s0-halves`, ...).
    pub code: String,
    /// Warning or bad.
    pub severity: Severity,
    /// Explanation for the operator.
    pub message: String,
    /// The value checked.
    pub value: Option<f64>,
    /// The limit it was checked against.
    pub limit: Option<f64>,
}

/// The reduction of one set by one method and algorithm version.
#[derive(Debug, Clone, PartialEq)]
pub struct SetResult {
    /// Reduction method (`exact`, `first-order`).
    pub method: String,
    /// Version of the reduction algorithm.
    pub algorithm_version: String,
    /// When it was computed.
    pub computed_at: Timestamp,
    /// Instant D, I and F refer to.
    pub reference_time: Timestamp,
    /// Declination, radians.
    pub d_rad: f64,
    /// Inclination, radians.
    pub i_rad: f64,
    /// Total field at the DI pier, nT.
    pub f_nt: f64,
    /// Horizontal intensity, nT.
    pub h_nt: f64,
    /// Vertical intensity, nT.
    pub z_nt: f64,
    /// Component baselines.
    pub baselines: Baselines,
    /// Scalar baseline F(DI pier) − F(scalar), nT.
    pub baseline_f_nt: Option<f64>,
    /// Fluxgate offset S0, nT.
    pub s0_nt: Option<f64>,
    /// Collimation δ·H, nT.
    pub delta_h_nt: Option<f64>,
    /// Collimation ε·Z, nT.
    pub epsilon_z_nt: Option<f64>,
    /// S0 from the D half, nT.
    pub s0_d_nt: Option<f64>,
    /// S0 from the I half, nT.
    pub s0_i_nt: Option<f64>,
    /// ε·Z from the D half, nT.
    pub epsilon_z_d_nt: Option<f64>,
    /// ε·Z from the I half, nT.
    pub epsilon_z_i_nt: Option<f64>,
    /// RMS of the fit residuals, nT.
    pub residual_rms_nt: Option<f64>,
    /// Tilt (A, B), radians.
    pub tilt_rad: Option<(f64, f64)>,
    /// Standard uncertainty of D, radians.
    pub sigma_d_rad: Option<f64>,
    /// Standard uncertainty of I, radians.
    pub sigma_i_rad: Option<f64>,
    /// Standard uncertainty of S0, nT.
    pub sigma_s0_nt: Option<f64>,
    /// Standard uncertainty of δ·H, nT.
    pub sigma_delta_h_nt: Option<f64>,
    /// Standard uncertainty of ε·Z, nT.
    pub sigma_epsilon_z_nt: Option<f64>,
    /// Fluxgate scale value the reduction used (`None` in results older than schema 3).
    pub fluxgate_scale: Option<f64>,
    /// Its standard uncertainty, when the set's scale readings measured it.
    pub sigma_fluxgate_scale: Option<f64>,
    /// Quality flags raised on this result.
    pub flags: Vec<QualityFlag>,
}

impl SetResult {
    /// Whether no flag marks this result as bad.
    pub fn is_good(&self) -> bool {
        self.flags.iter().all(|f| f.severity != Severity::Bad)
    }
}

/// An observation row as stored (without its sets).
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationSummary {
    /// Database id.
    pub id: ObservationId,
    /// Scheduled run it served.
    pub scheduled_at: Option<Timestamp>,
    /// Why it ran.
    pub trigger: Trigger,
    /// Attempt number.
    pub attempt: u32,
    /// Start.
    pub started_at: Timestamp,
    /// End (`None` while running or after a crash).
    pub ended_at: Option<Timestamp>,
    /// State.
    pub status: Status,
    /// Why it failed or was aborted.
    pub reason: Option<String>,
    /// IAGA code.
    pub station: String,
    /// Daemon version it ran with.
    pub software_version: String,
    /// Instrument time, seconds.
    pub instrument_time_s: Option<f64>,
    /// Motor moves.
    pub moves: Option<u32>,
}

/// A stored result, with where it belongs.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredResult {
    /// Result id.
    pub id: i64,
    /// Set id.
    pub set_id: i64,
    /// Observation id.
    pub observation_id: ObservationId,
    /// The result and its flags.
    pub result: SetResult,
}

/// A stored set with its readings and every result ever computed for it (oldest first).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredSet {
    /// Set id.
    pub id: i64,
    /// Index within the observation.
    pub set_index: u32,
    /// First reading's start.
    pub started_at: Timestamp,
    /// Last reading's end.
    pub ended_at: Timestamp,
    /// The raw readings, in order.
    pub readings: Vec<Reading>,
    /// All results, oldest first; the last is current.
    pub results: Vec<StoredResult>,
}

/// A whole stored observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationRecord {
    /// The observation row.
    pub summary: ObservationSummary,
    /// The configuration text it ran with.
    pub config_text: String,
    /// Its plan (complete observations only).
    pub plan: Option<Plan>,
    /// Its sets.
    pub sets: Vec<StoredSet>,
}

/// An attempt that produced no complete observation.
#[derive(Debug, Clone, PartialEq)]
pub struct Attempt {
    /// The scheduled run it was for.
    pub scheduled_at: Option<Timestamp>,
    /// When it happened.
    pub at: Timestamp,
    /// What came of it.
    pub outcome: Outcome,
    /// Where it stopped (`config`, `pre-check`, `mark`, `declination`, `schedule`, ...).
    pub stage: String,
    /// Why, for the operator.
    pub reason: String,
    /// The observation row, when one was started.
    pub observation_id: Option<ObservationId>,
}

/// What the daemon reports about itself, for `difluxd status`.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonState {
    /// Process id.
    pub pid: u32,
    /// Its version.
    pub software_version: String,
    /// When the process started.
    pub started_at: Timestamp,
    /// Its last sign of life.
    pub heartbeat_at: Timestamp,
    /// Short state word (`idle`, `observing`, `postponed`, `stopping`, `stopped`).
    pub state: String,
    /// More about it (e.g. the position being measured).
    pub detail: Option<String>,
    /// The next scheduled observation.
    pub next_run_at: Option<Timestamp>,
}

impl DaemonState {
    /// Whether the heartbeat is recent enough at `now` for the daemon to count as running.
    pub fn is_alive(&self, now: Timestamp, max_silence: jiff::SignedDuration) -> bool {
        self.state != "stopped" && now.duration_since(self.heartbeat_at) <= max_silence
    }
}
