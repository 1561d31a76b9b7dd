//! INTERMAGNET baseline files, IBFV2.00 (`IAGYEAR.BLV`): a writer and a strict checker.
//!
//! Layout (`_` is a space):
//! - line 1: `COMP_HHHHH_FFFFF_IDC_YEAR`: components, nominal H and F (I5), IAGA code, year;
//! - observed baselines: `DDD_aaaaaa.aa_bbbbbb.bb_zzzzzz.zz_ssssss.ss` (I3, 4 × 1X,F9.2);
//! - a line `*`;
//! - adopted daily baselines: the same plus ΔF (1X,F7.2) and 1X,A1 continuity flag `c`/`d`;
//! - a line `*`, a line `Comments:`, then free text, at most 53 characters a line.
//!
//! Missing values are 99999.00 (999.00 for ΔF), values not observed 88888.00 (888.00).
//! Lines end in CR LF. D (in HDZF and DIF_) is in minutes of arc.

use crate::iaga2002::Value;
use std::fmt::Write as _;

/// Longest comment line.
pub const COMMENT_WIDTH: usize = 53;
/// Length of an observed-baseline line.
pub const OBSERVED_WIDTH: usize = 43;
/// Length of an adopted-baseline line.
pub const ADOPTED_WIDTH: usize = 53;

/// The components a file reports, matching the variometer's orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Components {
    /// X, Y, Z, F: an XYZ-oriented variometer.
    Xyzf,
    /// H, D (minutes), Z, F: an HEZ-oriented variometer.
    Hdzf,
    /// D (minutes), I (minutes), F.
    Dif,
    /// U, V, Z, F.
    Uvzf,
}

impl Components {
    /// The four-character code of line 1.
    pub fn code(self) -> &'static str {
        match self {
            Components::Xyzf => "XYZF",
            Components::Hdzf => "HDZF",
            Components::Dif => "DIF_",
            Components::Uvzf => "UVZF",
        }
    }

    /// Parses the code of line 1.
    pub fn parse(s: &str) -> Option<Self> {
        [
            Components::Xyzf,
            Components::Hdzf,
            Components::Dif,
            Components::Uvzf,
        ]
        .into_iter()
        .find(|c| c.code() == s)
    }

    /// The components for a variometer orientation.
    pub fn for_orientation(o: diflux_model::Orientation) -> Self {
        match o {
            diflux_model::Orientation::Hez => Components::Hdzf,
            diflux_model::Orientation::Xyz => Components::Xyzf,
        }
    }
}

/// Whether an adopted baseline continues the previous day's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Continuity {
    /// `c`: continuous.
    Continuous,
    /// `d`: a discontinuity (e.g. an instrument change) before this day.
    Discontinuity,
}

/// One observed (measured) baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// Day of the year, 1-366.
    pub day: u16,
    /// The three component baselines (nT; D in minutes) and the scalar baseline (nT).
    pub values: [Value; 4],
}

/// The adopted baseline of one day.
#[derive(Debug, Clone, PartialEq)]
pub struct Adopted {
    /// Day of the year, 1-366.
    pub day: u16,
    /// The adopted baselines, as for [`Observed`].
    pub values: [Value; 4],
    /// ΔF: vector F minus scalar F for the day (nT).
    pub delta_f: Value,
    /// Continuity flag.
    pub continuity: Continuity,
}

/// A whole baseline file.
#[derive(Debug, Clone, PartialEq)]
pub struct BlvFile {
    /// Components reported.
    pub components: Components,
    /// Nominal H the baselines refer to (nT).
    pub nominal_h_nt: u32,
    /// Nominal F (nT).
    pub nominal_f_nt: u32,
    /// IAGA code, three letters.
    pub iaga: String,
    /// Year.
    pub year: i16,
    /// Observed baselines, by day.
    pub observed: Vec<Observed>,
    /// Adopted baselines, one per day.
    pub adopted: Vec<Adopted>,
    /// Comment lines (each at most 53 characters).
    pub comments: Vec<String>,
}

impl Observed {
    /// The observed line of a reduced set: the baseline in the file's units (D0 in minutes of
    /// arc for HDZF) and the scalar baseline F_abs − F_scalar, `None` when F was not observed.
    pub fn from_baseline(
        day: u16,
        baseline: &diflux_model::Baseline,
        scalar_baseline_nt: Option<f64>,
    ) -> Self {
        let p = baseline.params();
        let first = match baseline {
            diflux_model::Baseline::Hez { .. } => [p[0], p[1].to_degrees() * 60.0, p[2]],
            diflux_model::Baseline::Xyz { .. } => p,
        };
        Observed {
            day,
            values: [
                Value::Number(first[0]),
                Value::Number(first[1]),
                Value::Number(first[2]),
                scalar_baseline_nt.map_or(Value::NotObserved, Value::Number),
            ],
        }
    }
}

/// Why a baseline file cannot be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BlvError {
    /// A value outside what its field can hold.
    #[error("{what}: {value} does not fit {format}")]
    Field {
        /// Which value.
        what: String,
        /// The value.
        value: f64,
        /// Its field.
        format: &'static str,
    },
    /// A header item that is wrong.
    #[error("header: {0}")]
    Header(String),
    /// A day out of the year or out of order.
    #[error("{section} line {index}: {reason}")]
    Day {
        /// `observed` or `adopted`.
        section: &'static str,
        /// 0-based index in the section.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A comment that cannot be written.
    #[error("comment line {index}: {reason}")]
    Comment {
        /// 0-based index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Days in `year` (Gregorian).
pub fn days_in_year(year: i16) -> u16 {
    let y = year.clamp(-9999, 9999);
    jiff::civil::date(y, 1, 1).days_in_year().unsigned_abs()
}

fn field(
    out: &mut String,
    value: Value,
    what: &dyn Fn() -> String,
    short: bool,
) -> Result<(), BlvError> {
    let (missing, not_observed, width, format) = if short {
        (999.0, 888.0, 7, "F7.2")
    } else {
        (99999.0, 88888.0, 9, "F9.2")
    };
    let x = match value {
        Value::Number(v) => {
            let text = format!("{v:.2}");
            let collides = (text.parse::<f64>().unwrap_or(f64::NAN) - missing).abs() < 0.995
                || (text.parse::<f64>().unwrap_or(f64::NAN) - not_observed).abs() < 0.995;
            if !v.is_finite() || text.len() > width || collides {
                return Err(BlvError::Field {
                    what: what(),
                    value: v,
                    format,
                });
            }
            v
        }
        Value::Missing => missing,
        Value::NotObserved => not_observed,
    };
    let _ = write!(out, " {x:>width$.2}");
    Ok(())
}

/// Splits free text into comment lines of at most 53 characters at spaces.
pub fn wrap_comment(text: &str) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > COMMENT_WIDTH {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

fn check_days<'a>(
    section: &'static str,
    days: impl Iterator<Item = u16> + 'a,
    year: i16,
    strictly: bool,
) -> Result<(), BlvError> {
    let max = days_in_year(year);
    let mut prev = 0u16;
    for (index, d) in days.enumerate() {
        if d == 0 || d > max {
            return Err(BlvError::Day {
                section,
                index,
                reason: format!("day {d} is not a day of {year} (1-{max})"),
            });
        }
        if d < prev || (strictly && d == prev) {
            return Err(BlvError::Day {
                section,
                index,
                reason: format!("day {d} comes after day {prev}"),
            });
        }
        prev = d;
    }
    Ok(())
}

/// Writes the file; refuses anything the format cannot hold.
pub fn write(file: &BlvFile) -> Result<String, BlvError> {
    if file.iaga.len() != 3 || !file.iaga.chars().all(|c| c.is_ascii_alphanumeric()) {
        return Err(BlvError::Header(format!(
            "IAGA code \"{}\" is not three letters",
            file.iaga
        )));
    }
    if file.nominal_h_nt > 99999 || file.nominal_f_nt > 99999 {
        return Err(BlvError::Header(format!(
            "nominal H {} / F {} do not fit I5",
            file.nominal_h_nt, file.nominal_f_nt
        )));
    }
    if !(1000..=9999).contains(&file.year) {
        return Err(BlvError::Header(format!(
            "year {} is not 4 digits",
            file.year
        )));
    }
    check_days(
        "observed",
        file.observed.iter().map(|o| o.day),
        file.year,
        false,
    )?;
    check_days(
        "adopted",
        file.adopted.iter().map(|a| a.day),
        file.year,
        true,
    )?;
    if file.comments.is_empty() {
        return Err(BlvError::Comment {
            index: 0,
            reason: "the comments must say how the adopted baseline was obtained".into(),
        });
    }
    for (index, c) in file.comments.iter().enumerate() {
        if c.chars().count() > COMMENT_WIDTH {
            return Err(BlvError::Comment {
                index,
                reason: format!("{} characters (at most {COMMENT_WIDTH})", c.chars().count()),
            });
        }
        if !c.is_ascii() || c.contains(['\r', '\n']) {
            return Err(BlvError::Comment {
                index,
                reason: "only printable ASCII on one line".into(),
            });
        }
    }
    let mut out = String::new();
    let _ = write!(
        out,
        "{} {:>5} {:>5} {} {:04}\r\n",
        file.components.code(),
        file.nominal_h_nt,
        file.nominal_f_nt,
        file.iaga.to_ascii_uppercase(),
        file.year
    );
    for (k, o) in file.observed.iter().enumerate() {
        let _ = write!(out, "{:03}", o.day);
        for (c, v) in o.values.iter().enumerate() {
            field(
                &mut out,
                *v,
                &|| format!("observed line {k}, value {}", c + 1),
                false,
            )?;
        }
        out.push_str("\r\n");
    }
    out.push_str("*\r\n");
    for (k, a) in file.adopted.iter().enumerate() {
        let _ = write!(out, "{:03}", a.day);
        for (c, v) in a.values.iter().enumerate() {
            field(
                &mut out,
                *v,
                &|| format!("adopted line {k}, value {}", c + 1),
                false,
            )?;
        }
        field(
            &mut out,
            a.delta_f,
            &|| format!("adopted line {k}, delta F"),
            true,
        )?;
        out.push_str(match a.continuity {
            Continuity::Continuous => " c\r\n",
            Continuity::Discontinuity => " d\r\n",
        });
    }
    out.push_str("*\r\nComments:\r\n");
    for c in &file.comments {
        out.push_str(c);
        out.push_str("\r\n");
    }
    Ok(out)
}

/// A file that does not pass the check: the first offending line and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {reason}")]
pub struct CheckError {
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// What the checker requires beyond the layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CheckOptions {
    /// Adopted baselines for every day of the year, 1 to 365/366.
    pub full_year: bool,
}

fn parse_value(text: &str, short: bool) -> Result<Value, String> {
    let width = if short { 7 } else { 9 };
    let t = text.trim_start();
    let ok_shape = text.len() == width
        && t.len() >= 4
        && t.as_bytes()[t.len() - 3] == b'.'
        && t[..t.len() - 3]
            .trim_start_matches('-')
            .bytes()
            .all(|b| b.is_ascii_digit())
        && !t[..t.len() - 3].trim_start_matches('-').is_empty()
        && t[t.len() - 2..].bytes().all(|b| b.is_ascii_digit());
    if !ok_shape {
        return Err(format!(
            "\"{text}\" is not F{width}.2 (right-aligned, two decimals)"
        ));
    }
    let v: f64 = t
        .parse()
        .map_err(|_| format!("\"{text}\" is not a number"))?;
    let (missing, not_observed) = if short {
        (999.0, 888.0)
    } else {
        (99999.0, 88888.0)
    };
    Ok(if v == missing {
        Value::Missing
    } else if v == not_observed {
        Value::NotObserved
    } else {
        Value::Number(v)
    })
}

fn parse_values(line: &str, n: usize, short_last: bool) -> Result<Vec<Value>, String> {
    let mut out = Vec::with_capacity(n);
    let mut pos = 3;
    for k in 0..n {
        let short = short_last && k == n - 1;
        let width = if short { 7 } else { 9 };
        if line.as_bytes().get(pos) != Some(&b' ') {
            return Err(format!(
                "column {}: fields are separated by one space",
                pos + 1
            ));
        }
        let text = line
            .get(pos + 1..pos + 1 + width)
            .ok_or_else(|| format!("line ends inside field {}", k + 1))?;
        out.push(parse_value(text, short).map_err(|e| format!("field {}: {e}", k + 1))?);
        pos += 1 + width;
    }
    Ok(out)
}

fn parse_day(line: &str, year: i16) -> Result<u16, String> {
    let d = line.get(..3).unwrap_or("");
    if !d.bytes().all(|b| b.is_ascii_digit()) || d.len() != 3 {
        return Err(format!("\"{d}\" is not a day of year (I3, zero-padded)"));
    }
    let day: u16 = d.parse().expect("digits");
    if day == 0 || day > days_in_year(year) {
        return Err(format!("day {day} is not a day of {year}"));
    }
    Ok(day)
}

/// Checks a file strictly and returns its contents.
pub fn check(text: &str, options: CheckOptions) -> Result<BlvFile, CheckError> {
    let err = |line: usize, reason: String| CheckError { line, reason };
    if !text.ends_with("\r\n") {
        return Err(err(
            text.lines().count(),
            "the file must end with CR LF".into(),
        ));
    }
    let body = &text[..text.len() - 2];
    let lines: Vec<&str> = body.split("\r\n").collect();
    for (k, l) in lines.iter().enumerate() {
        if l.contains('\n') || l.contains('\r') {
            return Err(err(k + 1, "lines end in CR LF, not a bare LF or CR".into()));
        }
        if !l.is_ascii() {
            return Err(err(k + 1, "only ASCII is allowed".into()));
        }
        if l.ends_with(' ') {
            return Err(err(k + 1, "trailing spaces".into()));
        }
    }
    let head = lines[0];
    if head.len() != 25 {
        return Err(err(
            1,
            format!(
                "header line is {} characters, IBFV2.00 has 25 (COMP HHHHH FFFFF IDC YEAR)",
                head.len()
            ),
        ));
    }
    let components = Components::parse(&head[0..4]).ok_or_else(|| {
        err(
            1,
            format!(
                "components \"{}\" are not XYZF, HDZF, DIF_ or UVZF",
                &head[0..4]
            ),
        )
    })?;
    let sp = |k: usize| head.as_bytes()[k] == b' ';
    if !(sp(4) && sp(10) && sp(16) && sp(20)) {
        return Err(err(
            1,
            "header fields are separated by single spaces".into(),
        ));
    }
    let int5 = |s: &str, what: &str| -> Result<u32, CheckError> {
        s.trim_start()
            .parse::<u32>()
            .map_err(|_| err(1, format!("{what} \"{s}\" is not I5")))
    };
    let nominal_h_nt = int5(&head[5..10], "nominal H")?;
    let nominal_f_nt = int5(&head[11..16], "nominal F")?;
    let iaga = head[17..20].to_string();
    if !iaga
        .chars()
        .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit())
    {
        return Err(err(
            1,
            format!("IAGA code \"{iaga}\" is not three upper-case letters"),
        ));
    }
    let year: i16 = head[21..25]
        .parse()
        .map_err(|_| err(1, format!("year \"{}\" is not 4 digits", &head[21..25])))?;

    let mut k = 1;
    let mut observed = Vec::new();
    while k < lines.len() && lines[k] != "*" {
        let l = lines[k];
        if l.len() != OBSERVED_WIDTH {
            return Err(err(
                k + 1,
                format!(
                    "observed line is {} characters, must be {OBSERVED_WIDTH}",
                    l.len()
                ),
            ));
        }
        let day = parse_day(l, year).map_err(|e| err(k + 1, e))?;
        if observed.last().is_some_and(|o: &Observed| o.day > day) {
            return Err(err(
                k + 1,
                format!("day {day} is before the previous line's"),
            ));
        }
        let v = parse_values(l, 4, false).map_err(|e| err(k + 1, e))?;
        observed.push(Observed {
            day,
            values: [v[0], v[1], v[2], v[3]],
        });
        k += 1;
    }
    if k >= lines.len() {
        return Err(err(k, "no \"*\" line after the observed baselines".into()));
    }
    k += 1;
    let mut adopted: Vec<Adopted> = Vec::new();
    while k < lines.len() && lines[k] != "*" {
        let l = lines[k];
        if l.len() != ADOPTED_WIDTH {
            return Err(err(
                k + 1,
                format!(
                    "adopted line is {} characters, must be {ADOPTED_WIDTH}",
                    l.len()
                ),
            ));
        }
        let day = parse_day(l, year).map_err(|e| err(k + 1, e))?;
        if adopted.last().is_some_and(|a| a.day >= day) {
            return Err(err(
                k + 1,
                format!("day {day} is not after the previous line's"),
            ));
        }
        let v = parse_values(l, 5, true).map_err(|e| err(k + 1, e))?;
        let continuity = match &l[51..53] {
            " c" => Continuity::Continuous,
            " d" => Continuity::Discontinuity,
            other => {
                return Err(err(
                    k + 1,
                    format!("continuity flag \"{}\" is not \"c\" or \"d\"", other.trim()),
                ));
            }
        };
        adopted.push(Adopted {
            day,
            values: [v[0], v[1], v[2], v[3]],
            delta_f: v[4],
            continuity,
        });
        k += 1;
    }
    if k >= lines.len() {
        return Err(err(k, "no \"*\" line after the adopted baselines".into()));
    }
    if adopted.is_empty() {
        return Err(err(k + 1, "no adopted baselines".into()));
    }
    if options.full_year {
        let n = days_in_year(year);
        if adopted.len() != usize::from(n) {
            let missing = (1..=n)
                .find(|d| !adopted.iter().any(|a| a.day == *d))
                .unwrap_or(0);
            return Err(err(
                k + 1,
                format!(
                    "{} adopted days, the year has {n} (first missing: day {missing})",
                    adopted.len()
                ),
            ));
        }
    }
    k += 1;
    if lines.get(k) != Some(&"Comments:") {
        return Err(err(
            k + 1,
            "\"Comments:\" must follow the second \"*\"".into(),
        ));
    }
    k += 1;
    let comments: Vec<String> = lines[k..].iter().map(|s| s.to_string()).collect();
    if comments.iter().all(|c| c.trim().is_empty()) {
        return Err(err(
            k + 1,
            "the comments must say how the adopted baseline was obtained".into(),
        ));
    }
    for (j, c) in comments.iter().enumerate() {
        if c.len() > COMMENT_WIDTH {
            return Err(err(
                k + j + 1,
                format!(
                    "comment is {} characters (at most {COMMENT_WIDTH})",
                    c.len()
                ),
            ));
        }
    }
    Ok(BlvFile {
        components,
        nominal_h_nt,
        nominal_f_nt,
        iaga,
        year,
        observed,
        adopted,
        comments,
    })
}
