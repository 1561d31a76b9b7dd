//! MagPy's DI text format for manual measurements, and its conversion to a set of the reduce
//! format v1 (`crate::setfile::SetFile`) with every reading's position labelled.
//!
//! A file has `#` header lines (`# Abs-Key: value`), `Miren:` and one line of eight mark
//! readings, `Positions:` and one line per reading (`YYYY-MM-DD_HH:MM:SS horizontal vertical
//! residual`: eight D readings, eight I readings, an optional scale-value reading), `PPM:` and
//! optional F readings with times, and `Result:`. Angles are in the unit of `Abs-TheoUnit`
//! (`deg` or `gon`); vertical angles are zenith distances. The conventions of the conversion
//! are in `docs/formats.md`.

use crate::columns::LayoutError;
use crate::setfile::{MarkFile, MarkReadingFile, ReadingFile, SetFile, VarValues, VariometerFile};
use crate::variometer::{VariometerError, VariometerSource};
use diflux_model::angles::{DEG, circular_mean, wrap_pi};
use diflux_model::{Field, Method, Orientation, Position, reduce};
use jiff::Timestamp;

/// Angle unit of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnit {
    /// Degrees.
    Deg,
    /// Gon (grad): 400 to the circle.
    Gon,
}

impl AngleUnit {
    /// Degrees per unit.
    pub fn to_deg(self) -> f64 {
        match self {
            AngleUnit::Deg => 1.0,
            AngleUnit::Gon => 0.9,
        }
    }
}

/// One line of the `Positions:` section, angles in the file's unit.
#[derive(Debug, Clone, PartialEq)]
pub struct DiReading {
    /// 1-based line in the file.
    pub line: usize,
    /// Time (UTC).
    pub time: Timestamp,
    /// Horizontal circle.
    pub horizontal: f64,
    /// Vertical circle, as zenith distance.
    pub vertical: f64,
    /// Fluxgate residual (nT).
    pub residual: f64,
}

/// One line of the `PPM:` section.
#[derive(Debug, Clone, PartialEq)]
pub struct PpmReading {
    /// 1-based line in the file.
    pub line: usize,
    /// Time (UTC).
    pub time: Timestamp,
    /// Total intensity (nT).
    pub f_nt: f64,
}

/// A parsed DI file.
#[derive(Debug, Clone, PartialEq)]
pub struct MagpyDi {
    /// Header items `Abs-Key` → value, in file order.
    pub header: Vec<(String, String)>,
    /// Angle unit.
    pub unit: AngleUnit,
    /// True azimuth of the mark, in the file's unit.
    pub azimuth_mark: f64,
    /// `Abs-DeltaF`, if given as a number.
    pub delta_f_nt: Option<f64>,
    /// The eight mark readings, in the file's unit.
    pub mark: [f64; 8],
    /// The readings: eight D, eight I, optionally a scale-value reading.
    pub positions: Vec<DiReading>,
    /// F readings.
    pub ppm: Vec<PpmReading>,
    /// Lines after `Result:`.
    pub result: Vec<String>,
}

impl MagpyDi {
    /// A header value by key (without `Abs-`).
    pub fn header_value(&self, key: &str) -> Option<&str> {
        let full = format!("Abs-{key}");
        self.header
            .iter()
            .find(|(k, _)| *k == full)
            .map(|(_, v)| v.as_str())
    }
}

/// A file that does not parse, with where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {reason}")]
pub struct ParseError {
    /// File name as given.
    pub file: String,
    /// 1-based line (0 for the file as a whole).
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

fn parse_time(s: &str) -> Result<Timestamp, String> {
    let (d, t) = s
        .split_once('_')
        .ok_or_else(|| format!("time \"{s}\" is not YYYY-MM-DD_HH:MM:SS"))?;
    let date: jiff::civil::Date = d
        .parse()
        .map_err(|e| format!("date \"{d}\" is not YYYY-MM-DD: {e}"))?;
    let time: jiff::civil::Time = t
        .parse()
        .map_err(|e| format!("time \"{t}\" is not HH:MM:SS: {e}"))?;
    jiff::tz::TimeZone::UTC
        .to_timestamp(jiff::civil::DateTime::from_parts(date, time))
        .map_err(|e| format!("{s}: {e}"))
}

fn number(s: &str, what: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("{what} \"{s}\" is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{what} \"{s}\" is not a finite number"))
    }
}

#[derive(PartialEq)]
enum Section {
    Header,
    Mark,
    Positions,
    Ppm,
    Result,
}

/// Parses the text of a DI file; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<MagpyDi, ParseError> {
    let err = |line: usize, reason: String| ParseError {
        file: file.to_string(),
        line,
        reason,
    };
    let mut header = Vec::new();
    let mut mark: Option<[f64; 8]> = None;
    let mut mark_line = 0;
    let mut positions = Vec::new();
    let mut ppm = Vec::new();
    let mut result = Vec::new();
    let mut section = Section::Header;
    let mut seen = [false; 4];
    for (k, raw) in text.lines().enumerate() {
        let n = k + 1;
        let line = raw.trim_end_matches('\r');
        let trimmed = line.trim();
        match trimmed {
            "Miren:" | "Positions:" | "PPM:" | "Result:" => {
                let (next, idx, prev) = match trimmed {
                    "Miren:" => (Section::Mark, 0, Section::Header),
                    "Positions:" => (Section::Positions, 1, Section::Mark),
                    "PPM:" => (Section::Ppm, 2, Section::Positions),
                    _ => (Section::Result, 3, Section::Ppm),
                };
                if seen[idx] || section != prev {
                    return Err(err(
                        n,
                        format!(
                            "\"{trimmed}\" out of place: sections are Miren:, Positions:, PPM:, Result: in this order, once each"
                        ),
                    ));
                }
                seen[idx] = true;
                section = next;
                continue;
            }
            _ => {}
        }
        if trimmed.is_empty() && section != Section::Result {
            continue;
        }
        match section {
            Section::Header => {
                let Some(body) = trimmed.strip_prefix('#') else {
                    return Err(err(
                        n,
                        format!("expected a \"#\" header line or \"Miren:\", found \"{trimmed}\""),
                    ));
                };
                let body = body.trim();
                if let Some((key, value)) = body.split_once(':') {
                    header.push((key.trim().to_string(), value.trim().to_string()));
                } else if !body.is_empty() {
                    header.push((body.to_string(), String::new()));
                }
            }
            Section::Mark => {
                if mark.is_some() {
                    return Err(err(n, "Miren: has one line of eight mark readings".into()));
                }
                let values: Vec<&str> = trimmed.split_whitespace().collect();
                if values.len() != 8 {
                    return Err(err(
                        n,
                        format!(
                            "Miren: needs eight mark readings (two per face, before and after), found {}",
                            values.len()
                        ),
                    ));
                }
                let mut m = [0.0; 8];
                for (j, v) in values.iter().enumerate() {
                    m[j] = number(v, &format!("mark reading {}", j + 1)).map_err(|e| err(n, e))?;
                }
                mark = Some(m);
                mark_line = n;
            }
            Section::Positions => {
                let t: Vec<&str> = trimmed.split_whitespace().collect();
                if t.len() != 4 {
                    return Err(err(
                        n,
                        format!(
                            "a reading is: time horizontal vertical residual; found {} fields",
                            t.len()
                        ),
                    ));
                }
                positions.push(DiReading {
                    line: n,
                    time: parse_time(t[0]).map_err(|e| err(n, e))?,
                    horizontal: number(t[1], "horizontal angle").map_err(|e| err(n, e))?,
                    vertical: number(t[2], "vertical angle").map_err(|e| err(n, e))?,
                    residual: number(t[3], "residual").map_err(|e| err(n, e))?,
                });
            }
            Section::Ppm => {
                let t: Vec<&str> = trimmed.split_whitespace().collect();
                if t.len() != 2 {
                    return Err(err(
                        n,
                        format!("an F reading is: time value; found {} fields", t.len()),
                    ));
                }
                let f = number(t[1], "F").map_err(|e| err(n, e))?;
                if !(10_000.0..=100_000.0).contains(&f) {
                    return Err(err(n, format!("F {f} nT is outside 10000-100000 nT")));
                }
                ppm.push(PpmReading {
                    line: n,
                    time: parse_time(t[0]).map_err(|e| err(n, e))?,
                    f_nt: f,
                });
            }
            Section::Result => result.push(line.to_string()),
        }
    }
    let missing = ["Miren:", "Positions:", "PPM:", "Result:"];
    if let Some(idx) = seen.iter().position(|s| !s) {
        // PPM: and Result: close the file; a file without them is cut short.
        return Err(err(
            text.lines().count(),
            format!("section \"{}\" is missing", missing[idx]),
        ));
    }
    let get = |key: &str| {
        header
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v): &(String, String)| v.clone())
    };
    let unit = match get("Abs-TheoUnit").as_deref() {
        Some("deg") => AngleUnit::Deg,
        Some("gon") => AngleUnit::Gon,
        Some(other) => {
            return Err(err(
                0,
                format!("Abs-TheoUnit \"{other}\" is neither \"deg\" nor \"gon\""),
            ));
        }
        None => {
            return Err(err(
                0,
                "no \"# Abs-TheoUnit:\" line: the angle unit is not known".into(),
            ));
        }
    };
    let azimuth_mark = match get("Abs-AzimuthMark") {
        Some(v) => number(&v, "Abs-AzimuthMark").map_err(|e| err(0, e))?,
        None => {
            return Err(err(
                0,
                "no \"# Abs-AzimuthMark:\" line: the mark's azimuth is needed".into(),
            ));
        }
    };
    let delta_f_nt = get("Abs-DeltaF").and_then(|v| v.parse::<f64>().ok());
    let mark = mark.ok_or_else(|| err(mark_line.max(1), "Miren: has no mark readings".into()))?;
    if positions.len() < 16 || positions.len() > 17 {
        return Err(err(
            positions.last().map(|p| p.line).unwrap_or(0),
            format!(
                "{} readings: a set has eight D and eight I readings and optionally a scale-value reading",
                positions.len()
            ),
        ));
    }
    Ok(MagpyDi {
        header,
        unit,
        azimuth_mark,
        delta_f_nt,
        mark,
        positions,
        ppm,
        result,
    })
}

/// Reads and parses a DI file.
pub fn read(path: &std::path::Path) -> Result<MagpyDi, ParseError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ParseError {
        file: name.clone(),
        line: 0,
        reason: format!("cannot read: {e}"),
    })?;
    parse(&text, &name)
}

/// Which mark readings were taken in the face of the D readings with zenith distance 90°.
///
/// The file does not say: `Miren:` holds two readings per face, before (1-4) and after (5-8)
/// the D readings, as `f f g g f f g g`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkFace {
    /// Readings 1, 2, 5, 6 are in that face.
    FirstPair,
    /// Readings 3, 4, 7, 8 are in that face.
    SecondPair,
    /// The face that puts D within ±90° of north: MagPy's own rule.
    DeclinationWithin90,
}

/// Where F comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarSource {
    /// The file's `PPM:` readings if there are any, else the variometer's F column.
    Auto,
    /// The file's `PPM:` readings, carried to each reading's time with the variometer.
    DiFile,
    /// The variometer files' F column at each reading's time.
    Variometer,
}

/// How the variometer's three vector columns are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarioOrientation {
    /// By the column letters, in any order ([`crate::columns`]).
    AsNamed,
    /// HEZ: confirms letters that name HEZ, reads letters that name nothing as h, e, z;
    /// letters that name XYZ are refused.
    Hez,
    /// XYZ, as [`VarioOrientation::Hez`] the other way round.
    Xyz,
}

impl VarioOrientation {
    /// The override, if one is given.
    pub fn given(self) -> Option<Orientation> {
        match self {
            VarioOrientation::AsNamed => None,
            VarioOrientation::Hez => Some(Orientation::Hez),
            VarioOrientation::Xyz => Some(Orientation::Xyz),
        }
    }
}

/// How the eight I readings get their positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IPositions {
    /// From their angles: the horizontal angle gives the face (north or south of the
    /// magnetic meridian), the vertical angle the position in that face; each of I1-I4 must
    /// come twice.
    ByAngles,
    /// By their order in the file, as MagPy takes them: the pairs are I1, I2, I4, I3 and the
    /// horizontal angles are ignored (each reading is put in the meridian of its face).
    ByOrder,
}

/// The positions of the eight I readings in file order under [`IPositions::ByOrder`]: the
/// zenith distances MagPy's reduction assumes for each pair (I, 180° + I, 360° − I,
/// 180° − I) are those of I1, I2, I4 and I3.
pub const I_POSITIONS_BY_ORDER: [Position; 8] = [
    Position::I1,
    Position::I1,
    Position::I2,
    Position::I2,
    Position::I4,
    Position::I4,
    Position::I3,
    Position::I3,
];

/// Choices of an import.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImportOptions {
    /// S = sign × residual: +1 when a positive residual means the field has a positive
    /// component along the telescope's line of sight (MagPy's default `residualsign`).
    pub residual_sign: f64,
    /// Mark face.
    pub mark_face: MarkFace,
    /// Source of F.
    pub scalar: ScalarSource,
    /// Variometer orientation.
    pub orientation: VarioOrientation,
    /// Pier difference; `None` takes `Abs-DeltaF` from the file (0 when absent).
    pub delta_f_nt: Option<f64>,
    /// Measure the fluxgate scale value with the file's scale-value reading, when it has one
    /// that allows it; otherwise the scale value is taken as 1.
    pub scale_reading: bool,
    /// How the I readings get their positions.
    pub i_positions: IPositions,
    /// `max_residual_nT` of the set; `None` keeps the format's default.
    pub max_residual_nt: Option<f64>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            residual_sign: 1.0,
            mark_face: MarkFace::DeclinationWithin90,
            scalar: ScalarSource::Auto,
            orientation: VarioOrientation::AsNamed,
            delta_f_nt: None,
            scale_reading: true,
            i_positions: IPositions::ByAngles,
            max_residual_nt: None,
        }
    }
}

/// Where in the file a refused reading is: its position in `Positions:` counted from 1, and
/// its line.
fn place(reading: Option<usize>, line: usize) -> String {
    match reading {
        Some(n) => format!("reading {n} (line {line})"),
        None => format!("line {line}"),
    }
}

/// Why a file cannot become a set.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A reading that is not where the format puts it.
    #[error("{}: {reason}", place(*.reading, *.line))]
    Reading {
        /// Its position in `Positions:`, counted from 1, when one reading is at fault.
        reading: Option<usize>,
        /// 1-based line of the DI file.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The variometer cannot give a value.
    #[error("variometer at line {line}: {source}")]
    Variometer {
        /// DI file line whose time needed it.
        line: usize,
        /// Why.
        source: VariometerError,
    },
    /// No F anywhere.
    #[error("no F: the file has no PPM: readings and the variometer no F column")]
    NoScalar,
    /// Variometer columns that do not agree with the orientation asked for.
    #[error("variometer: {0}")]
    Orientation(#[from] LayoutError),
    /// The intermediate set does not reduce.
    #[error("the set does not reduce: {0}")]
    Reduce(#[from] crate::setfile::SetFileError),
    /// The model refuses the intermediate set.
    #[error("the set does not reduce: {0}")]
    Model(#[from] diflux_model::ReduceError),
}

/// What the import decided, for the report of a manual set.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// The mark face used (never `DeclinationWithin90`: the one that rule chose).
    pub mark_face: MarkFace,
    /// Circle offset: true azimuth minus circle reading (degrees).
    pub circle_offset_deg: f64,
    /// Circle reading of magnetic north from the D readings, first estimate (degrees).
    pub meridian_circle_deg: f64,
    /// Whether the I readings' horizontal angles were relative to the magnetic meridian.
    pub i_relative_to_meridian: bool,
    /// How the I readings got their positions.
    pub i_positions: IPositions,
    /// Where F came from (never `Auto`).
    pub scalar: ScalarSource,
    /// Orientation given to the variometer values.
    pub orientation: Orientation,
    /// The file's scale-value reading, as a reading of the set (in the set, marked as a
    /// scale reading, when [`ImportReport::scale_note`] is `None`).
    pub scale_reading: Option<ReadingFile>,
    /// Why the file's scale-value reading does not measure the scale value, when it does not.
    pub scale_note: Option<String>,
}

/// A DI reading with everything the set needs, angles in degrees.
struct Prepared {
    /// Position in `Positions:`, counted from 1.
    number: usize,
    line: usize,
    time: Timestamp,
    circle: f64,
    beta: f64,
    s_nt: f64,
    var: [f64; 3],
    kind: char,
}

impl Prepared {
    fn refuse(&self, reason: String) -> ImportError {
        ImportError::Reading {
            reading: Some(self.number),
            line: self.line,
            reason,
        }
    }
}

fn face_inverted(r: &Prepared, unit: AngleUnit) -> Result<bool, ImportError> {
    let b = wrap_pi(r.beta * DEG) / DEG;
    if b.abs() < 30.0 {
        Ok(false)
    } else if b.abs() > 150.0 {
        Ok(true)
    } else {
        let (up, down) = match unit {
            AngleUnit::Deg => ("90", "270"),
            AngleUnit::Gon => ("100", "300"),
        };
        Err(r.refuse(format!(
            "a D reading's vertical angle is {up} or {down} {}; this one, {}, is {:.3}° from \
             either",
            unit.name(),
            unit.show(90.0 - r.beta),
            90.0 - b.abs(),
        )))
    }
}

impl AngleUnit {
    /// The unit's name as the files write it.
    pub fn name(self) -> &'static str {
        match self {
            AngleUnit::Deg => "deg",
            AngleUnit::Gon => "gon",
        }
    }

    /// An angle in degrees, written in this unit.
    fn show(self, deg: f64) -> String {
        format!("{:.4} {}", wrap360(deg) / self.to_deg(), self.name())
    }
}

fn wrap360(x: f64) -> f64 {
    x.rem_euclid(360.0)
}

fn label_d(
    readings: &[Prepared],
    residual_sign: f64,
    unit: AngleUnit,
) -> Result<Vec<Position>, ImportError> {
    // The sensor axis' azimuth on the circle: the line of sight, turned 180° when inverted.
    let axes: Vec<(f64, bool)> = readings
        .iter()
        .map(|r| {
            let inv = face_inverted(r, unit)?;
            Ok((r.circle + if inv { 180.0 } else { 0.0 }, inv))
        })
        .collect::<Result<_, ImportError>>()?;
    // MagPy gives the first two D readings the sign +1 in asin(res/H): with S = +res they
    // point magnetic east (see docs/formats.md).
    let east = axes[0].0 + if residual_sign > 0.0 { 0.0 } else { 180.0 };
    let labels: Vec<Position> = axes
        .iter()
        .map(|&(a, inv)| {
            let is_east = wrap_pi((a - east) * DEG).abs() < std::f64::consts::FRAC_PI_2;
            match (is_east, inv) {
                (true, false) => Position::D1,
                (false, false) => Position::D2,
                (true, true) => Position::D3,
                (false, true) => Position::D4,
            }
        })
        .collect();
    for p in Position::ALL[..4].iter() {
        if labels.iter().filter(|l| *l == p).count() != 2 {
            return Err(ImportError::Reading {
                reading: None,
                line: readings[0].line,
                reason: format!(
                    "the D readings 1-8 give positions {}: each of D1-D4 needs two, and {p} ({}) \
                     has {}",
                    names(&labels),
                    p.describe(),
                    labels.iter().filter(|l| *l == p).count()
                ),
            });
        }
    }
    Ok(labels)
}

fn names(labels: &[Position]) -> String {
    labels
        .iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

fn label_i(phi_rel_deg: f64, beta_deg: f64) -> Position {
    let north = wrap_pi(phi_rel_deg * DEG).abs() < std::f64::consts::FRAC_PI_2;
    let b = wrap360(beta_deg);
    match (north, b < 180.0) {
        (true, true) => Position::I1,
        (true, false) => Position::I2,
        (false, false) => Position::I3,
        (false, true) => Position::I4,
    }
}

fn north_face(p: Position) -> bool {
    matches!(p, Position::I1 | Position::I2)
}

/// The circle readings and positions of the I readings (`readings[8..]`, the scale-value
/// reading included); `meridian_at(k)` is the circle reading of magnetic north at reading k.
fn place_i(
    readings: &[Prepared],
    meridian_at: &dyn Fn(usize) -> f64,
    i_relative: bool,
    rule: IPositions,
) -> Vec<(f64, Position)> {
    (8..readings.len())
        .map(|k| {
            let r = &readings[k];
            match rule {
                IPositions::ByAngles => {
                    let circle = if i_relative {
                        wrap360(r.circle + meridian_at(k))
                    } else {
                        r.circle
                    };
                    (circle, label_i(circle - meridian_at(k), r.beta))
                }
                IPositions::ByOrder => {
                    // The scale-value reading is turned from the last I reading's position.
                    let p = I_POSITIONS_BY_ORDER[(k - 8).min(7)];
                    let face = if north_face(p) { 0.0 } else { 180.0 };
                    (wrap360(meridian_at(k) + face), p)
                }
            }
        })
        .collect()
}

/// Refuses I positions that are not two per position, naming the readings whose horizontal
/// angle puts them in another position than their order in the file does.
fn check_i(readings: &[Prepared], labels: &[Position], unit: AngleUnit) -> Result<(), ImportError> {
    let labels = &labels[..8];
    if Position::ALL[4..]
        .iter()
        .all(|p| labels.iter().filter(|l| *l == p).count() == 2)
    {
        return Ok(());
    }
    let face = |p: Position| if north_face(p) { "north" } else { "south" };
    let odd: Vec<String> = labels
        .iter()
        .zip(I_POSITIONS_BY_ORDER)
        .enumerate()
        .filter(|(_, (got, order))| *got != order)
        .map(|(j, (got, order))| {
            let r = &readings[8 + j];
            format!(
                "reading {} (line {}): horizontal {} puts it in the {} face ({got}), its \
                 vertical {} and its place in the file make it {order} in the {} face",
                r.number,
                r.line,
                unit.show(r.circle),
                face(*got),
                unit.show(90.0 - r.beta),
                face(order),
            )
        })
        .collect();
    Err(ImportError::Reading {
        reading: None,
        line: readings[8].line,
        reason: format!(
            "the I readings' horizontal angles contradict their vertical angles: readings \
             9-16 give positions {}, and each of I1-I4 needs two; {}. MagPy takes the I \
             readings by their order in the file ({}) and ignores their horizontal angles: \
             import with the I positions by order (import-magpy --i-positions by-order) to \
             do the same",
            names(labels),
            odd.join("; "),
            names(&I_POSITIONS_BY_ORDER),
        ),
    })
}

fn var_values(o: Orientation, v: [f64; 3]) -> VarValues {
    match o {
        Orientation::Hez => VarValues {
            h: Some(v[0]),
            e: Some(v[1]),
            z: Some(v[2]),
            ..VarValues::default()
        },
        Orientation::Xyz => VarValues {
            x: Some(v[0]),
            y: Some(v[1]),
            z: Some(v[2]),
            ..VarValues::default()
        },
    }
}

/// The readings with their variometer values, angles in degrees, and the orientation.
fn prepare(
    di: &MagpyDi,
    vario: &mut dyn VariometerSource,
    options: &ImportOptions,
) -> Result<(Vec<Prepared>, Orientation), ImportError> {
    let u = di.unit.to_deg();
    let mut orientation = None;
    let mut prepared = Vec::with_capacity(di.positions.len());
    for (k, p) in di.positions.iter().enumerate() {
        let values = vario
            .vector_at(p.time)
            .map_err(|source| ImportError::Variometer {
                line: p.line,
                source,
            })?;
        if let Some(given) = options.orientation.given()
            && given != values.orientation
        {
            return Err(LayoutError::Contradicts {
                letters: crate::columns::spaced(&values.elements),
                named: crate::columns::orientation_name(values.orientation),
                given: crate::columns::orientation_name(given),
            }
            .into());
        }
        orientation = Some(values.orientation);
        prepared.push(Prepared {
            number: k + 1,
            line: p.line,
            time: p.time,
            circle: p.horizontal * u,
            // Zenith distance z: elevation β = 90° − z (z = 90° upright, 270° inverted).
            beta: 90.0 - p.vertical * u,
            s_nt: options.residual_sign * p.residual,
            var: values.vector,
            kind: if k < 8 { 'D' } else { 'I' },
        });
    }
    let orientation = orientation.ok_or(ImportError::Reading {
        reading: None,
        line: 0,
        reason: "no readings".into(),
    })?;
    Ok((prepared, orientation))
}

/// The circle reading of magnetic north from the labelled D readings.
fn meridian_of(d: &[Prepared], labels: &[Position]) -> f64 {
    circular_mean(d.iter().zip(labels).map(|(r, p)| {
        let axis = r.circle
            + if matches!(p, Position::D3 | Position::D4) {
                180.0
            } else {
                0.0
            };
        let east = matches!(p, Position::D1 | Position::D3);
        (axis + if east { -90.0 } else { 90.0 }) * DEG
    })) / DEG
}

/// The mark of `face` and its circle offset (degrees).
fn mark_of(di: &MagpyDi, face: MarkFace) -> Result<(MarkFile, f64), ImportError> {
    let u = di.unit.to_deg();
    // Readings 1, 2, 5, 6 in one face, 3, 4, 7, 8 in the other.
    let first = [0usize, 1, 4, 5];
    let readings: Vec<MarkReadingFile> = (0..8)
        .map(|j| {
            let upright = first.contains(&j) == (face == MarkFace::FirstPair);
            MarkReadingFile {
                phi_deg: di.mark[j] * u,
                beta_deg: if upright { 0.0 } else { 180.0 },
            }
        })
        .collect();
    let mark = MarkFile {
        azimuth_deg: di.azimuth_mark * u,
        readings,
    };
    let r: Vec<(f64, f64)> = mark
        .readings
        .iter()
        .map(|m| (m.phi_deg * DEG, m.beta_deg * DEG))
        .collect();
    let offset = diflux_model::mark::circle_offset(mark.azimuth_deg * DEG, &r)? / DEG;
    Ok((mark, offset))
}

/// The mark face the options ask for; MagPy's rule takes the one that puts D within ±90° of
/// north.
fn choose_face(di: &MagpyDi, face: MarkFace, meridian: f64) -> Result<MarkFace, ImportError> {
    Ok(match face {
        MarkFace::DeclinationWithin90 => {
            let (_, off) = mark_of(di, MarkFace::FirstPair)?;
            if wrap_pi((meridian + off) * DEG).abs() < std::f64::consts::FRAC_PI_2 {
                MarkFace::FirstPair
            } else {
                MarkFace::SecondPair
            }
        }
        f => f,
    })
}

/// The I reading a scale-value reading was turned from (0.03° to 0.5° away in β, the
/// nearest), or why there is none.
fn scale_reference(readings: &[Prepared]) -> Result<usize, String> {
    let scale = &readings[16];
    let distance = |k: usize| wrap_pi((readings[k].beta - scale.beta) * DEG).abs() / DEG;
    let k = (8..16)
        .filter(|&k| (0.03..0.5).contains(&distance(k)))
        .min_by(|&a, &b| distance(a).total_cmp(&distance(b)))
        .ok_or_else(|| {
            format!(
                "reading 17 (line {}) is not 0.03° to 0.5° from an I reading: no scale value \
                 (taken as 1)",
                scale.line
            )
        })?;
    let observed = scale.s_nt - readings[k].s_nt;
    if observed.abs() < 1.0 {
        return Err(format!(
            "reading 17 (line {}) changes the residual by {observed:.2} nT only: no scale \
             value (taken as 1)",
            scale.line
        ));
    }
    Ok(k)
}

/// Everything the two passes share.
struct Conversion<'a> {
    prepared: &'a [Prepared],
    orientation: Orientation,
    d_labels: &'a [Position],
    mark: &'a MarkFile,
    delta_f: f64,
    i_relative: bool,
    options: &'a ImportOptions,
}

impl Conversion<'_> {
    /// The set with each I reading on `meridian_at` its time and F per reading; the
    /// scale-value reading as a scale reading when `scale` names its reference I reading.
    fn build(
        &self,
        meridian_at: &dyn Fn(usize) -> f64,
        f: &[f64],
        scale: Option<usize>,
    ) -> (SetFile, Vec<Position>) {
        let i = place_i(
            self.prepared,
            meridian_at,
            self.i_relative,
            self.options.i_positions,
        );
        let mut positions = Vec::new();
        let mut readings = Vec::new();
        for (k, r) in self.prepared.iter().enumerate() {
            let (circle, position) = if r.kind == 'D' {
                (r.circle, self.d_labels[k])
            } else if k == 16 {
                // Labelled by the reading it was turned from: the model checks that it is
                // offset from that position only.
                let reference = scale.map_or(i[k - 8], |j| i[j - 8]);
                (i[k - 8].0, reference.1)
            } else {
                i[k - 8]
            };
            positions.push(position);
            readings.push(ReadingFile {
                kind: r.kind.to_string(),
                position: Some(position.to_string()),
                time: r.time.to_string(),
                phi_deg: wrap360(circle),
                beta_deg: r.beta,
                s_nt: r.s_nt,
                tilt_a_arcsec: 0.0,
                tilt_b_arcsec: 0.0,
                f_nt: Some(f[k]),
                var: Some(var_values(self.orientation, r.var)),
                scale_reading: k == 16 && scale.is_some(),
            });
        }
        let set = SetFile {
            method: Some(crate::setfile::MethodName::Exact),
            mark: Some(self.mark.clone()),
            delta_f_nt: self.delta_f,
            variometer: Some(VariometerFile {
                orientation: crate::columns::orientation_name(self.orientation).into(),
            }),
            max_residual_nt: self.options.max_residual_nt,
            max_stop_deviation_deg: None,
            fluxgate_scale: None,
            readings,
        };
        (set, positions)
    }
}

/// F at each reading's time, before the field is known: the variometer's F column, or the
/// mean of the `PPM:` readings (carried to each reading in the second pass).
fn scalar_first(
    di: &MagpyDi,
    prepared: &[Prepared],
    vario: &mut dyn VariometerSource,
    scalar: ScalarSource,
) -> Result<(Vec<f64>, Vec<[f64; 3]>), ImportError> {
    let vario_err = |line: usize| move |source| ImportError::Variometer { line, source };
    let mut f = vec![0.0; prepared.len()];
    let mut ppm_var = Vec::new();
    if scalar == ScalarSource::Variometer {
        for (k, r) in prepared.iter().enumerate() {
            f[k] = vario
                .scalar_at(r.time)
                .map_err(vario_err(r.line))?
                .ok_or(ImportError::NoScalar)?;
        }
        return Ok((f, ppm_var));
    }
    if di.ppm.is_empty() {
        return Err(ImportError::NoScalar);
    }
    for p in &di.ppm {
        ppm_var.push(vario.vector_at(p.time).map_err(vario_err(p.line))?.vector);
    }
    let mean = di.ppm.iter().map(|p| p.f_nt).sum::<f64>() / di.ppm.len() as f64;
    f.fill(mean);
    Ok((f, ppm_var))
}

/// Converts a parsed file into a set of the reduce format v1, with the variometer values at
/// each reading's time from `vario`. Returns the set and what was decided.
///
/// The I readings' azimuths (when the file gives them relative to the meridian) and F carried
/// from the `PPM:` times need the field; the conversion reduces a first set to get it and
/// returns the second.
pub fn to_set_file(
    di: &MagpyDi,
    vario: &mut dyn VariometerSource,
    options: &ImportOptions,
) -> Result<(SetFile, ImportReport), ImportError> {
    if di.positions.len() < 16 {
        return Err(ImportError::Reading {
            reading: None,
            line: di.positions.last().map_or(0, |p| p.line),
            reason: format!(
                "{} readings: a set needs eight D and eight I readings",
                di.positions.len()
            ),
        });
    }
    let (prepared, orientation) = prepare(di, vario, options)?;
    let d_labels = label_d(&prepared[..8], options.residual_sign, di.unit)?;
    let meridian = meridian_of(&prepared[..8], &d_labels);
    let face = choose_face(di, options.mark_face, meridian)?;
    let (mark, offset) = mark_of(di, face)?;
    // I half: horizontal angles relative to the meridian when they are exactly 0 and 180°.
    let i_relative = prepared[8..16]
        .iter()
        .all(|r| r.circle == 0.0 || (r.circle - 180.0).abs() < 1e-9);
    let scalar = match options.scalar {
        ScalarSource::Auto if di.ppm.is_empty() => ScalarSource::Variometer,
        ScalarSource::Auto => ScalarSource::DiFile,
        s => s,
    };
    let (mut f_at_reading, ppm_var) = scalar_first(di, &prepared, vario, scalar)?;
    let conversion = Conversion {
        prepared: &prepared,
        orientation,
        d_labels: &d_labels,
        mark: &mark,
        delta_f: options.delta_f_nt.or(di.delta_f_nt).unwrap_or(0.0),
        i_relative,
        options,
    };
    let (scale, scale_note) = match (prepared.len() > 16, options.scale_reading) {
        (false, _) => (None, None),
        (true, false) => (
            None,
            Some("not used, as asked: scale value taken as 1".into()),
        ),
        (true, true) => match scale_reference(&prepared) {
            Ok(k) => (Some(k), None),
            Err(note) => (None, Some(note)),
        },
    };
    // The scale-value reading is kept out, or put back as a scale reading.
    let split = |mut set: SetFile, keep: bool| -> (SetFile, Option<ReadingFile>) {
        let extra = (set.readings.len() > 16).then(|| set.readings.remove(16));
        if let (Some(r), true) = (&extra, keep) {
            set.readings.push(r.clone());
        }
        (set, extra)
    };

    // First pass: I readings on the mean meridian, F constant, no scale reading.
    let (first_set, first_labels) = conversion.build(&|_| meridian, &f_at_reading, None);
    check_i(&prepared, &first_labels[8..], di.unit)?;
    let (first_set, _) = split(first_set, false);
    let first = reduce(&first_set.to_reading_set()?, Method::Exact)?;
    let baseline = first.baseline.expect("the set has a variometer");
    let field_at = |v: [f64; 3]| Field::from_vector(&baseline.field_vector(v));

    // Second pass: each I reading on the meridian of its own time; PPM F carried over.
    let meridians: Vec<f64> = prepared
        .iter()
        .map(|r| field_at(r.var).declination / DEG - offset)
        .collect();
    if scalar == ScalarSource::DiFile {
        let n = di.ppm.len() as f64;
        let f_mean = di.ppm.iter().map(|p| p.f_nt).sum::<f64>() / n;
        let model_mean = ppm_var.iter().map(|v| field_at(*v).intensity).sum::<f64>() / n;
        for (k, r) in prepared.iter().enumerate() {
            f_at_reading[k] = f_mean + field_at(r.var).intensity - model_mean;
        }
    }
    let (set, labels) = conversion.build(&|k| meridians[k], &f_at_reading, scale);
    check_i(&prepared, &labels[8..], di.unit)?;
    let (set, scale_reading) = split(set, scale.is_some());
    Ok((
        set,
        ImportReport {
            mark_face: face,
            circle_offset_deg: offset,
            meridian_circle_deg: wrap360(meridian),
            i_relative_to_meridian: i_relative,
            i_positions: options.i_positions,
            scalar,
            orientation,
            scale_reading,
            scale_note,
        },
    ))
}
