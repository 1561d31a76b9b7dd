//! The observation's state machine: it takes events and returns the next action.

use crate::mark::{MarkFitError, try_fit_mark_peak};
use crate::plan::{Order, Plan, Prediction, Strategy};
use crate::record::{Measurement, Observation, PositionReading, SetRecord};
use crate::tour::{shortest_tour, slew};
use diflux_model::angles::{circular_mean, wrap_pi, wrap_tau};
use diflux_model::instrument::{InstrumentErrors, Pose, sensor_output};
use diflux_model::{Field, Kind, Position};
use std::f64::consts::PI;

/// Says which wait follows a move, before the next reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Settle {
    /// After a move to a D or I position: the fluxgate's settle time, which lets the probe and
    /// its mounting come to rest before an averaged field reading.
    Fluxgate,
    /// After a move to a mark-scan stop: a much shorter wait, since the laser reading only
    /// needs the pointing to be still.
    Mark,
}

/// What the daemon must do next.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Move both axes (raw circle φ, β; radians), settle, then report [`Event::Arrived`].
    Move {
        /// Target of the vertical axis (raw circle, radians).
        phi: f64,
        /// Target of the horizontal axis (radians).
        beta: f64,
        /// Which wait follows the move.
        settle: Settle,
    },
    /// Read the laser return signal here; report [`Event::MarkSignal`].
    ReadMark,
    /// Take an averaged fluxgate reading with both encoders, the inclinometer and the scalar
    /// magnetometer; report [`Event::Measured`].
    Measure {
        /// Position the reading is for (for progress messages).
        position: Position,
        /// Set index, from 0.
        set: usize,
    },
    /// Move to the park position; report [`Event::Parked`].
    Park {
        /// Park φ (raw circle, radians).
        phi: f64,
        /// Park β (radians).
        beta: f64,
    },
    /// The observation is complete and the instrument parked.
    Finished(Box<Observation>),
    /// The observation failed; the instrument is parked. What was measured is kept.
    Aborted(SequenceError, Box<Observation>),
}

/// What happened since the last action.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The daemon starts the observation.
    Start,
    /// The axes have stopped and settled, and the encoders read (raw circle φ, β).
    Arrived {
        /// Vertical-axis encoder reading (raw circle, radians).
        phi: f64,
        /// Horizontal-axis encoder reading (radians).
        beta: f64,
    },
    /// The laser return signal at the current stop, and the Unix time it was read.
    MarkSignal {
        /// Signal level (detector units).
        level: f64,
        /// Unix time of the reading (seconds).
        time: f64,
    },
    /// An averaged reading was taken.
    Measured(Measurement),
    /// The instrument is parked.
    Parked,
}

/// Something worth telling the operator, noted by the sequencer as it happens.
#[derive(Debug, Clone, PartialEq)]
pub enum Note {
    /// The mark's peak was found in one face.
    MarkFound {
        /// "upright" or "inverted".
        face: &'static str,
        /// Fitted circle reading (radians).
        circle: f64,
    },
    /// The fine scan around the expected reading showed no peak: the wide scan follows.
    MarkWideScan {
        /// "upright" or "inverted".
        face: &'static str,
        /// Why the fine scan gave no peak.
        reason: MarkFitError,
    },
    /// A reading was kept.
    Reading {
        /// Set index, from 0.
        set: usize,
        /// The reading.
        reading: PositionReading,
    },
    /// The scale reading was outside the linear range (or saturated) and is left out. The
    /// set's scale value then comes from its other scale reading, or is the assumed one when
    /// there is none.
    ScaleReadingSkipped {
        /// The position it was offset from.
        position: Position,
        /// The rejected reading (nT; NaN when saturated).
        s_nt: f64,
    },
    /// A reading was outside the linear range (or saturated) and the axis re-points.
    Repoint {
        /// The position being read.
        position: Position,
        /// The rejected reading (nT; NaN when saturated).
        s_nt: f64,
    },
}

/// Why an observation ended early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SequenceError {
    /// The scans of one face showed no return-signal peak.
    #[error(
        "mark not found in the {face} face: no return-signal peak above {min_signal} inside the scan"
    )]
    MarkNotFound {
        /// "upright" or "inverted".
        face: &'static str,
        /// The weakest signal accepted as the mark.
        min_signal: f64,
    },
    /// The two faces' mark readings disagree by more than 30′.
    #[error("mark readings of the two faces disagree by {arcmin:.2}′")]
    MarkFacesDisagree {
        /// How far apart the two faces' readings are (arcminutes).
        arcmin: f64,
    },
    /// The fluxgate stayed out of its linear range after the allowed re-points.
    #[error(
        "{position}: fluxgate still at {s_nt:.1} nT after {repoints} re-points (linear range ±{range_nt} nT)"
    )]
    OutOfLinearRange {
        /// The position being read.
        position: Position,
        /// The last reading (nT).
        s_nt: f64,
        /// Re-points made.
        repoints: usize,
        /// The fluxgate's linear range (nT).
        range_nt: f64,
    },
    /// The iterate-to-null strategy did not reach the null.
    #[error("{position}: no null within {iterations} corrections (last {s_nt:.2} nT)")]
    NoNull {
        /// The position being read.
        position: Position,
        /// Corrections made.
        iterations: usize,
        /// The last reading (nT).
        s_nt: f64,
    },
    /// The daemon stopped the observation (device failure, shutdown).
    #[error("{0}")]
    Stopped(String),
    /// An event came that does not fit the sequence (a bug in the caller).
    #[error("unexpected {event} while {state}")]
    Unexpected {
        /// The event.
        event: String,
        /// What the sequencer was waiting for.
        state: &'static str,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Face {
    Upright,
    Inverted,
}

impl Face {
    fn name(self) -> &'static str {
        match self {
            Face::Upright => "upright",
            Face::Inverted => "inverted",
        }
    }
}

/// The two scans of one face: the fine window first, the wide one only if that failed.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Fine,
    Wide,
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Idle,
    MarkScan {
        face: Face,
        stage: Stage,
        index: usize,
        at: (f64, f64),
    },
    Position {
        set: usize,
        index: usize,
        taken: usize,
        corrections: usize,
        moves: usize,
        target: (f64, f64),
    },
    /// The extra reading at the scale offset from position `index`'s null.
    ScaleReading {
        set: usize,
        index: usize,
    },
    Parking(Option<SequenceError>),
    Done,
}

/// A stop of a set's tour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    /// A D or I position (index into [`Position::ALL`]).
    Position(usize),
    /// The mark's upright face (the first set's, in [`Order::OneTour`]).
    UprightMark,
    /// The mark's inverted face (the first set's, in [`Order::OneTour`]).
    InvertedMark,
}

impl Stop {
    /// The mark face this stop scans, if it is one.
    fn mark_face(self) -> Option<Face> {
        match self {
            Stop::Position(_) => None,
            Stop::UprightMark => Some(Face::Upright),
            Stop::InvertedMark => Some(Face::Inverted),
        }
    }
}

/// The sequence of one observation: feed it events with [`Sequencer::next`] and carry out
/// the actions it returns.
#[derive(Debug, Clone)]
pub struct Sequencer {
    plan: Plan,
    prediction: Prediction,
    phase: Phase,
    observation: Observation,
    current: SetRecord,
    notes: Vec<Note>,
    /// The stops of the current half (or the whole set's tour) still to visit, in order.
    remaining: Vec<Stop>,
    /// Where the last move came to rest as the travel lets the axes turn (raw circle φ, β):
    /// where the next move starts.
    at: (f64, f64),
}

impl Sequencer {
    /// Creates the sequence for `plan`. It points the positions with `prediction` until the
    /// set's own readings give a better estimate.
    pub fn new(plan: Plan, prediction: Prediction) -> Self {
        Self {
            plan,
            prediction,
            phase: Phase::Idle,
            observation: Observation::default(),
            current: SetRecord::default(),
            notes: Vec::new(),
            remaining: Vec::new(),
            at: plan.park,
        }
    }

    /// Returns the notes made since the last call, oldest first.
    pub fn take_notes(&mut self) -> Vec<Note> {
        std::mem::take(&mut self.notes)
    }

    /// Returns the observation recorded so far.
    pub fn observation(&self) -> &Observation {
        &self.observation
    }

    /// Ends the observation early and returns the action that parks the instrument.
    pub fn stop(&mut self, reason: impl Into<String>) -> Action {
        self.phase = Phase::Parking(Some(SequenceError::Stopped(reason.into())));
        self.park()
    }

    fn park(&self) -> Action {
        Action::Park {
            phi: self.plan.park.0,
            beta: self.plan.park.1,
        }
    }

    fn move_to(&mut self, phi: f64, beta: f64) -> Action {
        self.move_settling(phi, beta, Settle::Fluxgate)
    }

    fn move_settling(&mut self, phi: f64, beta: f64, settle: Settle) -> Action {
        self.observation.moves += 1;
        let (phi, beta) = (wrap_tau(phi), wrap_tau(beta));
        self.at = slew(&self.plan.travel, self.at, (phi, beta)).1;
        Action::Move { phi, beta, settle }
    }

    fn fail(&mut self, error: SequenceError) -> Action {
        self.phase = Phase::Parking(Some(error));
        self.park()
    }

    fn stage_scan(&self, stage: Stage) -> (f64, usize) {
        let m = &self.plan.mark;
        match stage {
            Stage::Fine => (m.fine_half_width, m.fine_steps),
            Stage::Wide => (m.half_width, m.steps),
        }
    }

    /// Where the mark is expected in `face`. The second face's expectation moves by as much
    /// as the first face's mark was found away from its own: a shift common to both faces
    /// (the instrument turned on its pier, a rough first-night reading) then costs only the
    /// first face its wide scan.
    fn mark_centre(&self, face: Face) -> f64 {
        let m = &self.plan.mark;
        let upright = m.expected_circle;
        let inverted = m.expected_inverted.unwrap_or(m.expected_circle + PI);
        match face {
            Face::Upright if self.found(Face::Inverted) => {
                upright + wrap_pi(self.observation.mark_inverted.peak_circle - inverted)
            }
            Face::Upright => upright,
            Face::Inverted if self.found(Face::Upright) => {
                inverted + wrap_pi(self.observation.mark_upright.peak_circle - upright)
            }
            Face::Inverted => inverted,
        }
    }

    /// Returns whether face `other`, not the one being scanned, has been found. A face has
    /// points once its scan runs, and a scan that finds no peak fails the sequence, so the
    /// other face's points mean it was found.
    fn found(&self, other: Face) -> bool {
        let scan = match other {
            Face::Upright => &self.observation.mark_upright,
            Face::Inverted => &self.observation.mark_inverted,
        };
        !scan.points.is_empty()
    }

    fn scan_point(&self, face: Face, stage: Stage, index: usize) -> (f64, f64) {
        let (half_width, steps) = self.stage_scan(stage);
        let centre = self.mark_centre(face);
        let phi = if steps > 1 {
            centre - half_width + 2.0 * half_width / (steps - 1) as f64 * index as f64
        } else {
            centre
        };
        let beta = if face == Face::Upright { 0.0 } else { PI };
        (phi, beta)
    }

    /// Moves to the first stop of `stage` in `face`; a stage of no stops is passed over.
    fn start_mark_stage(&mut self, face: Face, stage: Stage) -> Action {
        if self.stage_scan(stage).1 == 0 {
            return match stage {
                Stage::Fine => self.start_mark_stage(face, Stage::Wide),
                Stage::Wide => self.fail(SequenceError::MarkNotFound {
                    face: face.name(),
                    min_signal: self.plan.mark.min_signal,
                }),
            };
        }
        let (phi, beta) = self.scan_point(face, stage, 0);
        self.phase = Phase::MarkScan {
            face,
            stage,
            index: 0,
            at: (phi, beta),
        };
        self.move_settling(phi, beta, Settle::Mark)
    }

    /// Returns the raw circle angles (φ, β) of the predicted null of position `index` (0 to 7,
    /// D1 to I4).
    fn target(&self, index: usize) -> (f64, f64) {
        let p = Position::ALL[index];
        let (phi_true, beta) = p.nominal(self.prediction.declination, self.prediction.inclination);
        (phi_true - self.observation.circle_offset, beta)
    }

    /// Feeds the sequence one event and returns the next action.
    pub fn next(&mut self, event: Event) -> Action {
        let phase = std::mem::replace(&mut self.phase, Phase::Done);
        match (phase, event) {
            (Phase::Idle, Event::Start) => match self.plan.order {
                Order::Halves => self.start_mark_stage(Face::Upright, Stage::Fine),
                Order::OneTour => {
                    // The tour may reach positions before either mark face: point them from
                    // where the mark is expected until a face is found.
                    self.observation.circle_offset =
                        wrap_pi(self.plan.mark.azimuth - self.plan.mark.expected_circle);
                    self.start_set_tour(0)
                }
            },
            (
                Phase::MarkScan {
                    face, stage, index, ..
                },
                Event::Arrived { phi, beta },
            ) => {
                self.phase = Phase::MarkScan {
                    face,
                    stage,
                    index,
                    at: (phi, beta),
                };
                Action::ReadMark
            }
            (
                Phase::MarkScan {
                    face,
                    stage,
                    index,
                    at,
                },
                Event::MarkSignal { level, time },
            ) => self.on_mark_signal(face, stage, index, at, level, time),
            (
                Phase::Position {
                    set,
                    index,
                    taken,
                    corrections,
                    moves,
                    target,
                },
                Event::Arrived { .. },
            ) => {
                self.phase = Phase::Position {
                    set,
                    index,
                    taken,
                    corrections,
                    moves,
                    target,
                };
                Action::Measure {
                    position: Position::ALL[index],
                    set,
                }
            }
            (
                Phase::Position {
                    set,
                    index,
                    taken,
                    corrections,
                    moves,
                    target,
                },
                Event::Measured(m),
            ) => self.on_measured(set, index, taken, corrections, moves, target, m),
            (Phase::ScaleReading { set, index }, Event::Arrived { .. }) => {
                self.phase = Phase::ScaleReading { set, index };
                Action::Measure {
                    position: Position::ALL[index],
                    set,
                }
            }
            (Phase::ScaleReading { set, index }, Event::Measured(m)) => {
                self.on_scale_measured(set, index, m)
            }
            (Phase::Parking(error), Event::Parked) => {
                self.phase = Phase::Done;
                let observation = Box::new(std::mem::take(&mut self.observation));
                match error {
                    None => Action::Finished(observation),
                    Some(e) => Action::Aborted(e, observation),
                }
            }
            (phase, event) => {
                let state = match phase {
                    Phase::Idle => "idle",
                    Phase::MarkScan { .. } => "scanning the mark",
                    Phase::Position { .. } => "at a position",
                    Phase::ScaleReading { .. } => "at a scale reading",
                    Phase::Parking(_) => "parking",
                    Phase::Done => "done",
                };
                self.fail(SequenceError::Unexpected {
                    event: format!("{event:?}"),
                    state,
                })
            }
        }
    }

    fn on_mark_signal(
        &mut self,
        face: Face,
        stage: Stage,
        index: usize,
        at: (f64, f64),
        level: f64,
        time: f64,
    ) -> Action {
        let steps = self.stage_scan(stage).1;
        let scan = match face {
            Face::Upright => &mut self.observation.mark_upright,
            Face::Inverted => &mut self.observation.mark_inverted,
        };
        if scan.points.is_empty() {
            scan.times.0 = time;
        }
        scan.times.1 = time;
        scan.points.push((at.0, at.1, level));
        if index + 1 < steps {
            // β stays where the stage's first stop put it: the elevation of the line of sight
            // does not move the peak in azimuth, and sent back to the face's nominal β at
            // every stop the horizontal axis would move, and land anew, for nothing.
            let (phi, _) = self.scan_point(face, stage, index + 1);
            let beta = at.1;
            self.phase = Phase::MarkScan {
                face,
                stage,
                index: index + 1,
                at: (phi, beta),
            };
            return self.move_settling(phi, beta, Settle::Mark);
        }
        // Every point of the face so far: after the fine scan those are its own; after the wide
        // scan the fine points add to it (the encoders give every stop's exact reading).
        let points: Vec<(f64, f64)> = scan.points.iter().map(|p| (p.0, p.2)).collect();
        let fit = match try_fit_mark_peak(&points, self.plan.mark.min_signal) {
            Ok(fit) => fit,
            Err(reason) if stage == Stage::Fine => {
                self.notes.push(Note::MarkWideScan {
                    face: face.name(),
                    reason,
                });
                return self.start_mark_stage(face, Stage::Wide);
            }
            Err(_) => {
                return self.fail(SequenceError::MarkNotFound {
                    face: face.name(),
                    min_signal: self.plan.mark.min_signal,
                });
            }
        };
        scan.peak_circle = fit.circle;
        self.notes.push(Note::MarkFound {
            face: face.name(),
            circle: fit.circle,
        });
        let other = match face {
            Face::Upright => Face::Inverted,
            Face::Inverted => Face::Upright,
        };
        if !self.found(other) {
            // One face is good enough to point the positions (the line of sight's
            // collimation, which the other face removes, is far inside the fluxgate's linear
            // range).
            let seen = match face {
                Face::Upright => fit.circle,
                Face::Inverted => fit.circle - PI,
            };
            self.observation.circle_offset = wrap_pi(self.plan.mark.azimuth - seen);
        } else {
            let up = self.observation.mark_upright.peak_circle;
            let down = self.observation.mark_inverted.peak_circle - PI;
            let spread = wrap_pi(up - down);
            if spread.abs() > 30.0 * diflux_model::angles::ARCMIN {
                return self.fail(SequenceError::MarkFacesDisagree {
                    arcmin: spread.abs() / diflux_model::angles::ARCMIN,
                });
            }
            self.observation.circle_offset =
                wrap_pi(self.plan.mark.azimuth - circular_mean([up, down]));
        }
        // The D readings so far give the meridian through the circle offset just found.
        self.update_declination();
        match (self.plan.order, face) {
            // The D half is measured in the two faces between the mark's two, so the slews to
            // and from the mark are short.
            (Order::Halves, Face::Upright) => {
                let then = self.scan_point(Face::Inverted, Stage::Fine, 0);
                self.start_half(0, Kind::Declination, Some(then))
            }
            (Order::Halves, Face::Inverted) => self.start_half(0, Kind::Inclination, None),
            (Order::OneTour, _) => {
                self.remaining.retain(|stop| stop.mark_face() != Some(face));
                self.go_on_in_set_tour(0)
            }
        }
    }

    /// Starts the `kind` half of `set`, visiting its four positions in the order that slews
    /// least from where the axes are (and, given `then`, on to that pose afterwards).
    fn start_half(&mut self, set: usize, kind: Kind, then: Option<(f64, f64)>) -> Action {
        let targets: Vec<(Stop, (f64, f64))> = Position::ALL
            .iter()
            .enumerate()
            .filter(|(_, p)| p.kind() == kind)
            .map(|(i, _)| (Stop::Position(i), self.target(i)))
            .collect();
        self.remaining = shortest_tour(&self.plan.travel, self.at, &targets, then);
        self.continue_tour(set)
    }

    /// Starts `set` as one tour through all its positions (the first set's through both
    /// faces of the mark too), in the order that slews least from where the axes are; the
    /// last set's tour counts the slew on to the park.
    fn start_set_tour(&mut self, set: usize) -> Action {
        let mut stops: Vec<(Stop, (f64, f64))> = (0..Position::ALL.len())
            .map(|i| (Stop::Position(i), self.target(i)))
            .collect();
        if set == 0 {
            for (stop, face) in [
                (Stop::UprightMark, Face::Upright),
                (Stop::InvertedMark, Face::Inverted),
            ] {
                stops.push((stop, self.scan_point(face, Stage::Fine, 0)));
            }
        }
        let then = (set + 1 == self.plan.sets).then_some(self.plan.park);
        self.remaining = shortest_tour(&self.plan.travel, self.at, &stops, then);
        self.continue_tour(set)
    }

    /// Goes to the next stop of the tour; the tour must not be empty.
    fn continue_tour(&mut self, set: usize) -> Action {
        match self.remaining[0] {
            Stop::Position(index) => self.start_position(set, index),
            Stop::UprightMark => self.start_mark_stage(Face::Upright, Stage::Fine),
            Stop::InvertedMark => self.start_mark_stage(Face::Inverted, Stage::Fine),
        }
    }

    fn start_position(&mut self, set: usize, index: usize) -> Action {
        let target = self.target(index);
        self.phase = Phase::Position {
            set,
            index,
            taken: 0,
            corrections: 0,
            moves: 1,
            target,
        };
        self.move_to(target.0, target.1)
    }

    /// Returns what the sensor of a level instrument without errors would read at raw circle
    /// (`phi`, `beta`), in the predicted field with its declination set to `declination`.
    fn predicted_output(&self, declination: f64, phi: f64, beta: f64) -> f64 {
        let field = Field {
            declination,
            inclination: self.prediction.inclination,
            intensity: self.prediction.intensity,
        };
        let pose = Pose {
            phi: phi + self.observation.circle_offset,
            beta,
            tilt_a: 0.0,
            tilt_b: 0.0,
        };
        sensor_output(&field.vector(), &pose, &InstrumentErrors::default())
    }

    /// Returns the axis correction (Δφ, Δβ) that would bring reading `m` to the null, from the
    /// slope of the predicted field's output.
    fn correction(&self, index: usize, m: &Measurement) -> (f64, f64) {
        let output =
            |phi: f64, beta: f64| self.predicted_output(self.prediction.declination, phi, beta);
        let h = 1e-5;
        match Position::ALL[index].kind() {
            Kind::Declination => {
                let slope = (output(m.phi + h, m.beta) - output(m.phi - h, m.beta)) / (2.0 * h);
                (-m.s_nt / slope, 0.0)
            }
            Kind::Inclination => {
                let slope = (output(m.phi, m.beta + h) - output(m.phi, m.beta - h)) / (2.0 * h);
                (0.0, -m.s_nt / slope)
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn on_measured(
        &mut self,
        set: usize,
        index: usize,
        taken: usize,
        corrections: usize,
        moves: usize,
        target: (f64, f64),
        m: Measurement,
    ) -> Action {
        let position = Position::ALL[index];
        let out_of_range =
            m.saturated || !m.s_nt.is_finite() || m.s_nt.abs() > self.plan.linear_range_nt;
        let (limit, needs_correction) = match self.plan.strategy {
            Strategy::NearZero => (self.plan.max_repoints, out_of_range),
            Strategy::IterateToNull {
                tolerance,
                max_iterations,
            } => {
                let f = self.prediction.intensity;
                let scale = match position.kind() {
                    Kind::Declination => f * self.prediction.inclination.cos().abs(),
                    Kind::Inclination => f,
                };
                let tolerance_nt = scale * tolerance.sin();
                (max_iterations, out_of_range || m.s_nt.abs() > tolerance_nt)
            }
        };
        if needs_correction {
            if out_of_range {
                self.observation.rejected_readings += 1;
                self.notes.push(Note::Repoint {
                    position,
                    s_nt: if m.saturated { f64::NAN } else { m.s_nt },
                });
            }
            if corrections >= limit {
                return self.fail(match self.plan.strategy {
                    Strategy::IterateToNull { .. } if !out_of_range => SequenceError::NoNull {
                        position,
                        iterations: corrections,
                        s_nt: m.s_nt,
                    },
                    _ => SequenceError::OutOfLinearRange {
                        position,
                        s_nt: m.s_nt,
                        repoints: corrections,
                        range_nt: self.plan.linear_range_nt,
                    },
                });
            }
            let (dphi, dbeta) = if out_of_range && m.saturated {
                // A saturated reading says nothing about the residual: go back to the target.
                (wrap_pi(target.0 - m.phi), wrap_pi(target.1 - m.beta))
            } else {
                self.correction(index, &m)
            };
            self.phase = Phase::Position {
                set,
                index,
                taken,
                corrections: corrections + 1,
                moves: moves + 1,
                target,
            };
            return self.move_to(m.phi + dphi, m.beta + dbeta);
        }
        let reading = PositionReading {
            position,
            measurement: m,
            moves,
            scale: false,
        };
        self.current.readings.push(reading);
        self.notes.push(Note::Reading { set, reading });
        if taken + 1 < self.plan.readings_per_position {
            self.phase = Phase::Position {
                set,
                index,
                taken: taken + 1,
                corrections,
                moves: 0,
                target,
            };
            return Action::Measure { position, set };
        }
        if self.plan.scale_offset != 0.0 && matches!(position, Position::D1 | Position::I1) {
            // Turn the working axis only (the other one stays where it stopped), towards the
            // null and across it: the offset reading is then never farther from the null than
            // the offset itself, which keeps it inside the linear range.
            let (dphi, dbeta) = self.correction(index, &m);
            let toward = |c: f64| if c < 0.0 { -1.0 } else { 1.0 };
            let delta = self.plan.scale_offset.abs();
            let (phi, beta) = match position.kind() {
                Kind::Declination => (m.phi + toward(dphi) * delta, m.beta),
                Kind::Inclination => (m.phi, m.beta + toward(dbeta) * delta),
            };
            self.phase = Phase::ScaleReading { set, index };
            return self.move_to(phi, beta);
        }
        self.next_position(set, index)
    }

    /// Keeps the scale reading and goes on. A scale reading outside the fluxgate's linear
    /// range is left out; the set's scale value then comes from its other scale reading, or
    /// is the assumed one.
    fn on_scale_measured(&mut self, set: usize, index: usize, m: Measurement) -> Action {
        let position = Position::ALL[index];
        if m.saturated || !m.s_nt.is_finite() || m.s_nt.abs() > self.plan.linear_range_nt {
            self.observation.rejected_readings += 1;
            self.notes.push(Note::ScaleReadingSkipped {
                position,
                s_nt: if m.saturated { f64::NAN } else { m.s_nt },
            });
        } else {
            let reading = PositionReading {
                position,
                measurement: m,
                moves: 1,
                scale: true,
            };
            self.current.readings.push(reading);
            self.notes.push(Note::Reading { set, reading });
        }
        self.next_position(set, index)
    }

    /// Goes on after the last reading of position `index`: to the next position of its half,
    /// the inverted mark (after the first D half), the other half, the next set, or the park.
    fn next_position(&mut self, set: usize, index: usize) -> Action {
        self.remaining.retain(|&stop| stop != Stop::Position(index));
        if self.plan.order == Order::OneTour {
            return self.next_in_set_tour(set, index);
        }
        if !self.remaining.is_empty() {
            return self.continue_tour(set);
        }
        if Position::ALL[index].kind() == Kind::Declination {
            if set == 0 {
                return self.start_mark_stage(Face::Inverted, Stage::Fine);
            }
            self.update_declination();
            return self.start_half(set, Kind::Inclination, None);
        }
        self.update_inclination();
        self.observation
            .sets
            .push(std::mem::take(&mut self.current));
        if set + 1 < self.plan.sets {
            return self.start_half(set + 1, Kind::Declination, None);
        }
        self.phase = Phase::Parking(None);
        self.park()
    }

    /// Goes on in [`Order::OneTour`] after the last reading of position `index`. It refines the
    /// prediction (D once the set's four D readings are in, I with every I reading), then goes
    /// to the tour's next stop, the next set, or the park.
    fn next_in_set_tour(&mut self, set: usize, index: usize) -> Action {
        match Position::ALL[index].kind() {
            Kind::Declination => self.update_declination(),
            Kind::Inclination => self.update_inclination(),
        }
        self.go_on_in_set_tour(set)
    }

    /// Goes on in [`Order::OneTour`] to the tour's next stop or, with none left, to the next
    /// set or the park.
    fn go_on_in_set_tour(&mut self, set: usize) -> Action {
        if !self.remaining.is_empty() {
            return self.continue_tour(set);
        }
        self.observation
            .sets
            .push(std::mem::take(&mut self.current));
        if set + 1 < self.plan.sets {
            return self.start_set_tour(set + 1);
        }
        self.phase = Phase::Parking(None);
        self.park()
    }

    /// Points the I positions into the meridian the set's four D readings have found. Until
    /// all four are read the prediction stands: the sensor offset, the collimation and ε·Z
    /// enter each D reading with its own sign and cancel only in the four together (the
    /// simulated probe's ε·Z alone is 1.5′ of D in one reading), while the prediction is
    /// better than that on every night but the first, and an I position needs the meridian
    /// only to second order anyway.
    fn update_declination(&mut self) {
        let readings: Vec<&PositionReading> = self
            .current
            .readings
            .iter()
            .filter(|r| r.position.kind() == Kind::Declination && !r.scale)
            .collect();
        let all_four = Position::ALL
            .iter()
            .filter(|p| p.kind() == Kind::Declination)
            .all(|p| readings.iter().any(|r| r.position == *p));
        if all_four {
            self.prediction.declination = wrap_pi(circular_mean(
                readings
                    .iter()
                    .map(|r| self.declination_seen(&r.measurement)),
            ));
        }
    }

    /// Returns the declination for which the predicted field gives reading `m` where the axes
    /// stood. It uses the forward model at the measured pose, so that the elevation's stop
    /// error, which tilts a D position's sensor into Z (10′ of β is 15′ of D at I = 57°), is
    /// accounted for. The sensor offset and the collimation are not; they cancel in the mean of
    /// the four D readings.
    fn declination_seen(&self, m: &Measurement) -> f64 {
        let output = |declination: f64| self.predicted_output(declination, m.phi, m.beta);
        let (d, h) = (self.prediction.declination, 1e-5);
        let slope = (output(d + h) - output(d - h)) / (2.0 * h);
        d + (m.s_nt - output(d)) / slope
    }

    /// Refines the predicted inclination from the set's I readings so far.
    fn update_inclination(&mut self) {
        let f = self.prediction.intensity;
        let i0 = self.prediction.inclination;
        let d = self.prediction.declination;
        let readings: Vec<&PositionReading> = self
            .current
            .readings
            .iter()
            .filter(|r| r.position.kind() == Kind::Inclination && !r.scale)
            .collect();
        if readings.is_empty() {
            return;
        }
        let sign = |p: Position| match p {
            Position::I1 | Position::I4 => 1.0,
            _ => -1.0,
        };
        let n = readings.len() as f64;
        let mut di = 0.0;
        for r in &readings {
            let (_, dbeta) = r.position.deviation(
                r.measurement.phi + self.observation.circle_offset,
                r.measurement.beta,
                d,
                i0,
            );
            let beta_sign = match r.position {
                Position::I1 | Position::I2 => -1.0,
                _ => 1.0,
            };
            di += beta_sign * dbeta / n - sign(r.position) * r.measurement.s_nt / (n * f);
        }
        self.prediction.inclination = i0 + di;
    }
}
