//! A simulated year of nightly results written through the store's API, for the tests and
//! the documentation's examples: baselines drifting slowly with a seasonal term and
//! repeatability noise, a few sets flagged bad (with an outlying value), and raw readings
//! whose variometer and scalar values are consistent with the baselines.

use diflux_model::random::SplitMix64;
use diflux_model::{Baseline, Field, Orientation};
use diflux_store::{
    Baselines, CompletedObservation, FluxgateStats, NewObservation, Plan, PlanBasis,
    PlannedPosition, QualityFlag, Reading, ReadingKind, SetRecord, SetResult, Severity, Store,
    Trigger, VarOrientation, VariometerSample,
};
use jiff::{SignedDuration, Timestamp};

use crate::ReportError;

/// What the simulated year looks like.
#[derive(Debug, Clone, PartialEq)]
pub struct YearSpec {
    /// Year.
    pub year: i16,
    /// IAGA code.
    pub station: String,
    /// Variometer orientation of the results.
    pub orientation: VarOrientation,
    /// N0 (nT), D0 (radians), Z0 (nT) on January 1st for HEZ; X0, Y0, Z0 (nT) for XYZ.
    pub baseline: [f64; 3],
    /// Scalar baseline F(DI) − F(scalar) (nT).
    pub scalar_baseline_nt: f64,
    /// Drift of N0 and Z0 over the year (nT).
    pub drift_nt: [f64; 2],
    /// Sets per night.
    pub sets_per_night: u32,
    /// Every this many nights the sets are flagged bad (and off by 8 nT in N0).
    pub flag_every: u32,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for YearSpec {
    fn default() -> Self {
        Self {
            year: 2026,
            station: "TST".into(),
            orientation: VarOrientation::Hez,
            baseline: [20_880.0, (-12.5f64 / 60.0).to_radians(), 43_200.0],
            scalar_baseline_nt: -1.2,
            drift_nt: [3.0, -2.0],
            sets_per_night: 2,
            flag_every: 37,
            seed: 2026,
        }
    }
}

/// The true baselines of the simulated year at a day (fraction of the year 0..1).
pub fn true_baseline(spec: &YearSpec, fraction: f64) -> [f64; 3] {
    let season = (2.0 * std::f64::consts::PI * fraction).sin();
    let second = match spec.orientation {
        VarOrientation::Hez => (0.02f64 / 60.0).to_radians(),
        VarOrientation::Xyz => 0.2,
    };
    [
        spec.baseline[0] + spec.drift_nt[0] * fraction + 0.4 * season,
        spec.baseline[1] + second * season,
        spec.baseline[2] + spec.drift_nt[1] * fraction - 0.3 * season,
    ]
}

/// Standard normal deviates from the project's one generator, one per call.
struct Noise(SplitMix64);

impl Noise {
    fn normal(&mut self) -> f64 {
        self.0.normal_pair().0
    }
}

const POSITIONS: [(&str, f64, f64); 8] = [
    ("D1", 1.5, 0.0),
    ("D2", 4.6, 0.0),
    ("D3", 4.6, std::f64::consts::PI),
    ("D4", 1.5, std::f64::consts::PI),
    ("I1", 0.0, 0.45),
    ("I2", 0.0, 3.59),
    ("I3", 3.1, -0.45),
    ("I4", 3.1, 2.69),
];

fn night(spec: &YearSpec, day: u32, noise: &mut Noise) -> (NewObservation, CompletedObservation) {
    let start = night_start(spec, day);
    let flagged = is_flagged(spec, day);
    let days = f64::from(diflux_formats::blv::days_in_year(spec.year));
    let truth = true_baseline(spec, f64::from(day) / days);
    let sets = (0..spec.sets_per_night)
        .map(|s| {
            let t0 = start + SignedDuration::from_mins(6 * i64::from(s));
            one_set(spec, s, t0, truth, flagged, noise)
        })
        .collect();
    let n = spec.sets_per_night;
    let obs = NewObservation {
        scheduled_at: Some(start),
        trigger: Trigger::Schedule,
        attempt: 1,
        started_at: start,
        station: spec.station.clone(),
        config_text: "[station]\niaga = \"TST\"\n".into(),
        software_version: env!("CARGO_PKG_VERSION").into(),
    };
    let done = CompletedObservation {
        ended_at: start + SignedDuration::from_mins(6 * i64::from(n)),
        instrument_time_s: 330.0 * f64::from(n),
        moves: 12 * n,
        plan: plan(n),
        sets,
    };
    (obs, done)
}

/// The plan of a night of `sets` sets at the fixed positions.
fn plan(sets: u32) -> Plan {
    Plan {
        basis: PlanBasis::LastBaseline,
        predicted_d_rad: 0.0,
        predicted_i_rad: 1.12,
        sets,
        readings_per_position: 1,
        positions: (0..sets)
            .flat_map(|s| {
                POSITIONS.iter().map(move |(p, phi, beta)| PlannedPosition {
                    set_index: s,
                    position: (*p).into(),
                    phi_rad: *phi,
                    beta_rad: *beta,
                })
            })
            .collect(),
    }
}

/// One set starting at `t0`: the observed baselines scatter about `truth` (an outlier when
/// the night is `flagged`), and the readings are consistent with them.
fn one_set(
    spec: &YearSpec,
    set_index: u32,
    t0: Timestamp,
    truth: [f64; 3],
    flagged: bool,
    noise: &mut Noise,
) -> SetRecord {
    let second_noise = match spec.orientation {
        VarOrientation::Hez => (0.05f64 / 60.0).to_radians(),
        VarOrientation::Xyz => 0.3,
    };
    let mut b = [
        truth[0] + 0.3 * noise.normal(),
        truth[1] + second_noise * noise.normal(),
        truth[2] + 0.3 * noise.normal(),
    ];
    if flagged {
        b[0] += 8.0;
    }
    let f0 = spec.scalar_baseline_nt + 0.1 * noise.normal();
    let model_orientation = match spec.orientation {
        VarOrientation::Hez => Orientation::Hez,
        VarOrientation::Xyz => Orientation::Xyz,
    };
    let baseline = Baseline::from_params(model_orientation, b);
    let readings: Vec<Reading> = POSITIONS
        .iter()
        .enumerate()
        .map(|(k, position)| {
            let t = t0 + SignedDuration::from_secs(30 * k as i64);
            one_reading(spec, position, t, &baseline, f0, noise)
        })
        .collect();
    let observed = SetObserved {
        t0,
        field: Field::from_vector(&baseline.field_vector([30.0, -5.0, 39.0])),
        baselines: b,
        scalar_baseline_nt: f0,
        health: [
            2.4 + 0.2 * noise.normal(),
            -4.1 + 0.2 * noise.normal(),
            6.3 + 0.3 * noise.normal(),
        ],
        flagged,
    };
    SetRecord {
        set_index,
        started_at: readings[0].started_at,
        ended_at: readings[7].ended_at,
        results: vec![
            set_result(spec, &observed, "exact", 0.0),
            set_result(spec, &observed, "first-order", 0.05),
        ],
        readings,
    }
}

/// One reading at a position, taken at `t`, whose variometer and scalar values agree with
/// `baseline` and the scalar baseline `f0`.
fn one_reading(
    spec: &YearSpec,
    &(name, phi, beta): &(&str, f64, f64),
    t: Timestamp,
    baseline: &Baseline,
    f0: f64,
    noise: &mut Noise,
) -> Reading {
    let var = [
        30.0 + 2.0 * noise.normal(),
        -5.0 + 2.0 * noise.normal(),
        39.0 + 1.0 * noise.normal(),
    ];
    let f_vec = baseline.field_vector(var).norm();
    Reading {
        position: name.into(),
        kind: if name.starts_with('D') {
            ReadingKind::Declination
        } else {
            ReadingKind::Inclination
        },
        started_at: t,
        ended_at: t + SignedDuration::from_secs(2),
        phi_rad: phi + 1e-4 * noise.normal(),
        beta_rad: beta + 1e-4 * noise.normal(),
        fluxgate: Some(FluxgateStats {
            mean_nt: 2.0 + 0.5 * noise.normal(),
            std_nt: 0.05,
            n: 20,
        }),
        dip_along_rad: Some(1.9e-3),
        dip_across_rad: Some(-2.5e-3),
        inclinometer_reads: Some(4),
        tilt_rad: Some((1.8e-5, -2.6e-5)),
        variometer: Some(VariometerSample {
            orientation: spec.orientation,
            h_x_nt: var[0],
            e_y_nt: var[1],
            z_nt: var[2],
        }),
        scalar_f_nt: Some(f_vec - f0),
        repointed: false,
        detail: None,
    }
}

/// What a set observed, from which each method's result is written.
struct SetObserved {
    t0: Timestamp,
    field: Field,
    baselines: [f64; 3],
    scalar_baseline_nt: f64,
    /// S0, δ·H and ε·Z (nT).
    health: [f64; 3],
    flagged: bool,
}

/// The result of `method` for a set, its baselines offset by `extra` nT so that the methods
/// differ a little, as they do in real reductions.
fn set_result(spec: &YearSpec, set: &SetObserved, method: &str, extra: f64) -> SetResult {
    let (b, field, health) = (set.baselines, &set.field, set.health);
    SetResult {
        method: method.into(),
        algorithm_version: "diflux-model 0.1.0".into(),
        computed_at: set.t0 + SignedDuration::from_mins(5),
        reference_time: set.t0 + SignedDuration::from_secs(105),
        d_rad: field.declination,
        i_rad: field.inclination,
        f_nt: field.intensity,
        h_nt: field.horizontal(),
        z_nt: field.vertical(),
        baselines: match spec.orientation {
            VarOrientation::Hez => Baselines::Hez {
                h_nt: b[0] + extra,
                d_rad: b[1],
                z_nt: b[2] - extra,
            },
            VarOrientation::Xyz => Baselines::Xyz {
                x_nt: b[0] + extra,
                y_nt: b[1],
                z_nt: b[2] - extra,
            },
        },
        baseline_f_nt: Some(set.scalar_baseline_nt),
        s0_nt: Some(health[0]),
        delta_h_nt: Some(health[1]),
        epsilon_z_nt: Some(health[2]),
        s0_d_nt: Some(2.4),
        s0_i_nt: Some(2.5),
        epsilon_z_d_nt: Some(6.2),
        epsilon_z_i_nt: Some(6.4),
        residual_rms_nt: Some(if set.flagged { 2.5 } else { 0.2 }),
        tilt_rad: Some((1.8e-5, -2.6e-5)),
        sigma_d_rad: Some(2e-6),
        sigma_i_rad: Some(1.5e-6),
        sigma_s0_nt: Some(0.1),
        sigma_delta_h_nt: Some(0.15),
        sigma_epsilon_z_nt: Some(0.2),
        fluxgate_scale: Some(1.002),
        sigma_fluxgate_scale: Some(1e-4),
        flags: if set.flagged && method == "exact" {
            vec![QualityFlag {
                code: "residual_rms".into(),
                severity: Severity::Bad,
                message: "fluxgate residual RMS 2.50 nT exceeds 1.00 nT".into(),
                value: Some(2.5),
                limit: Some(1.0),
            }]
        } else {
            Vec::new()
        },
    }
}

/// Writes one complete observation per night of the year (nights `days`, 0-based day index)
/// into `store`; returns the number of sets written.
pub async fn write_year(
    store: &Store,
    spec: &YearSpec,
    days: std::ops::Range<u32>,
) -> Result<usize, ReportError> {
    let mut noise = Noise(SplitMix64::new(spec.seed));
    let mut sets = 0;
    for day in days {
        let (obs, done) = night(spec, day, &mut noise);
        let id = store.begin_observation(&obs).await?;
        sets += done.sets.len();
        store.finish_observation(id, &done).await?;
    }
    Ok(sets)
}

/// Whether the simulated night `day` (0-based) is flagged bad.
pub fn is_flagged(spec: &YearSpec, day: u32) -> bool {
    spec.flag_every > 0 && day % spec.flag_every == spec.flag_every / 2
}

/// Instant of the first set of night `day` (0-based).
pub fn night_start(spec: &YearSpec, day: u32) -> Timestamp {
    crate::data::midnight(jiff::civil::date(spec.year, 1, 1))
        + SignedDuration::from_hours(i64::from(day) * 24 + 1)
}
