//! A recorded observation without an instrument: one set of the model's synthetic readings,
//! laid out as the runner records them (raw circle, inclinometer dips, scalar at its own pier).

use diflux_config::Config;
use diflux_model::Baseline;
use diflux_model::Position;
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_tau};
use diflux_model::instrument::inclinometer_dips;
use diflux_model::paper::{SplitMix64, random_errors};
use diflux_model::synthetic::{synthetic_set_with_variometer, with_scale};
use diflux_sequencer::{MarkScan, Measurement, Observation, PositionReading, SetRecord};

/// Raw circle + this = true azimuth.
pub const CIRCLE_OFFSET: f64 = 123.4567 * DEG;
/// Time of the set's first reading (Unix seconds).
pub const T0: f64 = 1_796_000_000.0;

/// The baseline the synthetic set is made with.
pub fn baseline() -> Baseline {
    Baseline::Hez {
        n0: 27_100.0,
        d0: -4.9 * DEG,
        z0: 41_800.0,
    }
}

/// The variometer record (h, e, z) at Unix time `t`.
pub fn variometer(t: f64) -> [f64; 3] {
    [3.0 * ((t - T0) / 300.0).sin(), 1.5, -2.0 + 0.001 * (t - T0)]
}

/// Scale value of the synthetic probe.
pub const FLUXGATE_SCALE: f64 = 1.002;

/// One complete set of [`baseline`] as recorded with `config`'s mark azimuth and pier
/// difference, with a tilted vertical axis, inclinometer zero offsets, a probe of scale
/// [`FLUXGATE_SCALE`] and scale readings 30′ from D1 and I1, 8 s after them.
pub fn observation(config: &Config) -> Observation {
    let mark_azimuth = config.mark.azimuth_deg * DEG;
    let mut errors = random_errors(&mut SplitMix64::new(9), 10.0 * ARCMIN);
    let tilt = (25.0 * ARCSEC, -40.0 * ARCSEC);
    errors.tilt = [tilt; 8];
    let set = synthetic_set_with_variometer(&baseline(), variometer, &errors, T0, 40.0, 1);
    let set = with_scale(
        set,
        FLUXGATE_SCALE,
        &[
            (Position::D1, 30.0 * ARCMIN),
            (Position::I1, -30.0 * ARCMIN),
        ],
        8.0,
        &errors,
        &baseline(),
        variometer,
    );
    let mut all: Vec<(&diflux_model::Reading, bool)> = set
        .readings
        .iter()
        .map(|r| (r, false))
        .chain(set.scale_readings.iter().map(|r| (r, true)))
        .collect();
    all.sort_by(|a, b| a.0.time.total_cmp(&b.0.time));
    let readings = all
        .into_iter()
        .map(|(r, scale)| {
            let (along, across) = inclinometer_dips(r.pose.phi, tilt.0, tilt.1);
            PositionReading {
                position: r.position.unwrap(),
                moves: 1,
                scale,
                measurement: Measurement {
                    time: r.time,
                    duration_s: 1.0,
                    phi: wrap_tau(r.pose.phi - CIRCLE_OFFSET),
                    beta: r.pose.beta,
                    s_nt: r.s_nt,
                    s_std_nt: 0.1,
                    samples: 10,
                    saturated: false,
                    dip_along: along + 5.0 * ARCSEC,
                    dip_across: across - 3.0 * ARCSEC,
                    dip_reads: 1,
                    scalar_nt: r.scalar_nt.map(|f| f - config.pier.delta_f_nt),
                },
            }
        })
        .collect();
    let up = wrap_tau(mark_azimuth - CIRCLE_OFFSET);
    let down = wrap_tau(up + std::f64::consts::PI);
    Observation {
        mark_upright: MarkScan {
            times: (T0 - 100.0, T0 - 90.0),
            points: vec![(up, 0.0, 0.9)],
            peak_circle: up,
        },
        mark_inverted: MarkScan {
            times: (T0 - 80.0, T0 - 70.0),
            points: vec![(down, std::f64::consts::PI, 0.9)],
            peak_circle: down,
        },
        circle_offset: CIRCLE_OFFSET,
        sets: vec![SetRecord { readings }],
        moves: 10,
        rejected_readings: 0,
    }
}
