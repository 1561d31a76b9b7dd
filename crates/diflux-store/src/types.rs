//! The records the database holds: observations, plans, sets, readings, results, flags and
//! attempts.

use jiff::Timestamp;
use serde::{Deserialize, Serialize};

/// The database id of an observation.
pub type ObservationId = i64;

/// The state of an observation.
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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

/// The outcome of an attempt that produced no complete observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanBasis {
    /// The last good baseline plus the variometer.
    LastBaseline,
    /// The configuration's first-night values (no baseline yet).
    Configured,
}

/// What a reading measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ReadingKind {
    /// Pointing at the azimuth mark.
    Mark,
    /// One of the four declination positions.
    Declination,
    /// One of the four inclination positions.
    Inclination,
    /// A scale reading: taken at a deliberate offset from a position's null, to measure the
    /// fluxgate's scale value.
    Scale,
}

/// How serious a quality flag is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Severity {
    /// Worth a look; the result still counts as a good baseline.
    Warning,
    /// The result is not a good baseline.
    Bad,
}

macro_rules! text_enum {
    ($t:ty { $($v:ident = $s:literal),+ $(,)? }) => {
        impl $t {
            /// Returns the text stored in the database.
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$v => $s),+ }
            }
            /// Parses the stored text; `None` for text this version does not know.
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The whole text of the configuration it runs with.
    pub config_text: String,
    /// The daemon's version.
    pub software_version: String,
}

/// A finished observation, written in one transaction by
/// [`crate::Store::finish_observation`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompletedObservation {
    /// When it ended.
    pub ended_at: Timestamp,
    /// How long the whole observation took in instrument time (seconds).
    pub instrument_time_s: f64,
    /// Number of motor moves it took.
    pub moves: u32,
    /// The plan it followed.
    pub plan: Plan,
    /// The sets measured, each with readings and results.
    pub sets: Vec<SetRecord>,
}

/// The plan of an observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Where the predicted null came from.
    pub basis: PlanBasis,
    /// Predicted declination (radians).
    pub predicted_d_rad: f64,
    /// Predicted inclination (radians).
    pub predicted_i_rad: f64,
    /// Number of sets planned.
    pub sets: u32,
    /// Number of readings planned at each position.
    pub readings_per_position: u32,
    /// Every planned stop, set by set.
    pub positions: Vec<PlannedPosition>,
}

/// One planned stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedPosition {
    /// The set it belongs to (0-based).
    pub set_index: u32,
    /// Position name, `D1` to `I4`.
    pub position: String,
    /// Planned vertical-axis angle, as true azimuth (radians).
    pub phi_rad: f64,
    /// Planned horizontal-axis angle (radians).
    pub beta_rad: f64,
}

/// One measured set with its readings and reduction results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetRecord {
    /// Index of the set within the observation (0-based).
    pub set_index: u32,
    /// Start of the set's first reading.
    pub started_at: Timestamp,
    /// End of the set's last reading.
    pub ended_at: Timestamp,
    /// Every reading, in the order taken.
    pub readings: Vec<Reading>,
    /// The reduction results, usually one per method.
    pub results: Vec<SetResult>,
}

/// The averaged fluxgate output at one stop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FluxgateStats {
    /// Mean output (nT).
    pub mean_nt: f64,
    /// Standard deviation of the samples (nT).
    pub std_nt: f64,
    /// Number of samples averaged.
    pub n: u32,
}

/// The orientation of a variometer's components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum VarOrientation {
    /// Components h (magnetic north), e (magnetic east), z (down).
    Hez,
    /// Components x (geographic north), y (east), z (down).
    Xyz,
}
text_enum!(VarOrientation { Hez = "HEZ", Xyz = "XYZ" });

/// The variometer's three components at a reading's time, nT.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VariometerSample {
    /// Which components these are: HEZ or XYZ.
    pub orientation: VarOrientation,
    /// The h or x component (nT).
    pub h_x_nt: f64,
    /// The e or y component (nT).
    pub e_y_nt: f64,
    /// The z component (nT).
    pub z_nt: f64,
}

/// One raw reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    /// Position name: `D1` to `I4`, or `MarkUp` and `MarkDown` for the mark's two faces.
    pub position: String,
    /// What it measures.
    pub kind: ReadingKind,
    /// Start of the averaging interval (for a mark reading, the time of the first scan
    /// point).
    pub started_at: Timestamp,
    /// End of the averaging interval (for a mark reading, the time of the last scan point).
    pub ended_at: Timestamp,
    /// Vertical-axis encoder reading, raw circle (radians); for a mark reading, the fitted
    /// peak's circle reading.
    pub phi_rad: f64,
    /// Horizontal-axis encoder reading (radians).
    pub beta_rad: f64,
    /// Fluxgate statistics (`None` for mark readings).
    pub fluxgate: Option<FluxgateStats>,
    /// Inclinometer dip along the sensor azimuth (radians).
    pub dip_along_rad: Option<f64>,
    /// Inclinometer dip across the sensor azimuth (radians).
    pub dip_across_rad: Option<f64>,
    /// Inclinometer readings the dips average (`None` where there are no dips, and in
    /// readings stored before schema 4, which took one).
    pub inclinometer_reads: Option<u32>,
    /// The tilt (A, B) used for this reading (radians).
    pub tilt_rad: Option<(f64, f64)>,
    /// The variometer values used for this reading.
    pub variometer: Option<VariometerSample>,
    /// The scalar F used for this reading (nT), without the pier difference.
    pub scalar_f_nt: Option<f64>,
    /// Whether a re-point preceded this reading.
    pub repointed: bool,
    /// Further raw data as JSON text, e.g. a mark reading's laser scan.
    pub detail: Option<String>,
}

/// The baselines of one set, in the variometer's orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Baselines {
    /// HEZ variometer: H0 (nT), D0 (radians), Z0 (nT).
    Hez {
        /// H0, the baseline of the h (magnetic north) component (nT); the model's N0.
        h_nt: f64,
        /// D0, the declination baseline (radians).
        d_rad: f64,
        /// Z0, the baseline of the vertical component (nT).
        z_nt: f64,
    },
    /// XYZ variometer: X0, Y0, Z0 (nT).
    Xyz {
        /// X0, the baseline of the north component (nT).
        x_nt: f64,
        /// Y0, the baseline of the east component (nT).
        y_nt: f64,
        /// Z0, the baseline of the vertical component (nT).
        z_nt: f64,
    },
}

/// A quality flag raised on a result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityFlag {
    /// Short code of the check (`residual_rms`, `offset_halves`, ...).
    pub code: String,
    /// How serious it is: a warning, or bad.
    pub severity: Severity,
    /// Explanation for the operator.
    pub message: String,
    /// The value the check found.
    pub value: Option<f64>,
    /// The limit it was checked against.
    pub limit: Option<f64>,
}

/// The reduction of one set by one method and algorithm version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetResult {
    /// The reduction method (`exact` or `first-order`).
    pub method: String,
    /// The version of the reduction algorithm.
    pub algorithm_version: String,
    /// When it was computed.
    pub computed_at: Timestamp,
    /// The instant that D, I and F refer to.
    pub reference_time: Timestamp,
    /// Declination (radians).
    pub d_rad: f64,
    /// Inclination (radians).
    pub i_rad: f64,
    /// Total field at the DI pier (nT).
    pub f_nt: f64,
    /// Horizontal intensity (nT).
    pub h_nt: f64,
    /// Vertical intensity (nT).
    pub z_nt: f64,
    /// The component baselines.
    pub baselines: Baselines,
    /// The scalar baseline F(DI pier) − F(scalar) (nT).
    pub baseline_f_nt: Option<f64>,
    /// Fluxgate offset S0 (nT).
    pub s0_nt: Option<f64>,
    /// Collimation term δ·H (nT).
    pub delta_h_nt: Option<f64>,
    /// Collimation term ε·Z (nT).
    pub epsilon_z_nt: Option<f64>,
    /// S0 from the D half alone (nT).
    pub s0_d_nt: Option<f64>,
    /// S0 from the I half alone (nT).
    pub s0_i_nt: Option<f64>,
    /// ε·Z from the D half alone (nT).
    pub epsilon_z_d_nt: Option<f64>,
    /// ε·Z from the I half alone (nT).
    pub epsilon_z_i_nt: Option<f64>,
    /// RMS of the exact fit's fluxgate residuals (nT); `None` for the first-order method.
    pub residual_rms_nt: Option<f64>,
    /// The set's tilt (A, B) (radians).
    pub tilt_rad: Option<(f64, f64)>,
    /// Standard uncertainty of D (radians).
    pub sigma_d_rad: Option<f64>,
    /// Standard uncertainty of I (radians).
    pub sigma_i_rad: Option<f64>,
    /// Standard uncertainty of S0 (nT).
    pub sigma_s0_nt: Option<f64>,
    /// Standard uncertainty of δ·H (nT).
    pub sigma_delta_h_nt: Option<f64>,
    /// Standard uncertainty of ε·Z (nT).
    pub sigma_epsilon_z_nt: Option<f64>,
    /// The fluxgate scale value the reduction used (`None` in results older than schema 3).
    pub fluxgate_scale: Option<f64>,
    /// Standard uncertainty of the scale value, when the set's scale readings measured it.
    pub sigma_fluxgate_scale: Option<f64>,
    /// Quality flags raised on this result.
    pub flags: Vec<QualityFlag>,
}

impl SetResult {
    /// Returns whether no flag marks this result as bad.
    pub fn is_good(&self) -> bool {
        self.flags.iter().all(|f| f.severity != Severity::Bad)
    }
}

/// An observation's row as stored, without its sets.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationSummary {
    /// Database id.
    pub id: ObservationId,
    /// The scheduled run it served (`None` for a manual run).
    pub scheduled_at: Option<Timestamp>,
    /// Why it ran.
    pub trigger: Trigger,
    /// Which attempt at its scheduled run it was (1 for the first).
    pub attempt: u32,
    /// When it started.
    pub started_at: Timestamp,
    /// When it ended (`None` while running, and after it was found running at start-up).
    pub ended_at: Option<Timestamp>,
    /// Its state.
    pub status: Status,
    /// Why it failed or was aborted.
    pub reason: Option<String>,
    /// IAGA code of the station.
    pub station: String,
    /// The daemon's version it ran with.
    pub software_version: String,
    /// How long it took in instrument time (seconds); `None` unless complete.
    pub instrument_time_s: Option<f64>,
    /// Number of motor moves; `None` unless complete.
    pub moves: Option<u32>,
}

/// A stored result, with the ids of its set and observation.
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
    /// Index of the set within the observation (0-based).
    pub set_index: u32,
    /// Start of the set's first reading.
    pub started_at: Timestamp,
    /// End of the set's last reading.
    pub ended_at: Timestamp,
    /// The raw readings, in the order taken.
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
    /// Its plan (only complete observations have one).
    pub plan: Option<Plan>,
    /// Its sets, with their readings and results.
    pub sets: Vec<StoredSet>,
}

/// An attempt that produced no complete observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// The scheduled run it was for.
    pub scheduled_at: Option<Timestamp>,
    /// When it happened.
    pub at: Timestamp,
    /// What came of it.
    pub outcome: Outcome,
    /// The stage where it stopped: `config`, `pre-check`, `sequence`, `scalar`, `reduction`,
    /// `schedule`, or `observation` for one found running at start-up.
    pub stage: String,
    /// Why it stopped, in words for the operator.
    pub reason: String,
    /// The observation row, when one was started.
    pub observation_id: Option<ObservationId>,
}

/// What the daemon reports about itself, for `difluxd status`.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonState {
    /// Process id.
    pub pid: u32,
    /// The daemon's version.
    pub software_version: String,
    /// When the process started.
    pub started_at: Timestamp,
    /// When it last gave a sign of life.
    pub heartbeat_at: Timestamp,
    /// A short state word: `idle`, `observing` or `stopped`.
    pub state: String,
    /// More about the state, e.g. the next run while idle, or the scheduled run being
    /// observed.
    pub detail: Option<String>,
    /// The next scheduled observation.
    pub next_run_at: Option<Timestamp>,
}

impl DaemonState {
    /// Returns whether the daemon counts as running at `now`: not `stopped`, and its
    /// heartbeat no older than `max_silence`.
    pub fn is_alive(&self, now: Timestamp, max_silence: jiff::SignedDuration) -> bool {
        self.state != "stopped" && now.duration_since(self.heartbeat_at) <= max_silence
    }
}

/// A column of a row that does not hold what its record needs: missing, of another type, NULL
/// where a value is required, or a value out of range or unknown.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("column {column}: {problem}")]
pub struct ColumnError {
    /// The column's name.
    pub column: String,
    /// What is wrong with it.
    pub problem: String,
}

impl ColumnError {
    /// The problem `problem` of column `column`.
    pub fn new(column: &str, problem: impl std::fmt::Display) -> ColumnError {
        ColumnError {
            column: column.to_string(),
            problem: problem.to_string(),
        }
    }
}

/// A row of the station's database or of the central store, read column by column.
///
/// The readings, results, flags and planned positions of both databases have the same columns;
/// only how each stores an instant (text in SQLite, `timestamptz` in PostgreSQL) and how wide
/// its integers are differ, and that is what each database's implementation says. The records
/// are then put together once, by [`reading_from`], [`result_from`], [`flag_from`] and
/// [`planned_position_from`].
pub trait Columns {
    /// A real number; `None` when NULL.
    fn real(&self, column: &str) -> Result<Option<f64>, ColumnError>;
    /// An integer of whatever width the column has; `None` when NULL.
    fn integer(&self, column: &str) -> Result<Option<i64>, ColumnError>;
    /// A text; `None` when NULL.
    fn text(&self, column: &str) -> Result<Option<String>, ColumnError>;
    /// A truth value; `None` when NULL.
    fn boolean(&self, column: &str) -> Result<Option<bool>, ColumnError>;
    /// An instant; `None` when NULL.
    fn instant(&self, column: &str) -> Result<Option<Timestamp>, ColumnError>;
}

fn required<T>(column: &str, value: Option<T>) -> Result<T, ColumnError> {
    value.ok_or_else(|| ColumnError::new(column, "NULL where a value is required"))
}

fn real(r: &impl Columns, column: &str) -> Result<f64, ColumnError> {
    required(column, r.real(column)?)
}

fn text(r: &impl Columns, column: &str) -> Result<String, ColumnError> {
    required(column, r.text(column)?)
}

fn instant(r: &impl Columns, column: &str) -> Result<Timestamp, ColumnError> {
    required(column, r.instant(column)?)
}

fn opt_count(r: &impl Columns, column: &str) -> Result<Option<u32>, ColumnError> {
    r.integer(column)?
        .map(|v| {
            u32::try_from(v).map_err(|_| ColumnError::new(column, format!("{v} is out of range")))
        })
        .transpose()
}

fn count(r: &impl Columns, column: &str) -> Result<u32, ColumnError> {
    required(column, opt_count(r, column)?)
}

fn text_enum_of<T>(
    r: &impl Columns,
    column: &str,
    parse: fn(&str) -> Option<T>,
) -> Result<T, ColumnError> {
    let s = text(r, column)?;
    parse(&s).ok_or_else(|| ColumnError::new(column, format!("unknown value {s:?}")))
}

/// The tilt columns (A, B) of a reading or a result; `None` unless both are set.
fn tilt_from(r: &impl Columns) -> Result<Option<(f64, f64)>, ColumnError> {
    Ok(match (r.real("tilt_a_rad")?, r.real("tilt_b_rad")?) {
        (Some(a), Some(b)) => Some((a, b)),
        _ => None,
    })
}

/// A raw reading from its row of `readings`.
pub fn reading_from(r: &impl Columns) -> Result<Reading, ColumnError> {
    let fluxgate = match r.real("fluxgate_mean_nt")? {
        Some(mean_nt) => Some(FluxgateStats {
            mean_nt,
            std_nt: r.real("fluxgate_std_nt")?.unwrap_or(f64::NAN),
            n: opt_count(r, "fluxgate_n")?.unwrap_or(0),
        }),
        None => None,
    };
    let variometer = match r.text("var_orientation")? {
        Some(o) => Some(VariometerSample {
            orientation: VarOrientation::parse(&o).ok_or_else(|| {
                ColumnError::new("var_orientation", format!("unknown value {o:?}"))
            })?,
            h_x_nt: real(r, "var_h_x_nt")?,
            e_y_nt: real(r, "var_e_y_nt")?,
            z_nt: real(r, "var_z_nt")?,
        }),
        None => None,
    };
    Ok(Reading {
        position: text(r, "position")?,
        kind: text_enum_of(r, "kind", ReadingKind::parse)?,
        started_at: instant(r, "started_at")?,
        ended_at: instant(r, "ended_at")?,
        phi_rad: real(r, "phi_rad")?,
        beta_rad: real(r, "beta_rad")?,
        fluxgate,
        dip_along_rad: r.real("dip_along_rad")?,
        dip_across_rad: r.real("dip_across_rad")?,
        inclinometer_reads: opt_count(r, "inclinometer_reads")?,
        tilt_rad: tilt_from(r)?,
        variometer,
        scalar_f_nt: r.real("scalar_f_nt")?,
        repointed: required("repointed", r.boolean("repointed")?)?,
        detail: r.text("detail")?,
    })
}

/// The baselines of a row of `results`, in the orientation it names.
pub fn baselines_from(r: &impl Columns) -> Result<Baselines, ColumnError> {
    let orientation = text(r, "orientation")?;
    Ok(match orientation.as_str() {
        "HEZ" => Baselines::Hez {
            h_nt: real(r, "baseline_h_nt")?,
            d_rad: real(r, "baseline_d_rad")?,
            z_nt: real(r, "baseline_z_nt")?,
        },
        "XYZ" => Baselines::Xyz {
            x_nt: real(r, "baseline_x_nt")?,
            y_nt: real(r, "baseline_y_nt")?,
            z_nt: real(r, "baseline_z_nt")?,
        },
        o => {
            return Err(ColumnError::new(
                "orientation",
                format!("unknown value {o:?}"),
            ));
        }
    })
}

/// A result from its row of `results`, with the quality flags read from its rows of
/// `quality_flags`.
pub fn result_from(r: &impl Columns, flags: Vec<QualityFlag>) -> Result<SetResult, ColumnError> {
    Ok(SetResult {
        method: text(r, "method")?,
        algorithm_version: text(r, "algorithm_version")?,
        computed_at: instant(r, "computed_at")?,
        reference_time: instant(r, "reference_time")?,
        d_rad: real(r, "d_rad")?,
        i_rad: real(r, "i_rad")?,
        f_nt: real(r, "f_nt")?,
        h_nt: real(r, "h_nt")?,
        z_nt: real(r, "z_nt")?,
        baselines: baselines_from(r)?,
        baseline_f_nt: r.real("baseline_f_nt")?,
        s0_nt: r.real("s0_nt")?,
        delta_h_nt: r.real("delta_h_nt")?,
        epsilon_z_nt: r.real("epsilon_z_nt")?,
        s0_d_nt: r.real("s0_d_nt")?,
        s0_i_nt: r.real("s0_i_nt")?,
        epsilon_z_d_nt: r.real("epsilon_z_d_nt")?,
        epsilon_z_i_nt: r.real("epsilon_z_i_nt")?,
        residual_rms_nt: r.real("residual_rms_nt")?,
        tilt_rad: tilt_from(r)?,
        sigma_d_rad: r.real("sigma_d_rad")?,
        sigma_i_rad: r.real("sigma_i_rad")?,
        sigma_s0_nt: r.real("sigma_s0_nt")?,
        sigma_delta_h_nt: r.real("sigma_delta_h_nt")?,
        sigma_epsilon_z_nt: r.real("sigma_epsilon_z_nt")?,
        fluxgate_scale: r.real("fluxgate_scale")?,
        sigma_fluxgate_scale: r.real("sigma_fluxgate_scale")?,
        flags,
    })
}

/// A quality flag from its row of `quality_flags`.
pub fn flag_from(r: &impl Columns) -> Result<QualityFlag, ColumnError> {
    Ok(QualityFlag {
        code: text(r, "code")?,
        severity: text_enum_of(r, "severity", Severity::parse)?,
        message: text(r, "message")?,
        value: r.real("value")?,
        limit: r.real("limit_value")?,
    })
}

/// A planned stop from its row of `plan_positions`.
pub fn planned_position_from(r: &impl Columns) -> Result<PlannedPosition, ColumnError> {
    Ok(PlannedPosition {
        set_index: count(r, "set_index")?,
        position: text(r, "position")?,
        phi_rad: real(r, "phi_rad")?,
        beta_rad: real(r, "beta_rad")?,
    })
}

/// A plan from its row of `plans` and its planned stops, in order.
pub fn plan_from(r: &impl Columns, positions: Vec<PlannedPosition>) -> Result<Plan, ColumnError> {
    Ok(Plan {
        basis: text_enum_of(r, "basis", PlanBasis::parse)?,
        predicted_d_rad: real(r, "predicted_d_rad")?,
        predicted_i_rad: real(r, "predicted_i_rad")?,
        sets: count(r, "sets")?,
        readings_per_position: count(r, "readings_per_position")?,
        positions,
    })
}

/// An observation's summary from its row of `observations`; `id_column` holds its station's
/// row number (`id` in the station's database, `station_row` in the central store).
pub fn summary_from(r: &impl Columns, id_column: &str) -> Result<ObservationSummary, ColumnError> {
    Ok(ObservationSummary {
        id: required(id_column, r.integer(id_column)?)?,
        scheduled_at: r.instant("scheduled_at")?,
        trigger: text_enum_of(r, "trigger", Trigger::parse)?,
        attempt: count(r, "attempt")?,
        started_at: instant(r, "started_at")?,
        ended_at: r.instant("ended_at")?,
        status: text_enum_of(r, "status", Status::parse)?,
        reason: r.text("reason")?,
        station: text(r, "station")?,
        software_version: text(r, "software_version")?,
        instrument_time_s: r.real("instrument_time_s")?,
        moves: opt_count(r, "moves")?,
    })
}
