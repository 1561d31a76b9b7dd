//! From a recorded observation to stored results: each set completed with the variometer and
//! scalar values at its readings' own times, reduced by both methods, judged, and laid out as
//! the store's records.

use crate::quality::{self, EarlierSet, Flag, QualityLimits};
use diflux_config::{Config, Orientation as ConfigOrientation};
use diflux_model::time::{timestamp, unix_seconds};
use diflux_model::{Baseline, Limits, Method, Orientation, ReduceError, Reduction, reduce};
use diflux_sequencer::{InputError, InputOptions, MarkScan, Observation, SetRecord, reading_set};
use diflux_store as store;
use jiff::Timestamp;

/// Version of the reduction recorded with every result, so that `reprocess` can tell old
/// results from new.
pub const ALGORITHM_VERSION: &str = concat!("diflux-model ", env!("CARGO_PKG_VERSION"));

/// How an observation's sets are reduced and judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReduceSettings {
    /// Variometer orientation.
    pub orientation: Orientation,
    /// F(DI pier) − F(scalar pier), nT.
    pub delta_f_nt: f64,
    /// When the reduction refuses a set.
    pub limits: Limits,
    /// Quality checks.
    pub quality: QualityLimits,
    /// The fluxgate's scale value assumed for sets without scale readings.
    pub fluxgate_scale: f64,
}

/// How a configuration has the sets of its observations reduced and judged.
pub fn reduce_settings(config: &Config) -> ReduceSettings {
    ReduceSettings {
        orientation: variometer_orientation(config),
        delta_f_nt: config.pier.delta_f_nt,
        limits: Limits::default(),
        quality: QualityLimits::from(&config.quality),
        fluxgate_scale: config.instrument.fluxgate_scale,
    }
}

/// The orientation of the variometer that `config` names.
pub fn variometer_orientation(config: &Config) -> Orientation {
    match config.variometer.orientation {
        ConfigOrientation::Hez => Orientation::Hez,
        ConfigOrientation::Xyz => Orientation::Xyz,
    }
}

/// One set after reduction.
#[derive(Debug, Clone)]
pub struct ReducedSet {
    /// The set as recorded.
    pub record: SetRecord,
    /// The tilt (A, B) fitted from the inclinometer, radians, when it could be.
    pub tilt: Option<(f64, f64)>,
    /// The variometer values used, one per recorded reading in the record's order.
    pub variometer: Vec<Option<[f64; 3]>>,
    /// The exact reduction, or why the set could not be completed or reduced.
    pub exact: Result<Reduction, SetError>,
    /// The first-order reduction, for comparison.
    pub first_order: Result<Reduction, SetError>,
    /// Quality flags of the exact result.
    pub flags: Vec<Flag>,
}

/// Why a set has no result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetError {
    /// The set could not be completed (variometer, tilt).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The reduction refused it.
    #[error(transparent)]
    Reduce(#[from] ReduceError),
}

/// Reduces every set of `observation`. `variometer(t)` gives the components at Unix time t;
/// `recent` are the last nights' sets (newest last) for the agreement checks.
pub fn reduce_observation(
    observation: &Observation,
    settings: &ReduceSettings,
    variometer: &dyn Fn(f64) -> Option<[f64; 3]>,
    recent: &[EarlierSet],
) -> Vec<ReducedSet> {
    let options = InputOptions {
        circle_offset: observation.circle_offset,
        orientation: Some(settings.orientation),
        delta_f_nt: settings.delta_f_nt,
        limits: settings.limits,
        fluxgate_scale: settings.fluxgate_scale,
    };
    observation
        .sets
        .iter()
        .map(|record| {
            let input = reading_set(record, &options, variometer);
            let tilt = input
                .as_ref()
                .ok()
                .and_then(|set| set.readings.first())
                .map(|r| (r.pose.tilt_a, r.pose.tilt_b));
            // One value per recorded reading, in the record's order (scale readings included),
            // as the store keeps them beside the raw readings.
            let var = record
                .readings
                .iter()
                .map(|r| variometer(r.measurement.time))
                .collect();
            let run = |method| -> Result<Reduction, SetError> {
                let set = input.clone()?;
                Ok(reduce(&set, method)?)
            };
            let exact = run(Method::Exact);
            let first_order = run(Method::FirstOrder);
            let flags = match &exact {
                Ok(r) => quality::check(r, recent, &settings.quality),
                Err(_) => Vec::new(),
            };
            ReducedSet {
                record: record.clone(),
                tilt,
                variometer: var,
                exact,
                first_order,
                flags,
            }
        })
        .collect()
}

/// Sets every reading's scalar F to `scalar(t)` at the reading's own time (replacing what the
/// runner recorded). The first reading without one is an error naming its set and position,
/// after `scalar`'s own reason: no set is reduced with F from another source or none.
pub fn scalar_from(
    observation: &mut Observation,
    scalar: &mut dyn FnMut(f64) -> Result<f64, String>,
) -> Result<(), String> {
    for (k, set) in observation.sets.iter_mut().enumerate() {
        for r in &mut set.readings {
            let f = scalar(r.measurement.time)
                .map_err(|e| format!("{e} (set {}, reading {})", k + 1, r.position))?;
            r.measurement.scalar_nt = Some(f);
        }
    }
    Ok(())
}

/// How far back the agreement check looks for earlier baselines.
pub const RECENT_DAYS: i64 = diflux_config::RECENT_DAYS;

/// A fluxgate scale value that recent scale readings measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecentScale {
    /// The median of the measured values.
    pub value: f64,
    /// How many sets measured one.
    pub sets: usize,
}

/// The median scale value of the `recent` sets that measured one within `days` before `now`
/// (Unix seconds); `None` when none did, and the next observation must measure it.
pub fn recent_scale(recent: &[EarlierSet], now: f64, days: f64) -> Option<RecentScale> {
    let measured: Vec<f64> = recent
        .iter()
        .filter(|s| s.observed_at <= now && now - s.observed_at <= days * 86_400.0)
        .filter_map(|s| s.fluxgate_scale)
        .collect();
    (!measured.is_empty()).then(|| RecentScale {
        sets: measured.len(),
        value: quality::median(measured),
    })
}

/// The exact results of the complete observations' sets in the [`RECENT_DAYS`] before
/// `until`, oldest first: what a new set is compared with.
pub async fn recent_sets(
    store: &store::Store,
    until: Timestamp,
) -> Result<Vec<EarlierSet>, store::StoreError> {
    let from = until - jiff::SignedDuration::from_hours(RECENT_DAYS * 24);
    let mut out = Vec::new();
    for obs in store.observations_between(from, until).await? {
        if obs.status != store::Status::Complete {
            continue;
        }
        for set in store.sets(obs.id).await? {
            if let Some(r) = set
                .results
                .iter()
                .rev()
                .find(|r| r.result.method == "exact")
            {
                let baseline = match r.result.baselines {
                    store::Baselines::Hez { h_nt, d_rad, z_nt } => Baseline::Hez {
                        n0: h_nt,
                        d0: d_rad,
                        z0: z_nt,
                    },
                    store::Baselines::Xyz { x_nt, y_nt, z_nt } => Baseline::Xyz {
                        x0: x_nt,
                        y0: y_nt,
                        z0: z_nt,
                    },
                };
                // Only a measured scale value (it has an uncertainty) says what the
                // electronics did; an assumed one is the configuration's.
                let fluxgate_scale = r
                    .result
                    .fluxgate_scale
                    .filter(|_| r.result.sigma_fluxgate_scale.is_some());
                out.push(EarlierSet {
                    baseline,
                    fluxgate_scale,
                    observed_at: unix_seconds(obs.started_at),
                });
            }
        }
    }
    Ok(out)
}

/// INTERMAGNET's scalar baseline of a result: F at the DI pier from the reduction minus the
/// scalar magnetometer's own reading nearest the reference time, from `(time, F)` readings.
pub fn scalar_baseline(r: &Reduction, scalar: impl Iterator<Item = (f64, f64)>) -> Option<f64> {
    scalar
        .min_by(|a, b| {
            (a.0 - r.reference_time)
                .abs()
                .total_cmp(&(b.0 - r.reference_time).abs())
        })
        .map(|(_, f)| r.field.intensity - f)
}

fn store_orientation(o: Orientation) -> store::VarOrientation {
    match o {
        Orientation::Hez => store::VarOrientation::Hez,
        Orientation::Xyz => store::VarOrientation::Xyz,
    }
}

/// The store's result row for a reduction.
pub fn result_row(
    r: &Reduction,
    flags: &[Flag],
    tilt: Option<(f64, f64)>,
    computed_at: Timestamp,
) -> store::SetResult {
    let baselines = match r.baseline {
        Some(Baseline::Hez { n0, d0, z0 }) => store::Baselines::Hez {
            h_nt: n0,
            d_rad: d0,
            z_nt: z0,
        },
        Some(Baseline::Xyz { x0, y0, z0 }) => store::Baselines::Xyz {
            x_nt: x0,
            y_nt: y0,
            z_nt: z0,
        },
        None => store::Baselines::Xyz {
            x_nt: f64::NAN,
            y_nt: f64::NAN,
            z_nt: f64::NAN,
        },
    };
    let u = r.uncertainty;
    store::SetResult {
        method: match r.method {
            Method::Exact => "exact".into(),
            Method::FirstOrder => "first-order".into(),
        },
        algorithm_version: ALGORITHM_VERSION.into(),
        computed_at,
        reference_time: timestamp(r.reference_time),
        d_rad: r.field.declination,
        i_rad: r.field.inclination,
        f_nt: r.field.intensity,
        h_nt: r.field.horizontal(),
        z_nt: r.field.vertical(),
        baselines,
        baseline_f_nt: None,
        s0_nt: Some(r.sensor_offset_nt),
        delta_h_nt: Some(r.delta_h_nt),
        epsilon_z_nt: Some(r.epsilon_z_nt),
        s0_d_nt: Some(r.d_half.sensor_offset_nt),
        s0_i_nt: Some(r.i_half.sensor_offset_nt),
        epsilon_z_d_nt: Some(r.d_half.epsilon_z_nt),
        epsilon_z_i_nt: Some(r.i_half.epsilon_z_nt),
        residual_rms_nt: r.residual_rms_nt,
        tilt_rad: tilt,
        sigma_d_rad: u.map(|u| u.declination),
        sigma_i_rad: u.map(|u| u.inclination),
        sigma_s0_nt: u.map(|u| u.sensor_offset_nt),
        sigma_delta_h_nt: u.map(|u| u.delta_h_nt),
        sigma_epsilon_z_nt: u.map(|u| u.epsilon_z_nt),
        fluxgate_scale: Some(r.fluxgate_scale.value),
        sigma_fluxgate_scale: u
            .filter(|_| r.fluxgate_scale.readings > 0)
            .map(|u| u.fluxgate_scale),
        flags: flags
            .iter()
            .map(|f| store::QualityFlag {
                code: f.code.to_string(),
                severity: f.severity,
                message: f.message.clone(),
                value: None,
                limit: None,
            })
            .collect(),
    }
}

fn mark_reading(name: &str, scan: &MarkScan) -> store::Reading {
    let detail = serde_json::json!({
        "scan": scan.points.iter().map(|p| [p.0, p.1, p.2]).collect::<Vec<_>>(),
        "peak_circle_rad": scan.peak_circle,
    });
    store::Reading {
        position: name.into(),
        kind: store::ReadingKind::Mark,
        started_at: timestamp(scan.times.0),
        ended_at: timestamp(scan.times.1),
        phi_rad: scan.peak_circle,
        beta_rad: scan.points.first().map_or(0.0, |p| p.1),
        fluxgate: None,
        dip_along_rad: None,
        dip_across_rad: None,
        inclinometer_reads: None,
        tilt_rad: None,
        variometer: None,
        scalar_f_nt: None,
        repointed: false,
        detail: Some(detail.to_string()),
    }
}

/// Lays out a reduced observation as the store's completed observation. The mark scans go
/// with the first set; a set that could not be reduced is kept with its readings and no result.
pub fn completed_observation(
    observation: &Observation,
    reduced: &[ReducedSet],
    plan: store::Plan,
    settings: &ReduceSettings,
    ended_at: Timestamp,
    instrument_time_s: f64,
) -> store::CompletedObservation {
    let sets = reduced
        .iter()
        .enumerate()
        .map(|(k, set)| {
            let mut readings = Vec::new();
            if k == 0 {
                readings.push(mark_reading("MarkUp", &observation.mark_upright));
                readings.push(mark_reading("MarkDown", &observation.mark_inverted));
            }
            // Every recorded reading is stored, whatever the variometer had for it.
            for (k, r) in set.record.readings.iter().enumerate() {
                let var = set.variometer.get(k).copied().flatten();
                let m = &r.measurement;
                // The reading's averaging interval is centred on its time.
                let half = 0.5 * m.duration_s;
                readings.push(store::Reading {
                    position: r.position.to_string(),
                    kind: match r.position.kind() {
                        _ if r.scale => store::ReadingKind::Scale,
                        diflux_model::Kind::Declination => store::ReadingKind::Declination,
                        diflux_model::Kind::Inclination => store::ReadingKind::Inclination,
                    },
                    started_at: timestamp(m.time - half),
                    ended_at: timestamp(m.time + half),
                    phi_rad: m.phi,
                    beta_rad: m.beta,
                    fluxgate: Some(store::FluxgateStats {
                        mean_nt: m.s_nt,
                        std_nt: m.s_std_nt,
                        n: m.samples,
                    }),
                    dip_along_rad: Some(m.dip_along),
                    dip_across_rad: Some(m.dip_across),
                    inclinometer_reads: Some(m.dip_reads),
                    tilt_rad: set.tilt,
                    variometer: var.map(|v| store::VariometerSample {
                        orientation: store_orientation(settings.orientation),
                        h_x_nt: v[0],
                        e_y_nt: v[1],
                        z_nt: v[2],
                    }),
                    scalar_f_nt: m.scalar_nt,
                    repointed: r.moves > 1,
                    detail: None,
                });
            }
            let row = |r: &Reduction, flags: &[Flag]| {
                let mut row = result_row(r, flags, set.tilt, ended_at);
                row.baseline_f_nt = scalar_baseline(
                    r,
                    set.record
                        .readings
                        .iter()
                        .filter_map(|x| Some((x.measurement.time, x.measurement.scalar_nt?))),
                );
                row
            };
            let mut results = Vec::new();
            if let Ok(r) = &set.exact {
                results.push(row(r, &set.flags));
            }
            if let Ok(r) = &set.first_order {
                results.push(row(r, &[]));
            }
            let times: Vec<f64> = set
                .record
                .readings
                .iter()
                .map(|r| r.measurement.time)
                .collect();
            let first = times.iter().copied().fold(f64::INFINITY, f64::min);
            let last = times.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            store::SetRecord {
                set_index: k as u32,
                started_at: timestamp(if first.is_finite() { first } else { 0.0 }),
                ended_at: timestamp(if last.is_finite() { last } else { 0.0 }),
                readings,
                results,
            }
        })
        .collect();
    store::CompletedObservation {
        ended_at,
        instrument_time_s,
        moves: observation.moves as u32,
        plan,
        sets,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recent_scale_is_the_median_of_the_sets_that_measured_one_within_the_days() {
        let day = 86_400.0;
        let now = 100.0 * day;
        let baseline = Baseline::Hez {
            n0: 0.0,
            d0: 0.0,
            z0: 0.0,
        };
        let set = |days_before: f64, fluxgate_scale| EarlierSet {
            baseline,
            fluxgate_scale,
            observed_at: now - days_before * day,
        };
        let recent = [
            set(9.0, Some(1.0040)),
            set(6.0, Some(1.0021)),
            set(5.0, None),
            set(3.0, Some(1.0019)),
            set(1.0, Some(1.0020)),
            set(-1.0, Some(1.0100)),
        ];
        let known = recent_scale(&recent, now, 7.0).unwrap();
        assert_eq!((known.value, known.sets), (1.0020, 3));
        assert_eq!(
            recent_scale(&recent, now, 0.5),
            None,
            "none measured in half a day"
        );
        assert_eq!(
            recent_scale(&recent[2..3], now, 7.0),
            None,
            "an assumed one counts not"
        );
    }
}
