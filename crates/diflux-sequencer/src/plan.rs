//! The plan of one observation: what the sequence is asked to do, and how the axes may turn.

use diflux_model::angles::{wrap_pi, wrap_tau};
use std::f64::consts::{PI, TAU};

/// How each position is approached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Strategy {
    /// Moves once to the predicted null and reads the axes and the fluxgate wherever they
    /// stopped; the reduction accounts for the residual.
    NearZero,
    /// The conventional strategy: moves, reads and corrects until the residual shows the
    /// sensor within `tolerance` of the null (|S| ≤ H·sin(tolerance) in D, F·sin(tolerance) in
    /// I, with the predicted field). The zero method needs this, since it neglects the
    /// residual.
    IterateToNull {
        /// How far from the null (radians) the sensor may be and count as at the null.
        tolerance: f64,
        /// How many corrections a position may take before the sequence gives up.
        max_iterations: usize,
    },
}

/// The order in which a set visits its positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Order {
    /// Visits the four D positions, then the four I positions, pointed into the meridian the
    /// D half has just found; the first set's D half comes between the mark's two faces. Each
    /// half goes in the order that slews least. The conventional zero method needs this
    /// order: it nulls I in the meridian it found by nulling D.
    #[default]
    Halves,
    /// Visits all eight positions (and, in the first set, both faces of the mark) in the one
    /// order that slews least. The I positions reached before the set's fourth D reading are
    /// pointed from the prediction. That is good enough: an I position needs the meridian
    /// only to second order (1° off moves its null by F·sin I·cos I·(1°)²/2, 3.5 nT at
    /// I = 57°), and the near-zero reading measures whatever is left.
    OneTour,
}

/// The azimuth mark and how to find it.
///
/// Each face is scanned first across the narrow fine window around the expected reading;
/// only when that scan shows no peak does the wide scan follow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkPlan {
    /// True azimuth of the mark (radians).
    pub azimuth: f64,
    /// Raw circle reading where the mark is expected in the upright face (radians).
    pub expected_circle: f64,
    /// Raw circle reading where the mark is expected in the inverted face (radians), when it
    /// is known (last night's); `None` expects it at `expected_circle + π`.
    pub expected_inverted: Option<f64>,
    /// Half width of the fine scan either side of the expected reading (radians).
    pub fine_half_width: f64,
    /// Number of points of the fine scan; 0 goes straight to the wide scan.
    pub fine_steps: usize,
    /// Half width of the wide scan either side of the expected reading (radians).
    pub half_width: f64,
    /// Number of points of the wide scan (an odd number puts one on the expected reading).
    pub steps: usize,
    /// Weakest return signal accepted as the mark (detector units).
    pub min_signal: f64,
}

/// Where each axis's travel ends, and so which way a move may turn.
///
/// An end is a raw circle angle (radians). A motor controller that positions within one turn
/// never turns through it, so a move across the end goes the long way round. The exception
/// is a target less than `end_zone` beyond the end: the axis then stops at the end, on the
/// side it came from. An end of `None` lets the axis turn either way.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Travel {
    /// End of the vertical axis's travel (φ, raw circle).
    pub phi_end: Option<f64>,
    /// End of the horizontal axis's travel (β, raw circle).
    pub beta_end: Option<f64>,
    /// How far beyond an end (radians) a target may lie and still be stopped at the end,
    /// instead of reached the long way round.
    pub end_zone: f64,
}

/// One axis's move, turning the way its [`Travel`] allows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Turn {
    /// How far the axis turns (radians, ≥ 0).
    pub angle: f64,
    /// Where the axis comes to rest (raw circle, radians): the target, or the end of the
    /// travel. An axis resting on the end is on one side of it, and its next move starts from
    /// that side; resting on the upper side is written as a hair below the end.
    pub rest: f64,
}

/// How far below the end (radians) the rest of an axis on the end's upper side is written,
/// so that its next move starts from that side.
const UPPER_SIDE: f64 = 1e-12;

impl Travel {
    /// Returns how the vertical axis turns from `from` to `to` (raw circle, radians).
    pub fn phi_turn(&self, from: f64, to: f64) -> Turn {
        self.turn(from, to, self.phi_end)
    }

    /// Returns how the horizontal axis turns from `from` to `to` (raw circle, radians).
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

/// The plan of one night's observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Number of complete D+I sets.
    pub sets: usize,
    /// Number of readings taken at each position without moving.
    pub readings_per_position: usize,
    /// The fluxgate's linear range (nT): a reading beyond it is not used, and the axis
    /// re-points.
    pub linear_range_nt: f64,
    /// How many re-points a position may take in the near-zero strategy.
    pub max_repoints: usize,
    /// How far (radians) the working axis (φ in D, β in I) turns for one extra reading after
    /// D1 and after I1 of every set, which measures the fluxgate's scale value; 0 takes no
    /// scale readings.
    pub scale_offset: f64,
    /// How each position is approached.
    pub strategy: Strategy,
    /// The order in which a set visits its positions.
    pub order: Order,
    /// The azimuth mark and how to scan for it.
    pub mark: MarkPlan,
    /// Where to park: raw circle (φ, β), radians.
    pub park: (f64, f64),
    /// Where the axes' travel ends, which the order of the positions takes into account.
    pub travel: Travel,
}

impl Plan {
    /// Returns a plan for `mark` with the project's defaults for everything else.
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

/// The field expected at observation time, from which the positions are pointed: the last
/// good baselines applied to the variometer's values now, or the configured values on the
/// very first night.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Declination (radians).
    pub declination: f64,
    /// Inclination (radians).
    pub inclination: f64,
    /// Total intensity (nT).
    pub intensity: f64,
}
