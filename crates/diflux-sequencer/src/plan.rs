//! What the sequence is asked to do.

use diflux_model::angles::{wrap_pi, wrap_tau};
use std::f64::consts::{PI, TAU};

/// How each position is approached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Strategy {
    /// One move to the predicted null; read where the axes are and what the fluxgate sees.
    NearZero,
    /// Conventional: move, read, correct, until the residual says the sensor is within
    /// `tolerance` of the null (|S| ≤ H·sin(tolerance) in D, F·sin(tolerance) in I, with the
    /// predicted field), as the zero method needs when it neglects the residual.
    IterateToNull {
        /// Angle from the null accepted as null (radians).
        tolerance: f64,
        /// Corrections allowed per position before giving up.
        max_iterations: usize,
    },
}

/// In which order a set visits its positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Order {
    /// The four D positions, then the four I positions pointed into the meridian the D half
    /// just found; the first set's D half comes between the mark's two faces. Each half in the
    /// order that slews least. The conventional zero method needs this order: it nulls I in
    /// the meridian it found by nulling D.
    #[default]
    Halves,
    /// All eight positions (and, in the first set, the inverted mark) in the one order that
    /// slews least. The I positions reached before the set's fourth D reading are pointed
    /// from the prediction: an I position needs the meridian only to second order (1° off
    /// moves its null by F·sin I·cos I·(1°)²/2, 3.5 nT at I = 57°), and the near-zero reading
    /// measures whatever is left.
    OneTour,
}

/// The azimuth mark and how to find it. Each face is scanned first across the narrow fine
/// window around the expected reading; only when that scan shows no peak does the wide scan
/// follow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkPlan {
    /// True azimuth of the mark (radians).
    pub azimuth: f64,
    /// Raw circle reading where the mark is expected in the upright face (radians).
    pub expected_circle: f64,
    /// Raw circle reading where the mark is expected in the inverted face (radians), when
    /// known (last night's); otherwise `expected_circle + π`.
    pub expected_inverted: Option<f64>,
    /// Half width of the fine scan either side of the expected reading (radians).
    pub fine_half_width: f64,
    /// Points of the fine scan; 0 goes straight to the wide scan.
    pub fine_steps: usize,
    /// Half width of the wide scan either side of the expected reading (radians).
    pub half_width: f64,
    /// Points per wide scan (odd numbers centre one on the expected reading).
    pub steps: usize,
    /// Weakest return signal accepted as the mark (detector units).
    pub min_signal: f64,
}

/// Where each axis's travel ends (raw circle angle, radians): a controller that positions
/// within one turn never turns through that angle, so a move across it goes the long way
/// round, unless its target lies within `end_zone` beyond the end: the axis then stops at
/// the end, on the side it came from. `None`: the axis turns either way.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Travel {
    /// End of the vertical axis's travel (φ).
    pub phi_end: Option<f64>,
    /// End of the horizontal axis's travel (β).
    pub beta_end: Option<f64>,
    /// How far beyond an end (radians) a target is still stopped at the end.
    pub end_zone: f64,
}

/// One axis's move as [`Travel`] lets it turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Turn {
    /// How far the axis turns (radians, ≥ 0).
    pub angle: f64,
    /// Where it comes to rest (raw circle, radians): the target, or the end of the travel.
    /// An axis at rest on the end is on one side of it, and its next move starts from
    /// there: the upper side is written a hair below the end.
    pub rest: f64,
}

/// How far below the end (radians) an axis at rest on the end's upper side is written.
const UPPER_SIDE: f64 = 1e-12;

impl Travel {
    /// The vertical axis's move from `from` to `to`.
    pub fn phi_turn(&self, from: f64, to: f64) -> Turn {
        self.turn(from, to, self.phi_end)
    }

    /// The horizontal axis's move from `from` to `to`.
    pub fn beta_turn(&self, from: f64, to: f64) -> Turn {
        self.turn(from, to, self.beta_end)
    }

    fn turn(&self, from: f64, to: f64, end: Option<f64>) -> Turn {
        let to_go = wrap_pi(to - from);
        let Some(end) = end else {
            return Turn {
                angle: to_go.abs(),
                rest: to,
            };
        };
        // Angles from the end, [0, 2π): the axis turns straight between them.
        let from = wrap_tau(from - end);
        let goal = from + to_go;
        let (reached, rest) = if (-self.end_zone..0.0).contains(&goal) {
            (0.0, end)
        } else if (TAU..TAU + self.end_zone).contains(&goal) {
            (TAU, end - UPPER_SIDE)
        } else {
            (wrap_tau(goal), to)
        };
        Turn {
            angle: (reached - from).abs(),
            rest,
        }
    }
}

/// One night's plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Complete D+I sets.
    pub sets: usize,
    /// Readings taken at each position without moving.
    pub readings_per_position: usize,
    /// Fluxgate linear range (nT): beyond it the reading is not used and the axis re-points.
    pub linear_range_nt: f64,
    /// Re-points allowed per position in the near-zero strategy.
    pub max_repoints: usize,
    /// Turn of the working axis (φ in D, β in I; radians) for one extra reading after D1 and
    /// after I1 of every set, which measures the fluxgate's scale value; 0 for none.
    pub scale_offset: f64,
    /// The strategy.
    pub strategy: Strategy,
    /// The order of a set's positions.
    pub order: Order,
    /// The mark.
    pub mark: MarkPlan,
    /// Where to park (raw circle φ, β), radians.
    pub park: (f64, f64),
    /// Where the axes' travel ends, for the order of the positions.
    pub travel: Travel,
}

impl Plan {
    /// A plan with the project's defaults around a mark plan.
    pub fn with_mark(mark: MarkPlan) -> Self {
        Self {
            sets: 1,
            readings_per_position: 1,
            linear_range_nt: 1000.0,
            max_repoints: 2,
            scale_offset: 0.0,
            strategy: Strategy::NearZero,
            order: Order::Halves,
            mark,
            park: (0.0, PI / 2.0),
            travel: Travel::default(),
        }
    }
}

/// The field expected at observation time: last night's baselines plus the variometer now,
/// or the configured values on the very first night.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Declination (radians).
    pub declination: f64,
    /// Inclination (radians).
    pub inclination: f64,
    /// Total intensity (nT).
    pub intensity: f64,
}
