//! Variometer values at any time, from IAGA-2002 daily files: linear interpolation between
//! samples, never across a gap longer than a configured limit; freshness and activity figures.
//!
//! [`Series`] is the pure part (samples in memory); [`Variometer`] finds and reads the daily
//! files of a directory and keeps them cached, re-reading a file when it changes on disk (the
//! file of the current day grows while the daemon runs).

use crate::columns::{self, Layout, LayoutError};
use crate::file_pattern::FilePattern;
use crate::iaga2002::{self, IagaFile, ParseError};
use diflux_model::Orientation;
use diflux_model::time::{timestamp, unix_seconds};
use jiff::Timestamp;
use jiff::civil::Date;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

/// Why a value cannot be given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VariometerError {
    /// A daily file that does not parse.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// No daily file for a day that is needed.
    #[error("no variometer file {path} for {day}")]
    NoFile {
        /// The day.
        day: Date,
        /// The path the pattern gives.
        path: String,
    },
    /// The samples either side of the time are too far apart.
    #[error(
        "variometer {element}: gap of {length_s:.0} s from {from} to {to} around {at} (limit {limit_s:.0} s)"
    )]
    Gap {
        /// Element (column letter).
        element: char,
        /// Time asked for.
        at: Timestamp,
        /// Last valid sample before.
        from: Timestamp,
        /// First valid sample after.
        to: Timestamp,
        /// Its length (s).
        length_s: f64,
        /// The limit (s).
        limit_s: f64,
    },
    /// No valid sample on one side of the time within the limit.
    #[error(
        "variometer {element}: no valid sample {side} {at} in the files read (limit {limit_s:.0} s)"
    )]
    NoData {
        /// Element.
        element: char,
        /// Time asked for.
        at: Timestamp,
        /// `"before"` or `"after"`.
        side: &'static str,
        /// The limit (s).
        limit_s: f64,
    },
    /// The files do not have the element asked for.
    #[error("variometer files have no {element} column (columns {columns})")]
    NoElement {
        /// Element asked for.
        element: char,
        /// What the files have.
        columns: String,
    },
    /// Consecutive daily files with different columns.
    #[error("{file}: columns {found} differ from {expected} of the other days")]
    ColumnsDiffer {
        /// The file.
        file: String,
        /// Its columns.
        found: String,
        /// The others'.
        expected: String,
    },
    /// Columns that cannot be read as the vector (see [`crate::columns`]).
    #[error("{file}: {source}")]
    Layout {
        /// The file.
        file: String,
        /// Why.
        source: LayoutError,
    },
    /// A window that is empty or reversed.
    #[error("window from {from} to {to} is empty")]
    Window {
        /// Start.
        from: Timestamp,
        /// End.
        to: Timestamp,
    },
}

/// Largest accepted distance between the valid samples either side of an interpolated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapLimits {
    /// For the three vector components (s).
    pub vector_s: f64,
    /// For the scalar F column, often sampled more sparsely (s).
    pub scalar_s: f64,
}

impl Default for GapLimits {
    fn default() -> Self {
        // One-second data: a few lost samples are bridged, a real outage is not. Scalar
        // magnetometers often sample every 5-10 s.
        Self {
            vector_s: 5.0,
            scalar_s: 30.0,
        }
    }
}

impl GapLimits {
    /// The limits for files sampled every `interval_s` seconds: one-second data as
    /// [`GapLimits::default`]; sparser data (one-minute files) bridges one lost sample, two
    /// intervals, never less than the one-second limits.
    pub fn for_interval(interval_s: f64) -> Self {
        let one_second = Self::default();
        if interval_s <= 1.0 {
            return one_second;
        }
        let lost_one = 2.0 * interval_s;
        Self {
            vector_s: lost_one.max(one_second.vector_s),
            scalar_s: lost_one.max(one_second.scalar_s),
        }
    }
}

/// Samples of one or more consecutive files, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Element of each column.
    pub elements: [char; 4],
    /// Sample times (Unix seconds), increasing.
    pub times: Vec<f64>,
    /// Values; `None` for missing or not observed.
    pub values: Vec<[Option<f64>; 4]>,
}

/// Activity over a window, for the scheduler's disturbance check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Activity {
    /// Range (max − min) of each vector component (nT).
    pub range: [f64; 3],
    /// Largest |Δ/Δt| between consecutive valid samples, per column (units per second).
    pub max_rate_per_s: [f64; 3],
    /// Largest of the two horizontal components' rates (nT/s).
    pub max_horizontal_rate_per_s: f64,
    /// Valid samples used.
    pub samples: usize,
}

impl Series {
    /// The samples of a parsed file.
    pub fn from_file(f: &IagaFile) -> Series {
        Series {
            elements: f.elements,
            times: f.samples.iter().map(|s| unix_seconds(s.time)).collect(),
            values: f
                .samples
                .iter()
                .map(|s| s.values.map(|v| v.number()))
                .collect(),
        }
    }

    /// Column of an element.
    pub fn column_of(&self, element: char) -> Option<usize> {
        self.elements
            .iter()
            .position(|&e| e == element.to_ascii_uppercase())
    }

    /// Time of the last sample with the three vector components of `layout` valid.
    pub fn latest_vector_time(&self, layout: &Layout) -> Option<f64> {
        self.times
            .iter()
            .zip(&self.values)
            .rev()
            .find(|(_, v)| layout.columns.iter().all(|&c| v[c].is_some()))
            .map(|(t, _)| *t)
    }

    /// The vector components of sample `k` in `layout`'s order, D turned into E; `None`
    /// where a value is missing (both H and D are needed for either of h and e).
    fn components(&self, layout: &Layout, k: usize) -> [Option<f64>; 3] {
        let v = layout.columns.map(|c| self.values[k][c]);
        if !layout.declination {
            return v;
        }
        let horizontal = match (v[0], v[1]) {
            (Some(h), Some(d)) => Some(layout.vector([h, d, 0.0])),
            _ => None,
        };
        [horizontal.map(|x| x[0]), horizontal.map(|x| x[1]), v[2]]
    }

    /// Time of the last sample with a valid value in column `c`.
    pub fn latest_time_in(&self, c: usize) -> Option<f64> {
        self.times
            .iter()
            .zip(&self.values)
            .rev()
            .find(|(_, v)| v[c].is_some())
            .map(|(t, _)| *t)
    }
}

/// Linear interpolation of column `c` at time `t` over consecutive series (in time order).
pub fn interpolate(
    parts: &[&Series],
    c: usize,
    t: f64,
    limit_s: f64,
) -> Result<f64, VariometerError> {
    let element = parts.first().map(|s| s.elements[c]).unwrap_or('?');
    // Last valid sample at or before t and first after: searched beyond the limit, within
    // the files given, so that an error can name both ends of the gap.
    let mut before: Option<(f64, f64)> = None;
    'back: for s in parts.iter().rev() {
        let end = s.times.partition_point(|&x| x <= t);
        for k in (0..end).rev() {
            if let Some(v) = s.values[k][c] {
                before = Some((s.times[k], v));
                break 'back;
            }
        }
    }
    if let Some((tb, v)) = before
        && tb == t
    {
        return Ok(v);
    }
    let mut after: Option<(f64, f64)> = None;
    'fwd: for s in parts {
        let start = s.times.partition_point(|&x| x <= t);
        for k in start..s.times.len() {
            if let Some(v) = s.values[k][c] {
                after = Some((s.times[k], v));
                break 'fwd;
            }
        }
    }
    match (before, after) {
        (Some((t0, v0)), Some((t1, v1))) => {
            if t1 - t0 > limit_s {
                return Err(VariometerError::Gap {
                    element,
                    at: timestamp(t),
                    from: timestamp(t0),
                    to: timestamp(t1),
                    length_s: t1 - t0,
                    limit_s,
                });
            }
            Ok(v0 + (v1 - v0) * (t - t0) / (t1 - t0))
        }
        (None, _) => Err(VariometerError::NoData {
            element,
            at: timestamp(t),
            side: "before",
            limit_s,
        }),
        (_, None) => Err(VariometerError::NoData {
            element,
            at: timestamp(t),
            side: "after",
            limit_s,
        }),
    }
}

/// Activity of the three vector components of `layout` between `from` and `to` (Unix
/// seconds), in nT (D turned into E).
pub fn activity(parts: &[&Series], layout: &Layout, from: f64, to: f64) -> Option<Activity> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut rate = [0.0f64; 3];
    let mut prev: [Option<(f64, f64)>; 3] = [None; 3];
    let mut n = 0;
    for s in parts {
        let start = s.times.partition_point(|&x| x < from);
        for k in start..s.times.len() {
            let t = s.times[k];
            if t > to {
                break;
            }
            let v = s.components(layout, k);
            if v.iter().all(Option::is_some) {
                n += 1;
            }
            for c in 0..3 {
                if let Some(x) = v[c] {
                    lo[c] = lo[c].min(x);
                    hi[c] = hi[c].max(x);
                    if let Some((tp, xp)) = prev[c]
                        && t > tp
                    {
                        rate[c] = rate[c].max(((x - xp) / (t - tp)).abs());
                    }
                    prev[c] = Some((t, x));
                }
            }
        }
    }
    (n > 0).then(|| Activity {
        range: [0, 1, 2].map(|c| hi[c] - lo[c]),
        max_rate_per_s: rate,
        max_horizontal_rate_per_s: rate[0].max(rate[1]),
        samples: n,
    })
}

/// Variometer values at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VarioValues {
    /// The file's letters of the three columns used, in the order of `vector`'s components
    /// (e.g. `['H', 'E', 'Z']` for a file whose columns are `E H Z F`, `['H', 'D', 'Z']` for
    /// one with D).
    pub elements: [char; 3],
    /// The orientation the letters name (or the override, for letters that name none).
    pub orientation: Orientation,
    /// The three vector components at the time (nT): h, e, z or x, y, z.
    pub vector: [f64; 3],
}

/// Where to find the daily files and how far to interpolate.
#[derive(Debug, Clone, PartialEq)]
pub struct VariometerConfig {
    /// Directory of the daily files.
    pub dir: PathBuf,
    /// Names of the daily files.
    pub pattern: FilePattern,
    /// The station's IAGA code.
    pub iaga: String,
    /// Interpolation limits.
    pub gaps: GapLimits,
}

/// How many daily files a [`Variometer`] keeps in memory at most: the daemon reads today's
/// file, and yesterday's across midnight (an interpolation or activity window that begins
/// before it, the freshness check when today's file has no sample yet), never three days at
/// once. A one-second file holds 86 400 samples, about 6 MB in memory, so a daemon that kept
/// every day it read would grow by that much a day. A day dropped is read again when asked.
pub const CACHED_DAYS: usize = 2;

#[derive(Debug)]
struct Cached {
    modified: Option<SystemTime>,
    len: u64,
    series: Arc<Series>,
    /// When the file was last asked for, in [`Variometer::uses`] counts: the least recently
    /// used day goes first.
    used: u64,
    /// Where the lines read end, for reading only what is appended; `None` when the file
    /// must be read whole when it changes.
    end: Option<ReadEnd>,
}

/// The end of the whole lines read from a file.
#[derive(Debug)]
struct ReadEnd {
    /// The byte offset just after the last whole line read.
    offset: u64,
    /// How many lines end there.
    lines: usize,
    /// The last whole line, line end included: the file is only appended to if it is still
    /// there at the same place.
    last_line: Vec<u8>,
}

impl ReadEnd {
    /// Where the lines of `text`, parsed as `file`, end. A last line without its line end
    /// that was read as a sample has no such end (a later line end would bring it twice):
    /// the file is read whole again when it changes.
    fn of(text: &str, file: &IagaFile) -> Option<ReadEnd> {
        let offset = text.rfind('\n').map_or(0, |k| k + 1);
        if !text[offset..].trim().is_empty() && file.truncated.is_none() {
            return None;
        }
        let start = text[..offset.saturating_sub(1)]
            .rfind('\n')
            .map_or(0, |k| k + 1);
        Some(ReadEnd {
            offset: offset as u64,
            lines: text[..offset].matches('\n').count(),
            last_line: text.as_bytes()[start..offset].to_vec(),
        })
    }
}

/// The most samples [`reserve_rest_of_day`] makes room for at once: a day of one-second data.
const MOST_RESERVED: usize = 86_400;

/// Makes room in `series` for `more` samples, and when it must grow, for the rest of the day
/// (up to `day_end_s`) at the spacing of its last two samples. A day's file grows by a line
/// at a time: a vector doubled again and again would leave the allocator every block it grew
/// out of, about as much again as the day's samples.
fn reserve_rest_of_day(series: &mut Series, more: usize, day_end_s: f64) {
    if series.times.len() + more <= series.times.capacity() {
        return;
    }
    let rest = match series.times[..] {
        [.., a, b] if b > a && day_end_s > b => ((day_end_s - b) / (b - a)).ceil() as usize,
        _ => 0,
    };
    let room = more.max(rest.min(MOST_RESERVED));
    series.times.reserve_exact(room);
    series.values.reserve_exact(room);
}

/// The end of `day` (the next UTC midnight), Unix seconds; infinite for the last day jiff
/// knows.
fn day_end_s(day: Date) -> f64 {
    day.tomorrow()
        .ok()
        .and_then(|next| {
            jiff::tz::TimeZone::UTC
                .to_timestamp(next.to_datetime(jiff::civil::Time::midnight()))
                .ok()
        })
        .map_or(f64::INFINITY, unix_seconds)
}

/// Reads the whole lines appended to the file at `path` since `cached` was read and adds
/// their samples to it. Returns false, having changed nothing, when the file was not simply
/// appended to (it is shorter, or its last line read is no longer where it was) or its new
/// end cannot be told apart from a whole line: the file is then read whole.
fn append(path: &Path, cached: &mut Cached, day_end_s: f64) -> Result<bool, VariometerError> {
    use std::io::{Read, Seek, SeekFrom};
    let Some(end) = cached.end.as_mut() else {
        return Ok(false);
    };
    let name = || path.display().to_string();
    let io_error = |e: std::io::Error| ParseError {
        file: name(),
        line: 0,
        reason: format!("cannot read: {e}"),
    };
    let mut f = std::fs::File::open(path).map_err(io_error)?;
    let from = end.offset - end.last_line.len() as u64;
    f.seek(SeekFrom::Start(from)).map_err(io_error)?;
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).map_err(io_error)?;
    let Some(appended) = bytes.strip_prefix(end.last_line.as_slice()) else {
        return Ok(false);
    };
    let whole = appended
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |k| k + 1);
    // A line not yet ended is being written; one that is already full width may be a last
    // line that never gets its line end, which a whole read takes as a sample.
    let rest = String::from_utf8_lossy(&appended[whole..]);
    if rest.trim_end_matches('\r').chars().count() >= iaga2002::LINE_WIDTH {
        return Ok(false);
    }
    let text = std::str::from_utf8(&appended[..whole]).map_err(|e| ParseError {
        file: name(),
        line: end.lines
            + 1
            + appended[..e.valid_up_to()]
                .iter()
                .filter(|&&b| b == b'\n')
                .count(),
        reason: "not ASCII/UTF-8 text".into(),
    })?;
    let after = cached.series.times.last().map(|&t| timestamp(t));
    let samples = iaga2002::parse_appended(text, end.lines + 1, after, &name())?;
    let series = Arc::make_mut(&mut cached.series);
    reserve_rest_of_day(series, samples.len(), day_end_s);
    for s in &samples {
        series.times.push(unix_seconds(s.time));
        series.values.push(s.values.map(|v| v.number()));
    }
    if whole > 0 {
        let start = appended[..whole - 1]
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |k| k + 1);
        end.last_line = appended[start..whole].to_vec();
        end.offset += whole as u64;
        end.lines += text.matches('\n').count();
    }
    Ok(true)
}

/// A source of variometer values over a directory of daily IAGA-2002 files (plain text).
#[derive(Debug)]
pub struct Variometer {
    config: VariometerConfig,
    orientation: Option<Orientation>,
    cache: HashMap<Date, Cached>,
    /// Counts the requests for a day, to order the cached days by use.
    uses: u64,
}

fn day_of(t: f64) -> Date {
    jiff::tz::TimeZone::UTC.to_datetime(timestamp(t)).date()
}

impl Variometer {
    /// A source over `config.dir`; reads nothing yet. The vector components are found by
    /// the files' column letters ([`crate::columns`]).
    pub fn new(config: VariometerConfig) -> Self {
        Self {
            config,
            orientation: None,
            cache: HashMap::new(),
            uses: 0,
        }
    }

    /// How many daily files are held in memory (at most [`CACHED_DAYS`]).
    pub fn cached_days(&self) -> usize {
        self.cache.len()
    }

    /// The same source with a configured orientation: files whose letters name another are
    /// refused, files whose letters name none are read in it.
    pub fn with_orientation(mut self, orientation: Orientation) -> Self {
        self.orientation = Some(orientation);
        self
    }

    /// The layout of `series`, the file of `day`.
    fn layout(&self, series: &Series, day: Date) -> Result<Layout, VariometerError> {
        columns::layout(&series.elements, self.orientation).map_err(|source| {
            VariometerError::Layout {
                file: self.path_for(day).display().to_string(),
                source,
            }
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VariometerConfig {
        &self.config
    }

    /// Path of the file for `day`.
    pub fn path_for(&self, day: Date) -> PathBuf {
        self.config
            .pattern
            .path(&self.config.dir, day, &self.config.iaga)
    }

    /// The samples of `day`, read or re-read as needed; `None` when there is no file.
    pub fn day(&mut self, day: Date) -> Result<Option<Arc<Series>>, VariometerError> {
        let path = self.path_for(day);
        let meta = match std::fs::metadata(&path) {
            Ok(m) => m,
            Err(_) => {
                self.cache.remove(&day);
                return Ok(None);
            }
        };
        let modified = meta.modified().ok();
        self.uses += 1;
        let uses = self.uses;
        if let Some(c) = self.cache.get_mut(&day) {
            if c.modified == modified && c.len == meta.len() {
                c.used = uses;
                return Ok(Some(c.series.clone()));
            }
            // The day's file of a running logger grows by a line a second: only what was
            // appended is read, not the whole day again.
            if append(&path, c, day_end_s(day))? {
                (c.modified, c.len, c.used) = (modified, meta.len(), uses);
                return Ok(Some(c.series.clone()));
            }
        }
        let text = iaga2002::read_text(&path)?;
        let file = iaga2002::parse(&text, &path.display().to_string())?;
        let series = Arc::new(Series::from_file(&file));
        if let Some(other) = self.cache.values().next()
            && other.series.elements != series.elements
        {
            return Err(VariometerError::ColumnsDiffer {
                file: path.display().to_string(),
                found: series.elements.iter().collect(),
                expected: other.series.elements.iter().collect(),
            });
        }
        self.cache.insert(
            day,
            Cached {
                modified,
                len: meta.len(),
                series: series.clone(),
                used: uses,
                end: ReadEnd::of(&text, &file),
            },
        );
        self.forget_least_used();
        Ok(Some(series))
    }

    /// Drops the least recently used days beyond [`CACHED_DAYS`]; a day dropped is read again
    /// from its file when it is asked for.
    fn forget_least_used(&mut self) {
        while self.cache.len() > CACHED_DAYS {
            let Some(oldest) = self
                .cache
                .iter()
                .min_by_key(|(_, c)| c.used)
                .map(|(day, _)| *day)
            else {
                break;
            };
            self.cache.remove(&oldest);
        }
    }

    /// The series covering `from − limit` to `to + limit`, in time order.
    fn parts(
        &mut self,
        from: f64,
        to: f64,
        limit: f64,
    ) -> Result<Vec<Arc<Series>>, VariometerError> {
        let first = day_of(from - limit);
        let last = day_of(to + limit);
        let mut parts = Vec::new();
        let mut d = first;
        while d <= last {
            match self.day(d)? {
                Some(s) => parts.push(s),
                None if d == day_of(from) || d == day_of(to) => {
                    return Err(VariometerError::NoFile {
                        day: d,
                        path: self.path_for(d).display().to_string(),
                    });
                }
                None => {}
            }
            d = d.tomorrow().map_err(|_| VariometerError::Window {
                from: timestamp(from),
                to: timestamp(to),
            })?;
        }
        Ok(parts)
    }

    /// The three vector components at `t`.
    pub fn vector_at(&mut self, t: Timestamp) -> Result<VarioValues, VariometerError> {
        let x = unix_seconds(t);
        let limit = self.config.gaps.vector_s;
        let parts = self.parts(x, x, limit)?;
        let refs: Vec<&Series> = parts.iter().map(|p| p.as_ref()).collect();
        let layout = self.layout(refs[0], day_of(x))?;
        let mut values = [0.0; 3];
        for (slot, &c) in values.iter_mut().zip(&layout.columns) {
            *slot = interpolate(&refs, c, x, limit)?;
        }
        Ok(VarioValues {
            elements: layout.letters(&refs[0].elements),
            orientation: layout.orientation,
            vector: layout.vector(values),
        })
    }

    /// The value of `element` (e.g. `'F'`) at `t`, with the scalar limit for F and the vector
    /// limit otherwise.
    pub fn element_at(&mut self, element: char, t: Timestamp) -> Result<f64, VariometerError> {
        let x = unix_seconds(t);
        let limit = if element.eq_ignore_ascii_case(&'F') || element.eq_ignore_ascii_case(&'G') {
            self.config.gaps.scalar_s
        } else {
            self.config.gaps.vector_s
        };
        let parts = self.parts(x, x, limit)?;
        let refs: Vec<&Series> = parts.iter().map(|p| p.as_ref()).collect();
        let c = refs[0]
            .column_of(element)
            .ok_or_else(|| VariometerError::NoElement {
                element,
                columns: refs[0].elements.iter().collect(),
            })?;
        interpolate(&refs, c, x, limit)
    }

    /// Time of the newest sample with all vector components, looking back from `now` over at
    /// most `days` daily files; `None` when there is none.
    pub fn latest_sample(
        &mut self,
        now: Timestamp,
        days: u32,
    ) -> Result<Option<Timestamp>, VariometerError> {
        let mut d = jiff::tz::TimeZone::UTC.to_datetime(now).date();
        for _ in 0..days.max(1) {
            if let Some(s) = self.day(d)?
                && let Some(t) = s.latest_vector_time(&self.layout(&s, d)?)
            {
                return Ok(Some(timestamp(t)));
            }
            match d.yesterday() {
                Ok(y) => d = y,
                Err(_) => break,
            }
        }
        Ok(None)
    }

    /// Time of the newest valid value of `element` (e.g. `'F'` in a scalar magnetometer's
    /// files), looking back from `now` over at most `days` daily files; `None` when there is
    /// none. Files without that element are an error.
    pub fn latest_element_sample(
        &mut self,
        element: char,
        now: Timestamp,
        days: u32,
    ) -> Result<Option<Timestamp>, VariometerError> {
        let mut d = jiff::tz::TimeZone::UTC.to_datetime(now).date();
        for _ in 0..days.max(1) {
            if let Some(s) = self.day(d)? {
                let c = s
                    .column_of(element)
                    .ok_or_else(|| VariometerError::NoElement {
                        element,
                        columns: s.elements.iter().collect(),
                    })?;
                if let Some(t) = s.latest_time_in(c) {
                    return Ok(Some(timestamp(t)));
                }
            }
            match d.yesterday() {
                Ok(y) => d = y,
                Err(_) => break,
            }
        }
        Ok(None)
    }

    /// The newest valid value of `element` (see [`Variometer::latest_element_sample`]).
    pub fn latest_element(
        &mut self,
        element: char,
        now: Timestamp,
        days: u32,
    ) -> Result<Option<f64>, VariometerError> {
        match self.latest_element_sample(element, now, days)? {
            Some(t) => self.element_at(element, t).map(Some),
            None => Ok(None),
        }
    }

    /// Activity between `from` and `to`.
    pub fn activity(
        &mut self,
        from: Timestamp,
        to: Timestamp,
    ) -> Result<Activity, VariometerError> {
        let (a, b) = (unix_seconds(from), unix_seconds(to));
        if b <= a {
            return Err(VariometerError::Window { from, to });
        }
        let parts = self.parts(a, b, 0.0)?;
        let refs: Vec<&Series> = parts.iter().map(|p| p.as_ref()).collect();
        let Some(first) = refs.first() else {
            return Err(VariometerError::Window { from, to });
        };
        let layout = self.layout(first, day_of(a))?;
        activity(&refs, &layout, a, b).ok_or(VariometerError::NoData {
            element: refs.first().map(|s| s.elements[0]).unwrap_or('?'),
            at: from,
            side: "after",
            limit_s: b - a,
        })
    }
}

/// Where an import takes variometer values from: a trait so that tests and other sources
/// (a database, a live stream) can stand in for the files.
pub trait VariometerSource {
    /// The three vector components at `t`.
    fn vector_at(&mut self, t: Timestamp) -> Result<VarioValues, VariometerError>;
    /// The scalar F column at `t`, if the source has one.
    fn scalar_at(&mut self, t: Timestamp) -> Result<Option<f64>, VariometerError>;
}

impl VariometerSource for Variometer {
    fn vector_at(&mut self, t: Timestamp) -> Result<VarioValues, VariometerError> {
        Variometer::vector_at(self, t)
    }

    fn scalar_at(&mut self, t: Timestamp) -> Result<Option<f64>, VariometerError> {
        match self.element_at('F', t) {
            Ok(v) => Ok(Some(v)),
            Err(VariometerError::NoElement { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }
}

/// Reads one daily file as a source, without a directory.
pub fn series_from_path(path: &Path) -> Result<Series, VariometerError> {
    Ok(Series::from_file(&iaga2002::read(path)?))
}
