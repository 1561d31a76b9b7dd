//! The IBFV2.00 checker: every problem of a file at once, each with its line and column.
//!
//! It follows INTERMAGNET's format description, not a stricter reading of it: day numbers
//! may be zero- or space-filled, `_` in the description stands for a space (`DIF_` is
//! written `DIF `), and lines may end in CR LF or LF. What the description requires is an
//! error (fixed line lengths, the field formats, days in order, both `*` lines, the
//! `Comments:` line and a comment); what it only recommends or describes is a warning
//! (comment lines of at most 53 characters, an adopted value for each day of the year). A
//! warning is also given for an adopted segment that holds no value, on which common readers
//! fail.

use super::{
    ADOPTED_WIDTH, Adopted, BlvFile, COMMENT_WIDTH, Components, Continuity, OBSERVED_WIDTH,
    Observed, days_in_year,
};
use crate::iaga2002::Value;

/// How serious a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// The format description recommends otherwise.
    Warning,
    /// The format description requires otherwise.
    Error,
}

impl Severity {
    /// `error` or `warning`.
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::Warning => "warning",
            Severity::Error => "error",
        }
    }
}

/// One problem of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// 1-based line.
    pub line: usize,
    /// 1-based column (character) where the problem starts.
    pub column: usize,
    /// Error or warning.
    pub severity: Severity,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}: {}: {}",
            self.line,
            self.column,
            self.severity.as_str(),
            self.message
        )
    }
}

/// What the checker requires beyond the layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CheckOptions {
    /// An adopted baseline for every day of the year is required (otherwise a day without
    /// one is a warning).
    pub full_year: bool,
}

/// The result of a check: the problems in line order, and the contents when there is no
/// error.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// Every problem found, in line and column order.
    pub problems: Vec<Problem>,
    /// The file's contents, when it has no error.
    pub file: Option<BlvFile>,
}

impl Checked {
    /// The problems of a severity.
    pub fn of(&self, severity: Severity) -> impl Iterator<Item = &Problem> {
        self.problems.iter().filter(move |p| p.severity == severity)
    }

    /// Whether the file has no error.
    pub fn is_ok(&self) -> bool {
        self.of(Severity::Error).next().is_none()
    }
}

/// The first error of a file that does not pass [`check`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {reason}")]
pub struct CheckError {
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// Checks a file and returns its contents, or its first error (see [`check_all`] for all).
pub fn check(text: &str, options: CheckOptions) -> Result<BlvFile, CheckError> {
    let checked = check_all(text, options);
    if let Some(e) = checked.of(Severity::Error).next() {
        return Err(CheckError {
            line: e.line,
            reason: format!("column {}: {}", e.column, e.message),
        });
    }
    Ok(checked.file.expect("no error: the contents are read"))
}

/// Collects the problems while the file is read.
struct Checker {
    problems: Vec<Problem>,
}

impl Checker {
    fn error(&mut self, line: usize, column: usize, message: impl Into<String>) {
        self.push(line, column, Severity::Error, message.into());
    }

    fn warn(&mut self, line: usize, column: usize, message: impl Into<String>) {
        self.push(line, column, Severity::Warning, message.into());
    }

    fn push(&mut self, line: usize, column: usize, severity: Severity, message: String) {
        self.problems.push(Problem {
            line,
            column,
            severity,
            message,
        });
    }
}

/// The lines without their ends; problems of the line ends are reported.
fn split_lines<'a>(text: &'a str, c: &mut Checker) -> Vec<&'a str> {
    let mut lines: Vec<&str> = text.split('\n').collect();
    let ends_with_newline = text.ends_with('\n');
    if ends_with_newline {
        lines.pop();
    }
    let (mut crlf, mut lf) = (0, 0);
    let count = lines.len();
    for (k, l) in lines.iter_mut().enumerate() {
        // Every line but an unterminated last one has its end.
        let terminated = k + 1 < count || ends_with_newline;
        if let Some(stripped) = l.strip_suffix('\r') {
            *l = stripped;
            crlf += 1;
        } else if terminated {
            lf += 1;
        }
        if let Some(col) = l.find('\r') {
            c.error(
                k + 1,
                col + 1,
                "a bare CR inside the line: lines end in CR LF or LF",
            );
        }
    }
    if crlf > 0 && lf > 0 {
        c.warn(
            1,
            1,
            format!("line ends are mixed: {crlf} lines end in CR LF, {lf} in LF"),
        );
    }
    if !ends_with_newline && !text.is_empty() {
        c.warn(
            lines.len(),
            lines.last().map_or(0, |l| l.chars().count()) + 1,
            "the last line has no line end (CR LF or LF)",
        );
    }
    lines
}

/// The header line; `None` for what cannot be read.
fn header(line: &str, c: &mut Checker) -> (Option<Components>, u32, u32, String, Option<i16>) {
    if !line.is_ascii() {
        c.error(1, 1, "only ASCII is allowed");
        return (None, 0, 0, String::new(), None);
    }
    if line.len() != 25 {
        c.error(
            1,
            line.len().min(25) + 1,
            format!(
                "header line is {} characters, IBFV2.00 has 25 (COMP HHHHH FFFFF IDC YEAR)",
                line.len()
            ),
        );
        return (None, 0, 0, String::new(), None);
    }
    let comp = &line[0..4];
    let components = match comp {
        "DIF_" => {
            c.warn(
                1,
                4,
                "\"_\" in the format description stands for a space: DIF_ is written \"DIF \"",
            );
            Some(Components::Dif)
        }
        "DIF " => Some(Components::Dif),
        other => Components::parse(other),
    };
    if components.is_none() {
        c.error(
            1,
            1,
            format!("components \"{comp}\" are not XYZF, HDZF, DIF_ or UVZF"),
        );
    }
    for k in [4, 10, 16, 20] {
        if line.as_bytes()[k] != b' ' {
            c.error(1, k + 1, "header fields are separated by one space");
        }
    }
    let mut int5 = |s: &str, col: usize, what: &str| -> u32 {
        match s.trim_start().parse::<u32>() {
            Ok(v)
                if !s.trim_start().is_empty()
                    && s.trim_start().bytes().all(|b| b.is_ascii_digit()) =>
            {
                v
            }
            _ => {
                c.error(
                    1,
                    col,
                    format!("{what} \"{s}\" is not I5 (an integer in 5 characters)"),
                );
                0
            }
        }
    };
    let h = int5(&line[5..10], 6, "nominal H");
    let f = int5(&line[11..16], 12, "nominal F");
    let iaga = line[17..20].to_string();
    if !iaga
        .chars()
        .all(|ch| ch.is_ascii_uppercase() || ch.is_ascii_digit())
    {
        c.error(
            1,
            18,
            format!("IAGA code \"{iaga}\" is not three capital letters"),
        );
    }
    let year = line[21..25]
        .parse::<i16>()
        .ok()
        .filter(|_| line[21..25].bytes().all(|b| b.is_ascii_digit()));
    if year.is_none() {
        c.error(1, 22, format!("year \"{}\" is not 4 digits", &line[21..25]));
    }
    (components, h, f, iaga, year)
}

/// A day number in columns 1-3, zero- or space-filled.
fn day(line: &str, n: usize, year: Option<i16>, c: &mut Checker) -> Option<u16> {
    let d = &line[..3];
    let digits = d.trim_start_matches(' ');
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        c.error(
            n,
            1,
            format!("\"{d}\" is not a day of the year (I3, zero- or space-filled)"),
        );
        return None;
    }
    let day: u16 = digits.parse().ok()?;
    let max = year.map_or(366, days_in_year);
    if day == 0 || day > max {
        let of = year.map_or("the year".to_string(), |y| y.to_string());
        c.error(n, 1, format!("day {day} is not a day of {of} (1-{max})"));
        return None;
    }
    Some(day)
}

/// One value in F9.2 (or F7.2 for `short`), right-aligned, two decimals.
fn value(text: &str, short: bool) -> Result<Value, String> {
    let width = if short { 7 } else { 9 };
    let t = text.trim_start();
    let int = t.get(..t.len().saturating_sub(3)).unwrap_or("");
    let int_digits = int.strip_prefix('-').unwrap_or(int);
    let ok_shape = t.len() >= 4
        && t.as_bytes()[t.len() - 3] == b'.'
        && !int_digits.is_empty()
        && int_digits.bytes().all(|b| b.is_ascii_digit())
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

/// The `n` fields after the day, each after one space; the last one F7.2 when `short_last`.
fn values(line: &str, n: usize, short_last: bool, row: usize, c: &mut Checker) -> Vec<Value> {
    let mut out = Vec::with_capacity(n);
    let mut pos = 3;
    for k in 0..n {
        let short = short_last && k == n - 1;
        let width = if short { 7 } else { 9 };
        if line.as_bytes()[pos] != b' ' {
            c.error(row, pos + 1, "fields are separated by one space");
        }
        match value(&line[pos + 1..pos + 1 + width], short) {
            Ok(v) => out.push(v),
            Err(e) => {
                c.error(row, pos + 2, format!("field {}: {e}", k + 1));
                out.push(Value::Missing);
            }
        }
        pos += 1 + width;
    }
    out
}

/// A data line of a section: ASCII and its fixed length, or the problem.
fn fixed_line(line: &str, n: usize, width: usize, section: &str, c: &mut Checker) -> bool {
    if !line.is_ascii() {
        c.error(n, 1, "only ASCII is allowed");
        return false;
    }
    if line.len() != width {
        c.error(
            n,
            line.len().min(width) + 1,
            format!(
                "{section} line is {} characters, IBFV2.00 has {width}",
                line.len()
            ),
        );
        return false;
    }
    true
}

fn is_star(line: &str) -> bool {
    line.trim_end() == "*"
}

/// Checks a file and returns every problem, and its contents when there is no error.
pub fn check_all(text: &str, options: CheckOptions) -> Checked {
    let mut c = Checker {
        problems: Vec::new(),
    };
    let lines = split_lines(text, &mut c);
    let Some(first) = lines.first() else {
        c.error(1, 1, "the file is empty");
        return finish(c, None);
    };
    let (components, nominal_h_nt, nominal_f_nt, iaga, year) = header(first, &mut c);

    let mut k = 1;
    let mut observed: Vec<(usize, Observed)> = Vec::new();
    while k < lines.len() && !is_star(lines[k]) {
        let n = k + 1;
        k += 1;
        if !fixed_line(lines[k - 1], n, OBSERVED_WIDTH, "observed", &mut c) {
            continue;
        }
        let Some(d) = day(lines[k - 1], n, year, &mut c) else {
            continue;
        };
        if let Some((prev_line, prev)) = observed.last()
            && prev.day > d
        {
            c.error(
                n,
                1,
                format!(
                    "day {d} comes after day {} (line {prev_line}): observed baselines are in \
                     order of day",
                    prev.day
                ),
            );
        }
        let v = values(lines[k - 1], 4, false, n, &mut c);
        observed.push((
            n,
            Observed {
                day: d,
                values: [v[0], v[1], v[2], v[3]],
            },
        ));
    }
    if k >= lines.len() {
        c.error(lines.len(), 1, "no \"*\" line after the observed baselines");
        return finish(c, None);
    }
    k += 1;
    let adopted = adopted_section(&lines, &mut k, year, &mut c);
    if k >= lines.len() {
        c.error(lines.len(), 1, "no \"*\" line after the adopted baselines");
        return finish(c, None);
    }
    let star = k + 1;
    k += 1;
    adopted_coverage(&adopted, star, year, options, &mut c);
    let comments = comments(&lines, k, star, &mut c);
    let file = components.zip(year).map(|(components, year)| BlvFile {
        components,
        nominal_h_nt,
        nominal_f_nt,
        iaga,
        year,
        observed: observed.into_iter().map(|(_, o)| o).collect(),
        adopted: adopted.into_iter().map(|(_, a)| a).collect(),
        comments,
    });
    finish(c, file)
}

fn finish(mut c: Checker, file: Option<BlvFile>) -> Checked {
    c.problems.sort_by_key(|p| (p.line, p.column));
    let ok = !c.problems.iter().any(|p| p.severity == Severity::Error);
    Checked {
        problems: c.problems,
        file: file.filter(|_| ok),
    }
}

/// The adopted lines from `k` up to the second `*` (where `k` is left).
fn adopted_section(
    lines: &[&str],
    k: &mut usize,
    year: Option<i16>,
    c: &mut Checker,
) -> Vec<(usize, Adopted)> {
    let mut adopted: Vec<(usize, Adopted)> = Vec::new();
    while *k < lines.len() && !is_star(lines[*k]) {
        let line = lines[*k];
        let n = *k + 1;
        *k += 1;
        if !fixed_line(line, n, ADOPTED_WIDTH, "adopted", c) {
            continue;
        }
        let Some(d) = day(line, n, year, c) else {
            continue;
        };
        if let Some((prev_line, prev)) = adopted.last()
            && prev.day >= d
        {
            c.error(
                n,
                1,
                format!(
                    "day {d} is not after day {} (line {prev_line}): one adopted baseline per \
                     day, in order",
                    prev.day
                ),
            );
        }
        let v = values(line, 5, true, n, c);
        let continuity = match &line[51..53] {
            " c" => Continuity::Continuous,
            " d" => Continuity::Discontinuity,
            other => {
                c.error(
                    n,
                    52,
                    format!(
                        "continuity flag \"{}\" is not \"c\" or \"d\" after one space",
                        other
                    ),
                );
                Continuity::Continuous
            }
        };
        adopted.push((
            n,
            Adopted {
                day: d,
                values: [v[0], v[1], v[2], v[3]],
                delta_f: v[4],
                continuity,
            },
        ));
    }
    adopted
}

/// Days of the year without an adopted line, and adopted segments that hold no value.
fn adopted_coverage(
    adopted: &[(usize, Adopted)],
    star: usize,
    year: Option<i16>,
    options: CheckOptions,
    c: &mut Checker,
) {
    if adopted.is_empty() {
        c.error(star, 1, "no adopted baselines");
        return;
    }
    if let Some(y) = year {
        let n = days_in_year(y);
        let missing: Vec<u16> = (1..=n)
            .filter(|d| !adopted.iter().any(|(_, a)| a.day == *d))
            .collect();
        if let Some(first) = missing.first() {
            let message = format!(
                "adopted baselines for {} of the {n} days of {y} (first missing: day {first}): \
                 the adopted section represents each day of the year",
                usize::from(n) - missing.len()
            );
            if options.full_year {
                c.error(star, 1, message);
            } else {
                c.warn(star, 1, message);
            }
        }
    }
    let empty = |a: &Adopted| a.values.iter().all(|v| *v == Value::Missing);
    let mut j = 0;
    while j < adopted.len() {
        if !empty(&adopted[j].1) {
            j += 1;
            continue;
        }
        let start = j;
        while j < adopted.len() && empty(&adopted[j].1) {
            j += 1;
        }
        let opens_segment = start == 0 || adopted[start].1.continuity == Continuity::Discontinuity;
        let closes_segment =
            j == adopted.len() || adopted[j].1.continuity == Continuity::Discontinuity;
        if opens_segment && closes_segment {
            c.warn(
                adopted[start].0,
                1,
                format!(
                    "adopted days {}-{} are a segment without any value (99999.00 throughout): \
                     common readers (MagPy) fail on it; leave it out",
                    adopted[start].1.day,
                    adopted[j - 1].1.day
                ),
            );
        }
    }
}

/// The comment section from line index `k`, `star` being the line of the second `*`.
fn comments(lines: &[&str], mut k: usize, star: usize, c: &mut Checker) -> Vec<String> {
    if lines.get(k).map(|l| l.trim_end()) == Some("Comments:") {
        k += 1;
    } else {
        c.error(
            star + 1,
            1,
            "the line after the second \"*\" must be \"Comments:\"",
        );
    }
    let comments: Vec<String> = lines[k.min(lines.len())..]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if comments.iter().all(|l| l.trim().is_empty()) {
        c.error(
            (k + 1).min(lines.len().max(1)),
            1,
            "the comments must say how the adopted baseline was obtained",
        );
    }
    for (j, l) in comments.iter().enumerate() {
        if !l.is_ascii() {
            c.warn(k + j + 1, 1, "a comment with other characters than ASCII");
        }
        let len = l.chars().count();
        if len > COMMENT_WIDTH {
            c.warn(
                k + j + 1,
                COMMENT_WIDTH + 1,
                format!("comment is {len} characters (at most {COMMENT_WIDTH} recommended)"),
            );
        }
    }
    comments
}
