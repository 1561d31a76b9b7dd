//! The sequence against an instrument made of the exact forward model: moves, re-points,
//! mark, aborts, and a reduction that recovers the truth.

use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi};
use diflux_model::instrument::{InstrumentErrors, Pose, inclinometer_dips, sensor_output};
use diflux_model::paper::SplitMix64;
use diflux_model::{Field, Limits, Method, reduce};
use diflux_sequencer::{
    Action, Event, InputOptions, MarkFitError, MarkPlan, Measurement, Note, Observation, Order,
    Plan, Prediction, SequenceError, Sequencer, Settle, Strategy, Travel, reading_set,
};
use std::f64::consts::PI;

/// A model instrument: true field, encoder zero, stop scatter, tilt, collimation, laser mark.
struct ModelInstrument {
    field: Field,
    /// True azimuth = raw circle + this.
    circle_offset: f64,
    mark_azimuth: f64,
    /// Gaussian σ of the laser return across the mark.
    mark_width: f64,
    /// The laser's line of sight is this far clockwise of the circle reading in the upright
    /// face, and as far anticlockwise in the inverted one.
    laser_collimation: f64,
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
            mark_width: 0.05 * DEG,
            laser_collimation: 0.0,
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
            Action::Move { phi, beta, .. } => {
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
                    self.at.0 + PI - self.laser_collimation
                } else {
                    self.at.0 + self.laser_collimation
                };
                let off = wrap_pi(los + self.circle_offset - self.mark_azimuth);
                let level = 1000.0 * (-off * off / (2.0 * self.mark_width.powi(2))).exp();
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
                    dip_reads: 1,
                    scalar_nt: Some(self.field.intensity),
                }))
            }
            Action::Park { .. } => Some(Event::Parked),
            Action::Finished(_) | Action::Aborted(..) => None,
        }
    }
}

fn plan(strategy: Strategy) -> Plan {
    // The wide scan only: these tests are about the positions.
    let mut plan = Plan::with_mark(MarkPlan {
        azimuth: 7.965 * DEG,
        expected_circle: 187.0 * DEG,
        expected_inverted: None,
        fine_half_width: 0.0,
        fine_steps: 0,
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

/// How the model instrument's sets are completed: its true circle offset, a constant field.
fn constant_field(inst: &ModelInstrument) -> InputOptions {
    InputOptions {
        circle_offset: inst.circle_offset,
        orientation: None,
        delta_f_nt: 0.0,
        limits: Limits::default(),
        fluxgate_scale: 1.0,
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

    let set = reading_set(&obs.sets[0], &constant_field(&inst), |_| None).unwrap();
    let r = reduce(&set, Method::Exact).unwrap();
    assert!((wrap_pi(r.field.declination - inst.field.declination) / ARCSEC).abs() < 1e-3);
    assert!(((r.field.inclination - inst.field.inclination) / ARCSEC).abs() < 1e-3);
    assert!((r.sensor_offset_nt - 14.0).abs() < 1e-4);
}

#[test]
fn one_tour_may_scan_either_mark_face_first_or_last() {
    // Parked where the inverted face's scan begins: a one-set tour ends there (the slew on to
    // the park counts), and the first of two sets, whose tour ends anywhere, starts there.
    // The upright face is then expected where the inverted one was found, and the two faces
    // together give the circle's zero as in the usual order.
    for sets in [1, 2] {
        let mut plan = plan(Strategy::NearZero);
        plan.order = Order::OneTour;
        plan.sets = sets;
        plan.park = (plan.mark.expected_circle + PI - plan.mark.half_width, PI);
        let mut inst = ModelInstrument::new(5);
        inst.at = plan.park;
        let mut seq = Sequencer::new(plan, prediction());
        let (last, _) = run(&mut seq, &mut inst, None);
        let obs = finished(last);
        let readings = &obs.sets[0].readings;
        let (first, last) = (
            readings[0].measurement.time,
            readings[readings.len() - 1].measurement.time,
        );
        let (up, down) = (obs.mark_upright.times, obs.mark_inverted.times);
        match sets {
            1 => assert!(
                last < down.0,
                "{sets} set(s): readings end {last}, inverted {down:?}"
            ),
            _ => assert!(
                down.1 < up.0 && down.1 < first,
                "{sets} set(s): inverted {down:?}, upright {up:?}, readings from {first}"
            ),
        }
        assert!(
            (wrap_pi(obs.circle_offset - inst.circle_offset) / ARCSEC).abs() < 2.0,
            "{sets} set(s): {}″",
            wrap_pi(obs.circle_offset - inst.circle_offset) / ARCSEC
        );
        for set in &obs.sets {
            let set = reading_set(set, &constant_field(&inst), |_| None).unwrap();
            let r = reduce(&set, Method::Exact).unwrap();
            assert!((wrap_pi(r.field.declination - inst.field.declination) / ARCSEC).abs() < 1e-3);
            assert!(((r.field.inclination - inst.field.inclination) / ARCSEC).abs() < 1e-3);
        }
    }
}

/// The slew of every move in `actions` as the plan's travel counts it (the longer of the two
/// axes' turns, radians), summed, from the park.
fn slewed(plan: &Plan, actions: &[Action]) -> f64 {
    let mut at = plan.park;
    let mut total = 0.0;
    for action in actions {
        if let Action::Move { phi, beta, .. } | Action::Park { phi, beta } = *action {
            let (p, b) = (
                plan.travel.phi_turn(at.0, phi),
                plan.travel.beta_turn(at.1, beta),
            );
            total += p.angle.max(b.angle);
            at = (p.rest, b.rest);
        }
    }
    total
}

#[test]
fn one_tour_visits_every_position_once_slews_less_and_reduces_exactly() {
    let mut plan = plan(Strategy::NearZero);
    plan.sets = 2;
    plan.travel = Travel {
        phi_end: Some(0.0),
        beta_end: Some(0.0),
        end_zone: 10.0 * ARCMIN,
    };
    let halves = {
        let mut seq = Sequencer::new(plan, prediction());
        run(&mut seq, &mut ModelInstrument::new(3), None).1
    };
    plan.order = Order::OneTour;
    let mut inst = ModelInstrument::new(3);
    let mut seq = Sequencer::new(plan, prediction());
    let (last, actions) = run(&mut seq, &mut inst, None);
    let obs = finished(last);
    assert_eq!(
        obs.moves,
        2 * 41 + 2 * 8,
        "mark scans plus one move per position"
    );
    for set in &obs.sets {
        let mut seen: Vec<_> = set.readings.iter().map(|r| r.position).collect();
        seen.sort_by_key(|p| format!("{p}"));
        assert_eq!(seen, diflux_model::Position::ALL, "each position once");
    }
    // Not the four D positions first: the tour mixes them, and both faces of the mark come
    // between the first set's readings (from the park, a position is nearer than the mark).
    let kinds: Vec<_> = obs.sets[0]
        .readings
        .iter()
        .map(|r| r.position.kind())
        .collect();
    assert!(
        kinds[..4].contains(&diflux_model::Kind::Inclination),
        "{kinds:?}"
    );
    let times: Vec<f64> = obs.sets[0]
        .readings
        .iter()
        .map(|r| r.measurement.time)
        .collect();
    for face in [obs.mark_upright.times, obs.mark_inverted.times] {
        assert!(times[0] < face.0 && face.1 < times[7], "{times:?} {face:?}");
    }
    let (one_tour, halves) = (slewed(&plan, &actions), slewed(&plan, &halves));
    assert!(
        one_tour < 0.8 * halves,
        "one tour {:.0}°, halves {:.0}°",
        one_tour / DEG,
        halves / DEG
    );
    for set in &obs.sets {
        let set = reading_set(set, &constant_field(&inst), |_| None).unwrap();
        let r = reduce(&set, Method::Exact).unwrap();
        assert!((wrap_pi(r.field.declination - inst.field.declination) / ARCSEC).abs() < 1e-3);
        assert!(((r.field.inclination - inst.field.inclination) / ARCSEC).abs() < 1e-3);
    }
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
    let set = reading_set(&obs.sets[0], &constant_field(&inst), |_| None).unwrap();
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

/// Raw circle reading of the model instrument's mark in the upright face, without laser
/// collimation: mark azimuth minus the circle offset.
const MARK_CIRCLE: f64 = (7.965 + 179.1557) * DEG;

/// The model instrument with a 60″ beam, as the simulator's.
fn narrow_beam(seed: u64) -> ModelInstrument {
    let mut inst = ModelInstrument::new(seed);
    inst.mark_width = 60.0 * ARCSEC;
    inst
}

/// Stops of the fine mark scan in [`two_stage`].
const FINE: usize = 7;

/// A two-stage mark plan: ±3′ in `FINE` stops (the default, one per σ of the 60″ beam)
/// around `expected` (upright raw circle), then ±15′ in 31 stops if that shows no peak.
fn two_stage(expected: f64) -> Plan {
    let mut plan = plan(Strategy::NearZero);
    plan.mark.expected_circle = expected;
    plan.mark.fine_half_width = 3.0 * ARCMIN;
    plan.mark.fine_steps = FINE;
    plan.mark.half_width = 15.0 * ARCMIN;
    plan.mark.steps = 31;
    plan
}

/// Runs to the end, collecting the notes.
fn run_with_notes(
    seq: &mut Sequencer,
    inst: &mut ModelInstrument,
) -> (Action, Vec<Action>, Vec<Note>) {
    let mut actions = Vec::new();
    let mut notes = Vec::new();
    let mut action = seq.next(Event::Start);
    loop {
        actions.push(action.clone());
        notes.extend(seq.take_notes());
        match inst.respond(&action) {
            Some(event) => action = seq.next(event),
            None => return (action, actions, notes),
        }
    }
}

fn wide_scans(notes: &[Note]) -> Vec<(&'static str, MarkFitError)> {
    notes
        .iter()
        .filter_map(|n| match n {
            Note::MarkWideScan { face, reason } => Some((*face, *reason)),
            _ => None,
        })
        .collect()
}

fn circle_offset_error(obs: &Observation, inst: &ModelInstrument) -> f64 {
    wrap_pi(obs.circle_offset - inst.circle_offset) / ARCSEC
}

#[test]
fn the_fine_scan_finds_the_mark_near_the_expected_reading() {
    let mut inst = narrow_beam(11);
    // Last night's reading, 20″ from tonight's.
    let mut seq = Sequencer::new(two_stage(MARK_CIRCLE + 20.0 * ARCSEC), prediction());
    let (last, _, notes) = run_with_notes(&mut seq, &mut inst);
    let obs = finished(last);
    assert_eq!(obs.mark_upright.points.len(), FINE);
    assert_eq!(obs.mark_inverted.points.len(), FINE);
    assert_eq!(
        obs.moves,
        2 * FINE + 8,
        "fine scans plus one move per position"
    );
    assert!(wide_scans(&notes).is_empty(), "{notes:?}");
    let err = circle_offset_error(&obs, &inst);
    assert!(err.abs() < 0.5, "circle offset off by {err}″");
}

#[test]
fn a_mark_outside_the_fine_window_is_found_by_the_wide_scan() {
    let mut inst = narrow_beam(12);
    // The mark 4′ from where it was expected: beyond the ±3′ window (whose end sees the
    // beam's flank), inside ±15′.
    let mut seq = Sequencer::new(two_stage(MARK_CIRCLE - 4.0 * ARCMIN), prediction());
    let (last, _, notes) = run_with_notes(&mut seq, &mut inst);
    let obs = finished(last);
    assert_eq!(
        wide_scans(&notes),
        [("upright", MarkFitError::PeakAtEnd)],
        "{notes:?}"
    );
    // Both stages' points are kept; the inverted face is expected where the upright shift
    // says, so its fine scan finds it.
    assert_eq!(obs.mark_upright.points.len(), FINE + 31);
    assert_eq!(obs.mark_inverted.points.len(), FINE);
    assert_eq!(obs.moves, FINE + 31 + FINE + 8);
    let err = circle_offset_error(&obs, &inst);
    assert!(err.abs() < 0.5, "circle offset off by {err}″");
}

#[test]
fn the_inverted_face_is_scanned_around_its_own_expected_reading() {
    // A laser 2.5′ off the line of sight: the faces read the mark 5′ apart beyond the 180°.
    let collimation = 2.5 * ARCMIN;
    let upright = MARK_CIRCLE - collimation;
    let inverted = MARK_CIRCLE + PI + collimation;

    let mut inst = narrow_beam(13);
    inst.laser_collimation = collimation;
    let mut seq = Sequencer::new(two_stage(upright), prediction());
    let (last, _, notes) = run_with_notes(&mut seq, &mut inst);
    let obs = finished(last);
    assert_eq!(
        wide_scans(&notes),
        [("inverted", MarkFitError::PeakAtEnd)],
        "upright + 180° misses it: {notes:?}"
    );
    assert!(circle_offset_error(&obs, &inst).abs() < 0.5);

    let mut inst = narrow_beam(13);
    inst.laser_collimation = collimation;
    let mut plan = two_stage(upright);
    plan.mark.expected_inverted = Some(inverted);
    let mut seq = Sequencer::new(plan, prediction());
    let (last, _, notes) = run_with_notes(&mut seq, &mut inst);
    let obs = finished(last);
    assert!(wide_scans(&notes).is_empty(), "{notes:?}");
    assert_eq!(obs.moves, 2 * FINE + 8);
    assert!(circle_offset_error(&obs, &inst).abs() < 0.5);
}

#[test]
fn no_mark_in_either_scan_aborts_with_mark_not_found() {
    let mut inst = narrow_beam(14);
    inst.mark_azimuth += 3.0 * DEG;
    let mut seq = Sequencer::new(two_stage(MARK_CIRCLE), prediction());
    let (last, actions, notes) = run_with_notes(&mut seq, &mut inst);
    assert_eq!(
        wide_scans(&notes),
        [(
            "upright",
            MarkFitError::TooWeak {
                peak: 0.0,
                min_signal: 50.0
            }
        )]
    );
    assert!(matches!(actions[actions.len() - 2], Action::Park { .. }));
    match last {
        Action::Aborted(
            SequenceError::MarkNotFound {
                face: "upright", ..
            },
            obs,
        ) => {
            assert_eq!(obs.mark_upright.points.len(), FINE + 31);
            assert_eq!(obs.moves, FINE + 31);
            assert!(obs.mark_inverted.points.is_empty() && obs.sets.is_empty());
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn mark_stops_settle_for_the_laser_and_positions_for_the_fluxgate() {
    for expected in [MARK_CIRCLE, MARK_CIRCLE + 8.0 * ARCMIN] {
        let mut inst = narrow_beam(15);
        let mut seq = Sequencer::new(two_stage(expected), prediction());
        let (last, actions, _) = run_with_notes(&mut seq, &mut inst);
        let obs = finished(last);
        let (up, down) = (
            obs.mark_upright.points.len(),
            obs.mark_inverted.points.len(),
        );
        let settles: Vec<Settle> = actions
            .iter()
            .filter_map(|a| match a {
                Action::Move { settle, .. } => Some(*settle),
                _ => None,
            })
            .collect();
        assert_eq!(settles.len(), obs.moves);
        // The upright mark scan, every stop of it read by the laser; the four D positions;
        // the inverted mark scan; the four I positions.
        let expected: Vec<Settle> = [
            (Settle::Mark, up),
            (Settle::Fluxgate, 4),
            (Settle::Mark, down),
            (Settle::Fluxgate, 4),
        ]
        .iter()
        .flat_map(|&(s, n)| std::iter::repeat_n(s, n))
        .collect();
        assert_eq!(settles, expected);
    }
}

#[test]
fn a_mark_scan_leaves_beta_where_its_first_stop_landed() {
    let mut inst = narrow_beam(21);
    let mut seq = Sequencer::new(two_stage(MARK_CIRCLE), prediction());
    let mut action = seq.next(Event::Start);
    // Each mark stop's β as sent, with the β it landed at.
    let mut mark_moves = Vec::new();
    while let Some(event) = inst.respond(&action) {
        if let Action::Move {
            beta,
            settle: Settle::Mark,
            ..
        } = action
        {
            mark_moves.push((beta, inst.at.1));
        }
        action = seq.next(event);
    }
    let obs = finished(action);
    let faces = [
        obs.mark_upright.points.len(),
        obs.mark_inverted.points.len(),
    ];
    assert_eq!(mark_moves.len(), faces[0] + faces[1]);
    let (up, down) = mark_moves.split_at(faces[0]);
    for (face, nominal) in [(up, 0.0), (down, PI)] {
        // The first stop is sent to the face's β; every later one keeps the β it landed at.
        assert_eq!(face[0].0, nominal);
        for w in face.windows(2) {
            let ((_, landed), (sent, _)) = (w[0], w[1]);
            assert!(wrap_pi(sent - landed).abs() < 1e-12, "{w:?}");
        }
    }
}

/// For each I reading of `actions`: how far its commanded φ was from the true meridian
/// (radians), and how many D readings came before it.
fn i_pointing(inst: &ModelInstrument, actions: &[Action]) -> Vec<IPointing> {
    let meridian = |phi: f64| {
        let az = phi + inst.circle_offset - inst.field.declination;
        wrap_pi(az - (az / PI).round() * PI)
    };
    let (mut d_read, mut mark_seen, mut target, mut out) = (0, false, None, Vec::new());
    for action in actions {
        match *action {
            Action::Move {
                phi,
                settle: Settle::Fluxgate,
                ..
            } => target = Some(phi),
            Action::ReadMark => mark_seen = true,
            Action::Measure { position, .. } => match position.kind() {
                diflux_model::Kind::Inclination => out.push(IPointing {
                    off: meridian(target.unwrap()),
                    d_read,
                    mark_seen,
                }),
                diflux_model::Kind::Declination => d_read += 1,
            },
            _ => {}
        }
    }
    out
}

/// Where an I position was pointed: its sensor azimuth's angle from the true meridian, the D
/// readings and whether a mark face came before it.
#[derive(Debug, Clone, Copy)]
struct IPointing {
    off: f64,
    d_read: usize,
    mark_seen: bool,
}

#[test]
fn the_i_positions_are_pointed_into_the_meridian_of_the_four_d_readings() {
    // The model's sensor offset (14 nT) and ε·Z (38 nT) are minutes of D in one reading's
    // estimate of the meridian, and a D position's β stop error (up to 10′) tilts the
    // sensor into Z, 14′ of D at I = 55°: the four D readings, read through the model at
    // the measured pose, cancel the first two and account for the third. The vertical
    // axis's tilt (40″, which only the reduction's inclinometer fit removes) stays in the
    // found meridian, times tan I.
    let predicted = wrap_pi(prediction().declination - ModelInstrument::new(0).field.declination);
    let mut cases = [0usize; 3];
    for seed in 1001..1011 {
        let mut inst = ModelInstrument::new(seed);
        let mut seq = Sequencer::new(plan(Strategy::NearZero), prediction());
        let (_, actions) = run(&mut seq, &mut inst, None);
        for p in i_pointing(&inst, &actions) {
            assert_eq!(p.d_read, 4);
            assert!(
                p.off.abs() < 1.5 * ARCMIN,
                "seed {seed}: {}′",
                p.off / ARCMIN
            );
        }
        // In one tour the I positions before the fourth D reading are pointed from the
        // prediction, the others as in the halves; those before either mark face, with the
        // circle offset of where the mark is expected.
        let mut p = plan(Strategy::NearZero);
        p.order = Order::OneTour;
        let expected_offset = wrap_pi(p.mark.azimuth - p.mark.expected_circle);
        let mut inst = ModelInstrument::new(seed);
        let mut seq = Sequencer::new(p, prediction());
        let (_, actions) = run(&mut seq, &mut inst, None);
        let pointing = i_pointing(&inst, &actions);
        for p in &pointing {
            let case = match (p.d_read, p.mark_seen) {
                (4, _) => 0,
                (_, true) => 1,
                (_, false) => 2,
            };
            cases[case] += 1;
            let (expected, limit) = match case {
                0 => (0.0, 1.5 * ARCMIN),
                1 => (predicted, 3.0 * ARCSEC),
                _ => (
                    predicted + wrap_pi(inst.circle_offset - expected_offset),
                    1e-9,
                ),
            };
            assert!(
                (p.off - expected).abs() < limit,
                "seed {seed}, after {} D readings, mark seen {}: {}′",
                p.d_read,
                p.mark_seen,
                p.off / ARCMIN
            );
        }
        if seed == 1001 {
            // This night's tour has I positions before and after its fourth D reading.
            assert!(
                pointing.iter().any(|p| p.d_read < 4) && pointing.iter().any(|p| p.d_read == 4)
            );
        }
    }
    assert!(
        cases.iter().all(|&n| n > 0),
        "every case of pointing met: {cases:?}"
    );
}
