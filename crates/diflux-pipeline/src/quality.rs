//! Quality checks of one reduced set: a set that fails one is stored flagged, never silently
//! as good.

use diflux_model::angles::ARCSEC;
use diflux_model::{Baseline, Reduction};
use diflux_store::Severity;

/// Limits of the quality checks (the configuration's `[quality]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualityLimits {
    /// Largest fluxgate residual RMS of the exact fit (nT).
    pub max_residual_rms_nt: f64,
    /// Largest difference between the D half's and the I half's S0 (nT).
    pub max_offset_difference_nt: f64,
    /// Largest difference between the D half's and the I half's ε·Z (nT).
    pub max_epsilon_z_difference_nt: f64,
    /// Largest departure of a field baseline from the median of recent nights (nT; D0 is
    /// compared as D0·H).
    pub max_baseline_jump_nt: f64,
    /// Largest disagreement of the set's scale readings about the fluxgate scale value, and
    /// of the set's measured scale value with the median of recent sets'.
    pub max_scale_difference: f64,
}

impl From<&diflux_config::Quality> for QualityLimits {
    fn from(q: &diflux_config::Quality) -> Self {
        Self {
            max_residual_rms_nt: q.max_residual_rms_nt,
            max_offset_difference_nt: q.max_offset_difference_nt,
            max_epsilon_z_difference_nt: q.max_epsilon_z_difference_nt,
            max_baseline_jump_nt: q.max_baseline_jump_nt,
            max_scale_difference: q.max_scale_difference,
        }
    }
}

/// The defaults of the `[quality]` keys, so that code without a configuration (manual imports,
/// evaluations) judges sets as the daemon does by default.
impl Default for QualityLimits {
    fn default() -> Self {
        Self::from(&diflux_config::Quality::default())
    }
}

/// What a new set is compared with from one earlier set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarlierSet {
    /// Its exact reduction's baselines.
    pub baseline: Baseline,
    /// The fluxgate scale value its scale readings measured (`None` where it used the
    /// configured one).
    pub fluxgate_scale: Option<f64>,
    /// When its observation started (Unix seconds).
    pub observed_at: f64,
}

/// Fewest earlier sets a median of them is trusted from.
const MIN_EARLIER_SETS: usize = 3;

/// One failed check.
#[derive(Debug, Clone, PartialEq)]
pub struct Flag {
    /// Short machine name, e.g. `residual_rms`.
    pub code: &'static str,
    /// Bad (left out of the adopted baselines and exports) or a warning.
    pub severity: Severity,
    /// What was found, for people.
    pub message: String,
}

/// Checks a reduced set against the limits and the recent nights' sets (newest last).
pub fn check(r: &Reduction, recent: &[EarlierSet], limits: &QualityLimits) -> Vec<Flag> {
    let mut flags = Vec::new();
    if let Some(rms) = r.residual_rms_nt
        && rms > limits.max_residual_rms_nt
    {
        flags.push(Flag {
            code: "residual_rms",
            severity: Severity::Bad,
            message: format!(
                "fluxgate residual RMS {rms:.2} nT exceeds {:.2} nT",
                limits.max_residual_rms_nt
            ),
        });
    }
    let ds0 = r.d_half.sensor_offset_nt - r.i_half.sensor_offset_nt;
    if ds0.is_nan() || ds0.abs() > limits.max_offset_difference_nt {
        flags.push(Flag {
            code: "offset_halves",
            severity: Severity::Bad,
            message: format!(
                "S0 of the D half ({:.2} nT) and of the I half ({:.2} nT) differ by {:.2} nT (limit {:.2})",
                r.d_half.sensor_offset_nt, r.i_half.sensor_offset_nt, ds0.abs(), limits.max_offset_difference_nt
            ),
        });
    }
    if let Some(spread) = r.fluxgate_scale.spread
        && (spread.is_nan() || spread > limits.max_scale_difference)
    {
        flags.push(Flag {
            code: "scale_readings",
            severity: Severity::Bad,
            message: format!(
                "the {} scale readings give scale values {spread:.5} apart (limit {:.5}): one of them was disturbed",
                r.fluxgate_scale.readings, limits.max_scale_difference
            ),
        });
    }
    let dez = r.d_half.epsilon_z_nt - r.i_half.epsilon_z_nt;
    if dez.is_nan() || dez.abs() > limits.max_epsilon_z_difference_nt {
        flags.push(Flag {
            code: "epsilon_z_halves",
            severity: Severity::Bad,
            message: format!(
                "ε·Z of the D half ({:.2} nT) and of the I half ({:.2} nT) differ by {:.2} nT (limit {:.2})",
                r.d_half.epsilon_z_nt, r.i_half.epsilon_z_nt, dez.abs(), limits.max_epsilon_z_difference_nt
            ),
        });
    }
    if let Some(b) = r.baseline {
        let comparable: Vec<[f64; 3]> = recent
            .iter()
            .map(|x| x.baseline)
            .filter(|x| x.orientation() == b.orientation())
            .map(|x| x.params())
            .collect();
        if comparable.len() >= MIN_EARLIER_SETS {
            let h = r.field.horizontal();
            let names = match b {
                Baseline::Hez { .. } => ["N0", "D0", "Z0"],
                Baseline::Xyz { .. } => ["X0", "Y0", "Z0"],
            };
            let p = b.params();
            for k in 0..3 {
                let median = median(comparable.iter().map(|c| c[k]).collect());
                let is_angle = matches!(b, Baseline::Hez { .. }) && k == 1;
                let jump_nt = if is_angle {
                    (p[k] - median) * h
                } else {
                    p[k] - median
                };
                if jump_nt.abs() > limits.max_baseline_jump_nt {
                    let shown = if is_angle {
                        format!("{:.1}″", (p[k] - median) / ARCSEC)
                    } else {
                        format!("{:.2} nT", p[k] - median)
                    };
                    flags.push(Flag {
                        code: "baseline_jump",
                        severity: Severity::Warning,
                        message: format!(
                            "{} is {shown} from the median of the last {} nights ({:.2} nT equivalent, limit {:.2} nT)",
                            names[k],
                            comparable.len(),
                            jump_nt.abs(),
                            limits.max_baseline_jump_nt
                        ),
                    });
                }
            }
        }
    }
    // A scale value measured by a single scale reading (its other one left the linear range)
    // has nothing in the set to disagree with; a disturbed pair may agree. The fluxgate
    // electronics' scale value moves far less than the limit from night to night.
    let measured: Vec<f64> = recent.iter().filter_map(|x| x.fluxgate_scale).collect();
    if r.fluxgate_scale.readings > 0 && measured.len() >= MIN_EARLIER_SETS {
        let count = measured.len();
        let departure = r.fluxgate_scale.value - median(measured);
        if departure.is_nan() || departure.abs() > limits.max_scale_difference {
            flags.push(Flag {
                code: "scale_jump",
                severity: Severity::Warning,
                message: format!(
                    "fluxgate scale value {:.5} (from {} scale reading(s)) is {departure:+.5} from the median of the last {} measured sets (limit {:.5})",
                    r.fluxgate_scale.value,
                    r.fluxgate_scale.readings,
                    count,
                    limits.max_scale_difference
                ),
            });
        }
    }
    flags
}

/// The median of `values` (the upper of the middle two for an even count).
pub(crate) fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_model::angles::{ARCMIN, DEG};
    use diflux_model::paper::{SplitMix64, random_errors};
    use diflux_model::synthetic::synthetic_set_with_variometer;
    use diflux_model::{InstrumentErrors, Method, ReadingSet, reduce};

    fn reduced(b: &Baseline) -> Reduction {
        let mut errors = random_errors(&mut SplitMix64::new(1), 10.0 * ARCMIN);
        errors.instrument = InstrumentErrors::collimation(1.0 * ARCMIN, 2.0 * ARCMIN, 10.0);
        let set =
            synthetic_set_with_variometer(b, |t| [0.001 * t, 0.0, 0.0], &errors, 0.0, 30.0, 1);
        reduce(&set, Method::Exact).unwrap()
    }

    fn hez(d0_deg: f64) -> Baseline {
        Baseline::Hez {
            n0: 20_000.0,
            d0: d0_deg * DEG,
            z0: 45_000.0,
        }
    }

    /// Three earlier sets with these baselines and (measured) fluxgate scale values.
    fn earlier(b: Baseline, fluxgate_scale: Option<f64>) -> [EarlierSet; 3] {
        [EarlierSet {
            baseline: b,
            fluxgate_scale,
            observed_at: 0.0,
        }; 3]
    }

    /// A set of baseline `b` whose fluxgate has scale value 1.002, with a scale reading at
    /// each of `positions` 30′ from it.
    fn with_scale_readings(b: &Baseline, positions: &[diflux_model::Position]) -> ReadingSet {
        let variometer = |t: f64| [0.001 * t, 0.0, 0.0];
        let errors = random_errors(&mut SplitMix64::new(2), 10.0 * ARCMIN);
        let set = synthetic_set_with_variometer(b, variometer, &errors, 0.0, 30.0, 1);
        let offsets: Vec<_> = positions
            .iter()
            .zip([30.0 * ARCMIN, -30.0 * ARCMIN])
            .map(|(p, offset)| (*p, offset))
            .collect();
        diflux_model::synthetic::with_scale(set, 1.002, &offsets, 8.0, &errors, b, variometer)
    }

    fn codes(set: &ReadingSet, recent: &[EarlierSet]) -> Vec<&'static str> {
        let r = reduce(set, Method::Exact).unwrap();
        check(&r, recent, &QualityLimits::default())
            .iter()
            .map(|f| f.code)
            .collect()
    }

    #[test]
    fn a_consistent_set_passes() {
        let r = reduced(&hez(-3.0));
        assert_eq!(
            check(&r, &earlier(hez(-3.0), None), &QualityLimits::default()),
            vec![]
        );
    }

    #[test]
    fn a_baseline_jump_and_disagreeing_halves_are_flagged() {
        let mut r = reduced(&hez(-3.0));
        let recent = earlier(hez(-3.02), None);
        let flags = check(&r, &recent, &QualityLimits::default());
        assert_eq!(flags.len(), 1, "{flags:?}");
        assert_eq!(flags[0].code, "baseline_jump");
        assert!(
            flags[0].message.starts_with("D0 is 72.0″"),
            "{}",
            flags[0].message
        );

        r.i_half.sensor_offset_nt += 5.0;
        r.residual_rms_nt = Some(2.5);
        let codes: Vec<&str> = check(&r, &[], &QualityLimits::default())
            .iter()
            .map(|f| f.code)
            .collect();
        assert_eq!(codes, ["residual_rms", "offset_halves"]);
    }

    #[test]
    fn scale_readings_that_disagree_are_flagged() {
        use diflux_model::Position::{D1, I1};
        let set = with_scale_readings(&hez(-3.0), &[D1, I1]);
        assert_eq!(codes(&set, &[]), Vec::<&str>::new());
        // Half a nT of disturbance on the D scale reading: 0.2 % of its 240 nT change.
        let mut disturbed = set;
        disturbed.scale_readings[0].s_nt += 0.5;
        assert_eq!(codes(&disturbed, &[]), ["scale_readings"]);
    }

    #[test]
    fn a_single_scale_reading_is_checked_against_earlier_sets() {
        let b = hez(-3.0);
        let single = with_scale_readings(&b, &[diflux_model::Position::D1]);
        assert_eq!(
            reduce(&single, Method::Exact)
                .unwrap()
                .fluxgate_scale
                .readings,
            1
        );
        // Earlier sets that measured the same electronics' 1.002 agree; ones that assumed a
        // value say nothing about it.
        assert_eq!(codes(&single, &earlier(b, Some(1.002))), Vec::<&str>::new());
        assert_eq!(codes(&single, &earlier(b, None)), Vec::<&str>::new());
        // Its half nT of disturbance (0.2 % of the reading's 240 nT change) has no second
        // reading to disagree with, but the earlier sets show it.
        let mut disturbed = single;
        disturbed.scale_readings[0].s_nt += 0.5;
        assert_eq!(codes(&disturbed, &[]), Vec::<&str>::new());
        let r = reduce(&disturbed, Method::Exact).unwrap();
        let flags = check(&r, &earlier(b, Some(1.002)), &QualityLimits::default());
        assert_eq!(flags.len(), 1, "{flags:?}");
        assert_eq!(
            (flags[0].code, flags[0].severity),
            ("scale_jump", Severity::Warning)
        );
        assert!(
            flags[0]
                .message
                .contains("(from 1 scale reading(s)) is -0.00168 from the median of the last 3"),
            "{}",
            flags[0].message
        );
        // Two earlier sets are too few for a median.
        assert_eq!(
            codes(&disturbed, &earlier(b, Some(1.002))[..2]),
            Vec::<&str>::new()
        );
    }
}
