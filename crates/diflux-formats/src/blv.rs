//! INTERMAGNET baseline files, IBFV2.00 (`IAGYEAR.BLV`): a writer and a checker that reports
//! every problem of a file at once (`check_all`).
//!
//! Layout (`_` is a space):
//! - line 1: `COMP_HHHHH_FFFFF_IDC_YEAR`: components, nominal H and F (I5), IAGA code, year;
//! - observed baselines: `DDD_aaaaaa.aa_bbbbbb.bb_zzzzzz.zz_ssssss.ss` (I3, 4 × 1X,F9.2);
//! - a line `*`;
//! - adopted daily baselines: the same plus ΔF (1X,F7.2) and 1X,A1 continuity flag `c`/`d`;
//! - a line `*`, a line `Comments:`, then free text, at most 53 characters a line.
//!
//! Missing values are 99999.00 (999.00 for ΔF), values not observed 88888.00 (888.00).
//! The writer ends lines in CR LF (the checker accepts LF too). D (in HDZF and DIF_) is in
//! minutes of arc.

use crate::iaga2002::Value;
use std::fmt::Write as _;

mod check;
pub use check::{CheckError, CheckOptions, Checked, Problem, Severity, check, check_all};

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
            // A value that rounds to zero is written 0.00, never -0.00.
            let v = if format!("{v:.2}") == "-0.00" { 0.0 } else { v };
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
