//! Benchmarks of difluxd on the simulated instrument.
//!
//! Each simulated night starts a fresh [`diflux_sim::Simulator`] (its own seed and start time,
//! so the field, the stop scatter and every noise differ), connects the real drivers over the
//! protocol links, runs one full observation with [`diflux_station::run_sequence`], reduces it
//! with the station's IAGA-2002 variometer files by the exact and the first-order method, and
//! compares D, I and the baselines with the simulator's truth at the reduction's reference
//! time. The same nights are observed with the near-zero and the iterate-to-null strategy.

pub mod stats;

use std::path::{Path, PathBuf};

use diflux_devices::config::ModbusVia;

use diflux_formats::file_pattern::FilePattern;
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig};
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi};
use diflux_model::random::keyed_unit;
use diflux_model::{Limits, Orientation, Reduction};
use diflux_pipeline::quality::QualityLimits;
use diflux_pipeline::{ReduceSettings, reduce_observation};
use diflux_sequencer::{Observation, Order, Plan, Prediction, SequenceError, Sequencer, Strategy};
use diflux_sim::SimConfig;
use diflux_station::observation::{ExpectedMark, mark_plan, park_pose};
use diflux_station::simulated::{SimulatedStation, SimulatedStationError};
use diflux_station::{Clock, RunSettings, axis_travel, run_sequence};

/// Why a night could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The simulator did not start.
    #[error("night {night}: simulator: {source}")]
    Simulator {
        /// Night index.
        night: usize,
        /// The simulator's error.
        #[source]
        source: diflux_sim::SimError,
    },
    /// The drivers could not be set up.
    #[error("night {night}: devices: {message}")]
    Devices {
        /// Night index.
        night: usize,
        /// What failed.
        message: String,
    },
    /// The calibration observation measured no fluxgate scale value (`--known-scale`).
    #[error("night {night}: the scale calibration measured no fluxgate scale value")]
    Calibration {
        /// Night index.
        night: usize,
    },
}

/// One simulated night: its seed and the instrument time it starts at.
#[derive(Debug, Clone, PartialEq)]
pub struct Night {
    /// Index (0-based) in the run.
    pub index: usize,
    /// The simulator's seed.
    pub seed: u64,
    /// Start, `YYYY-MM-DDTHH:MM:SSZ`.
    pub start: String,
    /// Error of the pointing prediction in D and I (radians): last night's baseline is not
    /// exact, and the first night starts from configured values.
    pub prediction_error: (f64, f64),
}

/// `n` nights: one a day from 2026-03-01, starting between 01:00 and 04:59 UTC, each with its
/// own seed and a prediction error within ±3′ in D and ±2′ in I.
pub fn nights(n: usize) -> Vec<Night> {
    // 2026-03-01T00:00:00Z.
    const BASE: i64 = 1_772_323_200;
    (0..n)
        .map(|k| {
            let seed = 10_007 + 7919 * k as u64;
            let minutes = 60 + (k as i64 * 37) % 240;
            let start = BASE + 86_400 * k as i64 + 60 * minutes;
            let (u1, u2) = (keyed_unit(seed, 1), keyed_unit(seed, 2));
            Night {
                index: k,
                seed,
                start: format_utc(start),
                prediction_error: (
                    (2.0 * u1 - 1.0) * 3.0 * ARCMIN,
                    (2.0 * u2 - 1.0) * 2.0 * ARCMIN,
                ),
            }
        })
        .collect()
}

/// Unix seconds as `YYYY-MM-DDTHH:MM:SSZ` (proleptic Gregorian calendar).
pub fn format_utc(unix_s: i64) -> String {
    match jiff::Timestamp::from_second(unix_s) {
        Ok(t) => t.strftime("%Y-%m-%dT%H:%M:%SZ").to_string(),
        Err(_) => format!("{unix_s} s (outside the calendar)"),
    }
}

/// Instrument time spent on the mark: for each face, from the end of the last reading or
/// scan before it (or the start) to its last scan point (the slews to the scans and between
/// their stops included). In one tour either face may come anywhere in the first set.
fn mark_time_s(obs: &Observation, started: f64) -> f64 {
    let faces = [obs.mark_upright.times, obs.mark_inverted.times];
    let ends: Vec<f64> = obs
        .sets
        .iter()
        .flat_map(|s| &s.readings)
        .map(|r| r.measurement.time + 0.5 * r.measurement.duration_s)
        .chain(faces.iter().map(|f| f.1))
        .collect();
    faces
        .iter()
        .map(|&(first, last)| {
            let before = ends
                .iter()
                .copied()
                .filter(|&t| t < first)
                .fold(started, f64::max);
            last - before
        })
        .sum()
}

/// Which of the simulator's error sources are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sources {
    /// The simulator's defaults: everything on.
    All,
    /// No random part: no noise anywhere, no stop scatter, no irregular field variation.
    Noiseless,
    /// Fluxgate scale factor exactly 1.
    NoScaleError,
    /// The terms the reduction does not model (wobble E, F, encoder errors K, G, axis tilt M)
    /// are zero.
    NoUnmodelled,
    /// No horizontal-axis wobble (E, F).
    NoWobble,
    /// No encoder errors (K, G).
    NoEncoderErrors,
    /// No horizontal-axis tilt (M).
    NoAxisTilt,
    /// No noise on the mark detector's level.
    NoMarkNoise,
    /// The inclinometer without noise.
    NoInclinometerNoise,
    /// The fluxgate without noise.
    NoFluxgateNoise,
    /// The motors stop exactly where commanded.
    NoStopScatter,
    /// No irregular field variation and no variometer noise.
    NoFieldNoise,
    /// Noiseless, scale 1 and no unmodelled terms: what remains is the method itself.
    Ideal,
}

impl Sources {
    /// Every variant, in table order.
    pub const ALL: [Sources; 13] = [
        Sources::All,
        Sources::Noiseless,
        Sources::NoScaleError,
        Sources::NoUnmodelled,
        Sources::NoWobble,
        Sources::NoEncoderErrors,
        Sources::NoAxisTilt,
        Sources::NoMarkNoise,
        Sources::NoInclinometerNoise,
        Sources::NoFluxgateNoise,
        Sources::NoStopScatter,
        Sources::NoFieldNoise,
        Sources::Ideal,
    ];

    /// Name on the command line (`--sources`).
    pub fn key(self) -> &'static str {
        match self {
            Sources::All => "all",
            Sources::Noiseless => "noiseless",
            Sources::NoScaleError => "no-scale-error",
            Sources::NoUnmodelled => "no-unmodelled",
            Sources::NoWobble => "no-wobble",
            Sources::NoEncoderErrors => "no-encoder-errors",
            Sources::NoAxisTilt => "no-axis-tilt",
            Sources::NoMarkNoise => "no-mark-noise",
            Sources::NoInclinometerNoise => "no-inclinometer-noise",
            Sources::NoFluxgateNoise => "no-fluxgate-noise",
            Sources::NoStopScatter => "no-stop-scatter",
            Sources::NoFieldNoise => "no-field-noise",
            Sources::Ideal => "ideal",
        }
    }

    /// The setting named `key` on the command line.
    pub fn from_key(key: &str) -> Option<Sources> {
        Sources::ALL.into_iter().find(|s| s.key() == key)
    }

    /// Short label for tables.
    pub fn label(self) -> &'static str {
        match self {
            Sources::All => "all sources (defaults)",
            Sources::Noiseless => "noiseless()",
            Sources::NoScaleError => "fluxgate scale = 1",
            Sources::NoUnmodelled => "no E, F, K, G, M",
            Sources::NoWobble => "no wobble E, F",
            Sources::NoEncoderErrors => "no encoder errors K, G",
            Sources::NoAxisTilt => "no axis tilt M",
            Sources::NoMarkNoise => "no mark noise",
            Sources::NoInclinometerNoise => "no inclinometer noise",
            Sources::NoFluxgateNoise => "no fluxgate noise",
            Sources::NoStopScatter => "no stop scatter",
            Sources::NoFieldNoise => "no irregular field, no variometer noise",
            Sources::Ideal => "ideal (noiseless, scale 1, no E..M)",
        }
    }

    /// The simulator configuration with this variant's sources turned off.
    pub fn apply(self, mut cfg: SimConfig) -> SimConfig {
        let unmodelled = |c: &mut SimConfig| {
            let i = &mut c.instrument;
            i.wobble_e_arcsec = 0.0;
            i.wobble_f_arcsec = 0.0;
            i.encoder_k_arcsec = 0.0;
            i.encoder_g_arcsec = 0.0;
            i.axis_tilt_m_arcsec = 0.0;
        };
        match self {
            Sources::All => {}
            Sources::Noiseless => cfg = cfg.noiseless(),
            Sources::NoScaleError => cfg.fluxgate.scale = 1.0,
            Sources::NoUnmodelled => unmodelled(&mut cfg),
            Sources::NoWobble => {
                cfg.instrument.wobble_e_arcsec = 0.0;
                cfg.instrument.wobble_f_arcsec = 0.0;
            }
            Sources::NoEncoderErrors => {
                cfg.instrument.encoder_k_arcsec = 0.0;
                cfg.instrument.encoder_g_arcsec = 0.0;
            }
            Sources::NoAxisTilt => cfg.instrument.axis_tilt_m_arcsec = 0.0,
            Sources::NoMarkNoise => cfg.mark.noise = 0.0,
            Sources::NoInclinometerNoise => cfg.inclinometer.noise_arcsec = 0.0,
            Sources::NoFluxgateNoise => cfg.fluxgate.noise_nt = 0.0,
            Sources::NoStopScatter => {
                cfg.instrument.stop_scatter_arcmin = 0.0;
                cfg.instrument.stop_scatter_floor_arcsec = 0.0;
                cfg.instrument.stop_scatter_per_degree_arcsec = 0.0;
            }
            Sources::NoFieldNoise => {
                cfg.field.irregular_nt = 0.0;
                cfg.variometer.noise_nt = 0.0;
            }
            Sources::Ideal => {
                cfg = cfg.noiseless();
                cfg.fluxgate.scale = 1.0;
                unmodelled(&mut cfg);
            }
        }
        cfg
    }
}

/// How each night is run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Instrument seconds per real second.
    pub speed: f64,
    /// The Modbus link of motors and encoders.
    pub via: ModbusVia,
    /// Directory under which each night's simulator gets its own directory.
    pub dir: PathBuf,
    /// Turn across the null for the scale readings after D1 and I1 (radians; 0 for none).
    pub scale_offset: f64,
    /// Slew speed of both axes (°/s), with the acceleration that reaches it in 2 s; `None`
    /// for the drivers' default (10 °/s, 5 °/s²).
    pub slew_deg_s: Option<f64>,
    /// The order of the near-zero strategy's positions; the conventional strategy keeps
    /// [`Order::Halves`], since the zero method nulls I in the meridian it found in D.
    pub near_zero_order: Order,
    /// A fluxgate scale value measured before: the near-zero strategy then takes no scale
    /// readings and every set is reduced with it, as a station does between its measuring
    /// nights (`plan.scale_interval_days`); `None` takes the scale readings.
    pub known_scale: Option<f64>,
}

impl RunOptions {
    /// Returns the built-in simulated station's options (`config/simulated.toml`: its scale
    /// offset), over RTU. Its settle times and fluxgate averaging reach each night as the
    /// station's own [`RunSettings`], made from the same configuration.
    pub fn new(speed: f64, dir: &Path) -> Self {
        let station = diflux_config::Config::simulated();
        Self {
            speed,
            via: ModbusVia::Rtu,
            dir: dir.to_path_buf(),
            scale_offset: station.plan.scale_offset_arcmin * ARCMIN,
            slew_deg_s: None,
            near_zero_order: Order::Halves,
            known_scale: None,
        }
    }
}

/// The conventional strategy the benchmark compares with: the zero method, which neglects the
/// residual and must therefore null to the accuracy it is to reach: 0.5″ (|S| ≤ 0.066 nT in D,
/// 0.12 nT in I at this station), at most 30 corrections per position.
pub const CONVENTIONAL: Strategy = Strategy::IterateToNull {
    tolerance: 0.5 * ARCSEC,
    max_iterations: 30,
};

/// Errors of one reduction against the truth (observed − true).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors {
    /// Declination (arcsec).
    pub d_arcsec: f64,
    /// Inclination (arcsec).
    pub i_arcsec: f64,
    /// Total intensity (nT).
    pub f_nt: f64,
    /// N0 (nT).
    pub n0_nt: f64,
    /// D0 (arcsec).
    pub d0_arcsec: f64,
    /// Z0 (nT).
    pub z0_nt: f64,
}

/// What one night gave.
#[derive(Debug, Clone, PartialEq)]
pub struct NightResult {
    /// The night.
    pub night: Night,
    /// Attempts it took (more than 1 after a device timeout).
    pub attempts: usize,
    /// Instrument time from start to parked (s).
    pub instrument_time_s: f64,
    /// Instrument time less the mark scans with the slews to them (s): the D and I positions.
    pub positions_time_s: f64,
    /// Move commands of the whole observation (mark scans included).
    pub moves: usize,
    /// Move commands after the mark scans: those of the D and I positions.
    pub position_moves: usize,
    /// Readings rejected as out of the linear range.
    pub rejected: usize,
    /// Error of the circle offset found from the mark (arcsec): it enters D one to one.
    pub circle_offset_arcsec: f64,
    /// Error of the fitted tilt A, B against the truth (arcsec).
    pub tilt_arcsec: (f64, f64),
    /// Exact reduction's errors; `Err` says why the set has none.
    pub exact: Result<Errors, String>,
    /// First-order reduction's errors.
    pub first_order: Result<Errors, String>,
    /// The fluxgate scale value the set's scale readings measured (exact reduction), if any.
    pub measured_scale: Option<f64>,
}

/// Why a night's observation stopped early.
#[derive(Debug, Clone, PartialEq)]
pub struct NightFailure {
    /// The sequence's error.
    pub reason: String,
    /// A device stopped answering (a timeout on a loaded host, not the method): such a night
    /// is run again.
    pub device: bool,
    /// Attempts made.
    pub attempts: usize,
}

impl std::fmt::Display for NightFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (attempt {})", self.reason, self.attempts)
    }
}

/// A night that ran, or why the sequence stopped.
pub type NightOutcome = Result<NightResult, NightFailure>;

/// Attempts per night when a device stops answering.
pub const ATTEMPTS: usize = 3;

/// Runs one night with `strategy` and the given error sources, again (up to [`ATTEMPTS`])
/// when a device stopped answering; `Ok(Err(..))` when the observation failed, which the
/// tables count.
pub async fn run_night(
    night: &Night,
    strategy: Strategy,
    sources: Sources,
    options: &RunOptions,
) -> Result<NightOutcome, EvalError> {
    let mut attempt = 1;
    loop {
        match run_once(night, strategy, sources, options, attempt).await? {
            Err(f) if f.device && attempt < ATTEMPTS => attempt += 1,
            other => return Ok(other),
        }
    }
}

/// Where the station's two-stage mark scan is centred: where the upright line of sight meets
/// the mark (as last night's reading would be); the inverted face at that + 180°.
fn expected_mark(cfg: &SimConfig) -> ExpectedMark {
    ExpectedMark {
        upright: (cfg.mark.azimuth_deg - cfg.instrument.azimuth_zero_deg) * DEG,
        inverted: None,
    }
}

async fn run_once(
    night: &Night,
    strategy: Strategy,
    sources: Sources,
    options: &RunOptions,
    attempt: usize,
) -> Result<NightOutcome, EvalError> {
    let mut cfg = sources.apply(SimConfig::default());
    // The instrument starts where the station parked it the night before (`park_pose`): the
    // line of sight up in the upright mark's azimuth.
    let parked = park_pose(expected_mark(&cfg));
    cfg.instrument.initial_azimuth_deg = parked.0 / DEG;
    cfg.instrument.initial_elevation_deg = parked.1 / DEG;
    cfg.seed = night.seed;
    cfg.clock.speed = options.speed;
    cfg.clock.start = Some(night.start.clone());
    cfg.endpoints.tcp_port = 0;
    let tag = match strategy {
        Strategy::NearZero => "nz",
        Strategy::IterateToNull { .. } => "it",
    };
    let dir = options.dir.join(format!(
        "night-{:04}-{tag}-{sources:?}-{attempt}",
        night.index
    ));
    let slew = options.slew_deg_s;
    let sim = SimulatedStation::start(cfg.clone(), &dir, options.via, |drivers| {
        if let Some(speed) = slew {
            for motor in [&mut drivers.motor_azimuth, &mut drivers.motor_elevation] {
                motor.speed_deg_s = speed;
                motor.accel_deg_s2 = speed / 2.0;
            }
        }
    })
    .await
    .map_err(|e| match e {
        SimulatedStationError::Simulator(source) => EvalError::Simulator {
            night: night.index,
            source,
        },
        SimulatedStationError::Devices(e) => EvalError::Devices {
            night: night.index,
            message: e.to_string(),
        },
    })?;
    let devices = &sim.devices;
    let truth = sim.truth();
    let clock = &sim.clock;
    let station = diflux_config::Config::simulated();
    let expected = expected_mark(&cfg);
    let mut mark = mark_plan(&station.mark, expected);
    mark.azimuth = truth.mark_azimuth();
    let mut plan = Plan::with_mark(mark);
    plan.park = park_pose(expected);
    plan.strategy = strategy;
    plan.travel = match axis_travel(devices).await {
        Ok(travel) => travel,
        // Like a timeout inside the sequence: the host, not the method; run again.
        Err(e) => {
            end_night(sim, &dir);
            return Ok(Err(NightFailure {
                device: true,
                reason: format!("reading the axes' travel: {e}"),
                attempts: attempt,
            }));
        }
    };
    // The conventional zero method has no use for scale readings: its residuals are nulled.
    if strategy == Strategy::NearZero {
        if options.known_scale.is_none() {
            plan.scale_offset = options.scale_offset;
        }
        plan.order = options.near_zero_order;
    }
    let field = truth.field_at(clock.now());
    let prediction = Prediction {
        declination: field.declination + night.prediction_error.0,
        inclination: field.inclination + night.prediction_error.1,
        intensity: field.intensity,
    };
    let (_tx, rx) = tokio::sync::watch::channel(false);
    let outcome = run_sequence(
        Sequencer::new(plan, prediction),
        devices,
        clock,
        RunSettings::from_config(&station, &sim.fluxgate),
        rx,
        |_| {},
    )
    .await;
    if let Some(e) = outcome.error {
        end_night(sim, &dir);
        return Ok(Err(NightFailure {
            device: matches!(e, SequenceError::Stopped(_)),
            reason: e.to_string(),
            attempts: attempt,
        }));
    }
    let obs = outcome.observation;
    let mark_moves = obs.mark_upright.points.len() + obs.mark_inverted.points.len();
    // The variometer file is written every few instrument seconds: make sure it covers the
    // last reading before it is read.
    clock.sleep(5.0).await;
    let mut variometer = Variometer::new(VariometerConfig {
        dir: sim.variometer_dir().to_path_buf(),
        pattern: FilePattern::parse("{iaga}%Y%m%dvsec.sec").unwrap(),
        iaga: cfg.variometer.iaga_code.clone(),
        gaps: GapLimits::default(),
    });
    let cell = std::cell::RefCell::new(&mut variometer);
    let var_at = |time: f64| {
        cell.borrow_mut()
            .vector_at(diflux_model::time::timestamp(time))
            .ok()
            .map(|v| v.vector)
    };
    let settings = ReduceSettings {
        orientation: Orientation::Hez,
        delta_f_nt: truth.pier_difference_nt(),
        limits: Limits::default(),
        quality: QualityLimits::default(),
        fluxgate_scale: options.known_scale.unwrap_or(1.0),
    };
    let reduced = reduce_observation(&obs, &settings, &var_at, &[]);
    let set = &reduced[0];
    let against_truth = |r: &Result<Reduction, diflux_pipeline::SetError>| match r {
        Err(e) => Err(e.to_string()),
        Ok(r) => Ok(errors(r, &truth)),
    };
    let true_a = cfg.instrument.tilt_a_arcsec;
    let true_b = cfg.instrument.tilt_b_arcsec;
    let result = NightResult {
        night: night.clone(),
        attempts: attempt,
        instrument_time_s: outcome.instrument_time_s,
        positions_time_s: outcome.instrument_time_s - mark_time_s(&obs, outcome.started),
        moves: obs.moves,
        position_moves: obs.moves - mark_moves,
        rejected: obs.rejected_readings,
        circle_offset_arcsec: wrap_pi(obs.circle_offset - truth.azimuth_zero()) / ARCSEC,
        tilt_arcsec: set.tilt.map_or((f64::NAN, f64::NAN), |(a, b)| {
            (a / ARCSEC - true_a, b / ARCSEC - true_b)
        }),
        exact: against_truth(&set.exact),
        first_order: against_truth(&set.first_order),
        measured_scale: set
            .exact
            .as_ref()
            .ok()
            .filter(|r| r.fluxgate_scale.readings > 0)
            .map(|r| r.fluxgate_scale.value),
    };
    end_night(sim, &dir);
    Ok(Ok(result))
}

/// Stops a night's simulator and removes the files it wrote (its drivers closed first).
fn end_night(sim: SimulatedStation, dir: &Path) {
    sim.shutdown();
    let _ = std::fs::remove_dir_all(dir);
}

/// Observed minus true at the reduction's reference time.
fn errors(r: &Reduction, truth: &diflux_sim::Truth) -> Errors {
    let f = truth.field_at(r.reference_time);
    let b = r.baseline.map_or([f64::NAN; 3], |b| b.params());
    let tb = diflux_model::Baseline::from(truth.baseline_at(r.reference_time)).params();
    Errors {
        d_arcsec: wrap_pi(r.field.declination - f.declination) / ARCSEC,
        i_arcsec: (r.field.inclination - f.inclination) / ARCSEC,
        f_nt: r.field.intensity - f.intensity,
        n0_nt: b[0] - tb[0],
        d0_arcsec: wrap_pi(b[1] - tb[1]) / ARCSEC,
        z0_nt: b[2] - tb[2],
    }
}

/// Runs every night with `strategy` and `sources`, at most `jobs` at once; results in night
/// order.
pub async fn run_nights(
    nights: &[Night],
    strategy: Strategy,
    sources: Sources,
    options: &RunOptions,
    jobs: usize,
) -> Result<Vec<NightOutcome>, EvalError> {
    let mut out = Vec::with_capacity(nights.len());
    for chunk in nights.chunks(jobs.max(1)) {
        let mut set = tokio::task::JoinSet::new();
        for n in chunk {
            let (n, o) = (n.clone(), options.clone());
            set.spawn(async move {
                let r = run_night(&n, strategy, sources, &o).await;
                (n.index, r)
            });
        }
        let mut done = Vec::with_capacity(chunk.len());
        while let Some(j) = set.join_next().await {
            let (i, r) = j.map_err(|e| EvalError::Devices {
                night: usize::MAX,
                message: format!("a night's task failed: {e}"),
            })?;
            done.push((i, r?));
        }
        done.sort_by_key(|(i, _)| *i);
        out.extend(done.into_iter().map(|(_, r)| r));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::{Sources, format_utc, mark_time_s};
    use diflux_model::Position;
    use diflux_sequencer::{MarkScan, Measurement, Observation, PositionReading, SetRecord};

    #[test]
    fn the_mark_time_counts_each_face_from_whatever_came_before_it() {
        let reading = |time: f64| PositionReading {
            position: Position::D1,
            measurement: Measurement {
                time,
                duration_s: 1.0,
                phi: 0.0,
                beta: 0.0,
                s_nt: 0.0,
                s_std_nt: 0.0,
                samples: 10,
                saturated: false,
                dip_along: 0.0,
                dip_across: 0.0,
                dip_reads: 1,
                scalar_nt: None,
            },
            moves: 1,
            scale: false,
        };
        let scan = |times| MarkScan {
            times,
            ..MarkScan::default()
        };
        // Halves: the upright face from the start, the inverted one after the D half.
        let obs = Observation {
            mark_upright: scan((110.0, 120.0)),
            mark_inverted: scan((170.0, 180.0)),
            sets: vec![SetRecord {
                readings: vec![reading(130.5), reading(150.5), reading(190.5)],
            }],
            ..Observation::default()
        };
        assert_eq!(mark_time_s(&obs, 100.0), 20.0 + 29.0);
        // One tour: a reading first, then both faces one after the other.
        let obs = Observation {
            mark_upright: scan((130.0, 140.0)),
            mark_inverted: scan((150.0, 160.0)),
            sets: vec![SetRecord {
                readings: vec![reading(110.5), reading(170.5)],
            }],
            ..Observation::default()
        };
        assert_eq!(mark_time_s(&obs, 100.0), 29.0 + 20.0);
    }

    #[test]
    fn every_setting_of_the_sources_has_its_own_command_line_name() {
        for s in Sources::ALL {
            assert_eq!(Sources::from_key(s.key()), Some(s), "{}", s.key());
        }
        assert_eq!(Sources::from_key("no-such-source"), None);
    }

    #[test]
    fn formats_unix_seconds_as_utc() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(format_utc(1_797_063_330), "2026-12-12T08:15:30Z");
        assert_eq!(format_utc(-1), "1969-12-31T23:59:59Z");
    }
}
