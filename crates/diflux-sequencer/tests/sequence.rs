//! The sequence against an instrument made of the exact forward model: moves, re-points,
//! mark, aborts, and a reduction that recovers the truth.

use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi};
use diflux_model::instrument::{InstrumentErrors, Pose, inclinometer_dips, sensor_output};
use diflux_model::paper::SplitMix64;
use diflux_model::{Field, Limits, Method, reduce};
use diflux_sequencer::{
    Action, Event, InputOptions, MarkPlan, Measurement, Note, Observation, Plan, Prediction,
    SequenceError, Sequencer, Strategy, reading_set,
};
use std::f64::consts::PI;

/// A model instrument: true field, encoder zero, stop scatter, tilt, collimation, laser mark.
struct ModelInstrument {
    field: Field,
    /// True azimuth = raw circle + this.
    circle_offset: f64,
    mark_azimuth: f64,
    stop_scatter: f64,
    tilt: (f64, f64),
    inclinometer_offsets: (f64, f64),
    errors: InstrumentErrors,
    /// Scale value of the fluxgate's field part.
    scale: f64,
    rng: SplitMix64,
    at: (f64, f64),
    time: f64,
}

impl ModelInstrument {
    fn new(seed: u64) -> Self {
        Self {
            field: Field {
                declination: -5.37 * DEG,
                inclination: 55.2 * DEG,
                intensity: 53_150.0,
            },
            circle_offset: -179.1557 * DEG,
            mark_azimuth: 7.965 * DEG,
            stop_scatter: 10.0 * ARCMIN,
            tilt: (40.0 * ARCSEC, -25.0 * ARCSEC),
            inclinometer_offsets: (12.0 * ARCSEC, -7.0 * ARCSEC),
            errors: InstrumentErrors::collimation(2.0 * ARCMIN, -3.0 * ARCMIN, 14.0),
            scale: 1.0,
            rng: SplitMix64::new(seed),
            at: (0.0, 0.0),
            time: 1_556_748_000.0,
        }
    }

    fn pose(&self) -> Pose {
        Pose {
            phi: self.at.0 + self.circle_offset,
            beta: self.at.1,
            tilt_a: self.tilt.0,
            tilt_b: self.tilt.1,
        }
    }

    fn respond(&mut self, action: &Action) -> Option<Event> {
        match *action {
            Action::Move { phi, beta } => {
                // A long move stops within the band; a short correction much closer.
                let scatter = |from: f64, to: f64| {
                    self.stop_scatter
                        .min(0.05 * wrap_pi(to - from).abs() + 3.0 * ARCSEC)
                };
                let (sp, sb) = (scatter(self.at.0, phi), scatter(self.at.1, beta));
                self.at = (phi + self.rng.symmetric(sp), beta + self.rng.symmetric(sb));
                self.time += 20.0;
                Some(Event::Arrived {
                    phi: self.at.0,
                    beta: self.at.1,
                })
            }
            Action::ReadMark => {
                let los = if wrap_pi(self.at.1 - PI).abs() < 0.5 {
                    self.at.0 + PI
                } else {
                    self.at.0
                };
                let off = wrap_pi(los + self.circle_offset - self.mark_azimuth);
                let level = 1000.0 * (-off * off / (2.0 * (0.05 * DEG).powi(2))).exp();
                Some(Event::MarkSignal {
                    level,
                    time: self.time,
                })
            }
            Action::Measure { .. } => {
                self.time += 10.0;
                let pose = self.pose();
                let (along, across) = inclinometer_dips(pose.phi, self.tilt.0, self.tilt.1);
                Some(Event::Measured(Measurement {
                    time: self.time,
                    duration_s: 10.0,
                    phi: self.at.0,
                    beta: self.at.1,
                    s_nt: self.scale
                        * (sensor_output(&self.field.vector(), &pose, &self.errors)
                            - self.errors.offset_nt)
                        + self.errors.offset_nt,
                    s_std_nt: 0.0,
                    samples: 10,
                    saturated: false,
                    dip_along: along + self.inclinometer_offsets.0,
                    dip_across: across + self.inclinometer_offsets.1,
                    scalar_nt: Some(self.field.intensity),
                }))
            }
            Action::Park { .. } => Some(Event::Parked),
            Action::Finished(_) | Action::Aborted(..) => None,
        }
    }
}

fn plan(strategy: Strategy) -> Plan {
    let mut plan = Plan::with_mark(MarkPlan {
        azimuth: 7.965 * DEG,
        expected_circle: 187.0 * DEG,
        half_width: 0.5 * DEG,
        steps: 41,
        min_signal: 50.0,
    });
    plan.strategy = strategy;
    plan
}

fn prediction() -> Prediction {
    // Last night's values: a few arcminutes off.
    Prediction {
        declination: -5.3 * DEG,
        inclination: 55.25 * DEG,
        intensity: 53_140.0,
    }
}

/// Runs the sequence to its end; returns the last action and the actions taken.
fn run(
    seq: &mut Sequencer,
    inst: &mut ModelInstrument,
    stop_after: Option<usize>,
) -> (Action, Vec<Action>) {
    let mut actions = Vec::new();
    let mut action = seq.next(Event::Start);
    loop {
        actions.push(action.clone());
        if stop_after == Some(actions.len()) {
            action = seq.stop("shutdown requested");
            actions.push(action.clone());
        }
        match inst.respond(&action) {
            Some(event) => action = seq.next(event),
            None => return (action, actions),
        }
    }
}

fn finished(action: Action) -> Observation {
    match action {
        Action::Finished(o) => *o,
        other => panic!("not finished: {other:?}"),
    }
}

#[test]
fn near_zero_reaches_every_position_in_one_move_and_reduces_exactly() {
    let mut inst = ModelInstrument::new(1);
    let mut seq = Sequencer::new(plan(Strategy::NearZero), prediction());
    let (last, actions) = run(&mut seq, &mut inst, None);
    let obs = finished(last);
    assert!(matches!(actions.last(), Some(Action::Finished(_))));
    assert!(
        matches!(actions[actions.len() - 2], Action::Park { .. }),
        "parks before finishing"
    );
    assert_eq!(
        obs.moves,
        2 * 41 + 8,
        "mark scans plus one move per position"
    );
    assert_eq!(obs.sets.len(), 1);
    assert!(obs.sets[0].readings.iter().all(|r| r.moves == 1));
    // The mark gives the encoder's zero to a fraction of the scan step.
    assert!(
        (wrap_pi(obs.circle_offset - inst.circle_offset) / ARCSEC).abs() < 2.0,
        "{}″",
        wrap_pi(obs.circle_offset - inst.circle_offset) / ARCSEC
    );

    let options = InputOptions {
        circle_offset: inst.circle_offset,
        orientation: None,
        delta_f_nt: 0.0,
        limits: Limits::default(),
        fluxgate_scale: 1.0,
    };
    let set = reading_set(&obs.sets[0], &options, |_| None).unwrap();
    let r = reduce(&set, Method::Exact).unwrap();
    assert!((wrap_pi(r.field.declination - inst.field.declination) / ARCSEC).abs() < 1e-3);
    assert!(((r.field.inclination - inst.field.inclination) / ARCSEC).abs() < 1e-3);
    assert!((r.sensor_offset_nt - 14.0).abs() < 1e-4);
}

#[test]
fn iterate_to_null_needs_several_moves_per_position() {
    let mut inst = ModelInstrument::new(2);
    let strategy = Strategy::IterateToNull {
        tolerance: 15.0 * ARCSEC,
        max_iterations: 20,
    };
    let mut seq = Sequencer::new(plan(strategy), prediction());
    let obs = finished(run(&mut seq, &mut inst, None).0);
    let position_moves: usize = obs.sets[0].readings.iter().map(|r| r.moves).sum();
    assert!(position_moves > 16, "{position_moves}");
    // The stop scatter (±10′ ≈ ±150 nT) is larger than the tolerance, so nulls come only by luck
    // within the scatter; every kept reading is within the tolerance of the null (in nT: H or
    // F of the prediction times the angle).
    let f = prediction().intensity;
    let h = f * prediction().inclination.cos();
    for r in &obs.sets[0].readings {
        let limit = match r.position.kind() {
            diflux_model::Kind::Declination => h,
            diflux_model::Kind::Inclination => f,
        } * (15.0 * ARCSEC).sin();
        assert!(r.measurement.s_nt.abs() <= limit, "{:?}", r);
    }
}

#[test]
fn readings_outside_the_linear_range_are_repointed() {
    let mut inst = ModelInstrument::new(3);
    let mut p = plan(Strategy::NearZero);
    p.linear_range_nt = 40.0;
    p.max_repoints = 10;
    p.sets = 2;
    p.readings_per_position = 2;
    let mut seq = Sequencer::new(p, prediction());
    let obs = finished(run(&mut seq, &mut inst, None).0);
    assert_eq!(obs.sets.len(), 2);
    assert_eq!(obs.sets[1].readings.len(), 16);
    assert!(obs.rejected_readings > 0);
    assert!(
        obs.sets
            .iter()
            .flat_map(|s| &s.readings)
            .all(|r| r.measurement.s_nt.abs() <= 40.0)
    );
}

#[test]
fn a_missing_mark_aborts_after_parking() {
    let mut inst = ModelInstrument::new(4);
    inst.mark_azimuth += 3.0 * DEG;
    let mut seq = Sequencer::new(plan(Strategy::NearZero), prediction());
    let (last, actions) = run(&mut seq, &mut inst, None);
    assert!(matches!(actions[actions.len() - 2], Action::Park { .. }));
    match last {
        Action::Aborted(
            SequenceError::MarkNotFound {
                face: "upright", ..
            },
            obs,
        ) => assert!(obs.sets.is_empty()),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_stop_request_parks_and_keeps_what_was_measured() {
    let mut inst = ModelInstrument::new(5);
    let mut seq = Sequencer::new(plan(Strategy::NearZero), prediction());
    let (last, _) = run(&mut seq, &mut inst, Some(2 * 2 * 41 + 6));
    match last {
        Action::Aborted(SequenceError::Stopped(reason), obs) => {
            assert_eq!(reason, "shutdown requested");
            assert_eq!(obs.moves, 2 * 41 + 3);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn notes_report_both_marks_and_every_kept_reading() {
    let mut inst = ModelInstrument::new(6);
    let mut seq = Sequencer::new(plan(Strategy::NearZero), prediction());
    let mut notes = Vec::new();
    let mut action = seq.next(Event::Start);
    while let Some(event) = inst.respond(&action) {
        action = seq.next(event);
        notes.extend(seq.take_notes());
    }
    let readings = notes
        .iter()
        .filter(|n| matches!(n, Note::Reading { .. }))
        .count();
    let marks = notes
        .iter()
        .filter(|n| matches!(n, Note::MarkFound { .. }))
        .count();
    assert_eq!((readings, marks), (8, 2), "{notes:?}");
}

#[test]
fn scale_readings_turn_across_the_null_and_measure_the_scale() {
    let mut inst = ModelInstrument::new(4);
    inst.scale = 1.002;
    let mut p = plan(Strategy::NearZero);
    p.scale_offset = 30.0 * ARCMIN;
    let mut seq = Sequencer::new(p, prediction());
    let (last, _) = run(&mut seq, &mut inst, None);
    let obs = finished(last);
    assert_eq!(
        obs.moves,
        2 * 41 + 8 + 2,
        "one extra move after D1 and after I1"
    );
    let readings = &obs.sets[0].readings;
    assert_eq!(readings.len(), 10);
    let scale: Vec<_> = readings.iter().filter(|r| r.scale).collect();
    assert_eq!(
        scale.iter().map(|r| r.position).collect::<Vec<_>>(),
        [diflux_model::Position::D1, diflux_model::Position::I1]
    );
    for s in &scale {
        let null = readings
            .iter()
            .find(|r| r.position == s.position && !r.scale)
            .unwrap();
        let (dphi, dbeta) = (
            wrap_pi(s.measurement.phi - null.measurement.phi),
            wrap_pi(s.measurement.beta - null.measurement.beta),
        );
        let turn = if s.position == diflux_model::Position::D1 {
            assert!(dbeta.abs() < 5.0 * ARCSEC, "the other axis stays");
            dphi
        } else {
            assert!(dphi.abs() < 5.0 * ARCSEC, "the other axis stays");
            dbeta
        };
        assert!(
            (turn.abs() / ARCMIN - 30.0).abs() < 2.0,
            "{}′",
            turn / ARCMIN
        );
        // Across the null: the residual changes sign or at least shrinks towards it first.
        assert!(
            s.measurement.s_nt.abs() <= inst.field.intensity * (31.0 * ARCMIN).sin(),
            "{} nT",
            s.measurement.s_nt
        );
    }
    let options = InputOptions {
        circle_offset: inst.circle_offset,
        orientation: None,
        delta_f_nt: 0.0,
        limits: Limits::default(),
        fluxgate_scale: 1.0,
    };
    let set = reading_set(&obs.sets[0], &options, |_| None).unwrap();
    assert_eq!((set.readings.len(), set.scale_readings.len()), (8, 2));
    let r = reduce(&set, Method::Exact).unwrap();
    assert!(
        (r.fluxgate_scale.value - 1.002).abs() < 1e-9,
        "{:?}",
        r.fluxgate_scale
    );
    assert!((wrap_pi(r.field.declination - inst.field.declination) / ARCSEC).abs() < 1e-3);
    assert!(((r.field.inclination - inst.field.inclination) / ARCSEC).abs() < 1e-3);
}
