//! IAGA-2002 text files: the exchange format of observatory variometer and scalar data.
//!
//! Fixed-width lines of 70 characters plus CR LF: a header of labelled lines (label in
//! columns 2-24, value from column 25, `|` in column 70), comment lines starting ` #`, a
//! column header line starting `DATE`, then one data line per sample with four values in
//! 1X,F9.2. Missing values are coded 99999.00 and values not observed 88888.00; both are read
//! as [`Value::Missing`] and [`Value::NotObserved`], never as numbers.

use crate::echo::quoted;
use jiff::Timestamp;
use jiff::civil::{Date, DateTime};
use std::fmt::Write as _;

/// Width of every line, without the line end.
pub const LINE_WIDTH: usize = 70;

/// The mandatory header labels, in the order the format lists them.
pub const MANDATORY_LABELS: [&str; 12] = [
    "Format",
    "Source of Data",
    "Station Name",
    "IAGA Code",
    "Geodetic Latitude",
    "Geodetic Longitude",
    "Elevation",
    "Reported",
    "Sensor Orientation",
    "Digital Sampling",
    "Data Interval Type",
    "Data Type",
];

/// One value of a data line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A measured value (nT, or minutes of arc for D and I).
    Number(f64),
    /// Coded 99999.00 (also 99999.99, which some writers use): no value recorded.
    Missing,
    /// Coded 88888.00: the element was not observed by this instrument.
    NotObserved,
}

impl Value {
    /// The number, if this is one.
    pub fn number(self) -> Option<f64> {
        match self {
            Value::Number(v) => Some(v),
            _ => None,
        }
    }

    /// Classifies a number read from a file: the two codes become their variants.
    pub fn from_file(v: f64) -> Value {
        // Writers differ in the decimals of the codes (99999.00, 99999.99); the integer part
        // is what identifies them. No measured element reaches these magnitudes in nT or arcmin.
        if (88888.0..88889.0).contains(&v) {
            Value::NotObserved
        } else if (99999.0..100000.0).contains(&v) {
            Value::Missing
        } else {
            Value::Number(v)
        }
    }

    /// The number to write: the value or its code.
    pub fn to_file(self) -> f64 {
        match self {
            Value::Number(v) => v,
            Value::Missing => 99999.0,
            Value::NotObserved => 88888.0,
        }
    }
}

/// The header of a file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// The mandatory lines' values, in the order of [`MANDATORY_LABELS`].
    pub mandatory: [String; 12],
    /// Further labelled lines (e.g. `Publication Date`), in file order.
    pub other: Vec<(String, String)>,
    /// Comment lines, without the leading ` #` and trailing `|`.
    pub comments: Vec<String>,
}

impl Header {
    /// The value of a mandatory line by its label.
    pub fn get(&self, label: &str) -> Option<&str> {
        MANDATORY_LABELS
            .iter()
            .position(|l| *l == label)
            .map(|k| self.mandatory[k].as_str())
            .or_else(|| {
                self.other
                    .iter()
                    .find(|(l, _)| l == label)
                    .map(|(_, v)| v.as_str())
            })
    }

    /// The IAGA code.
    pub fn iaga_code(&self) -> &str {
        &self.mandatory[3]
    }

    /// The `Reported` elements, e.g. `XYZF`.
    pub fn reported(&self) -> &str {
        &self.mandatory[7]
    }

    /// The sampling interval named by `Data Interval Type`, in seconds, if recognisable.
    pub fn interval_seconds(&self) -> Option<f64> {
        let t = self.mandatory[10].to_ascii_lowercase();
        if t.contains("1-second") || t.starts_with("second") {
            Some(1.0)
        } else if t.contains("1-minute") || t.starts_with("minute") {
            Some(60.0)
        } else if t.contains("1-hour") || t.starts_with("hour") {
            Some(3600.0)
        } else {
            None
        }
    }
}

/// One data line.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Time of the sample (UTC).
    pub time: Timestamp,
    /// The four values in column order.
    pub values: [Value; 4],
}

/// A last line cut short because the file is still being written.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncated {
    /// 1-based line number.
    pub line: usize,
    /// What was there.
    pub text: String,
}

/// A parsed file.
#[derive(Debug, Clone, PartialEq)]
pub struct IagaFile {
    /// Header lines.
    pub header: Header,
    /// Column names as written (e.g. `BOUH`).
    pub columns: [String; 4],
    /// The element of each column (its name's last letter, upper case, e.g. `H`).
    pub elements: [char; 4],
    /// Samples in time order.
    pub samples: Vec<Sample>,
    /// The incomplete last line that was ignored, if any.
    pub truncated: Option<Truncated>,
}

impl IagaFile {
    /// Index of the column holding `element` (e.g. `'F'`).
    pub fn column_of(&self, element: char) -> Option<usize> {
        self.elements
            .iter()
            .position(|&e| e == element.to_ascii_uppercase())
    }
}

/// A file that does not parse, with where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {reason}", crate::file_place(file, *line))]
pub struct ParseError {
    /// File name as given to the parser.
    pub file: String,
    /// 1-based line number (0 for the file as a whole).
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

fn header_label_value(line: &str) -> (String, String) {
    // Label in columns 2-24, value from column 25 up to the `|` in column 70.
    let body = line.trim_end_matches('|');
    let label: String = body.chars().skip(1).take(23).collect();
    let value: String = body.chars().skip(24).collect();
    (label.trim().to_string(), value.trim().to_string())
}

fn parse_time(date: &str, time: &str) -> Result<Timestamp, String> {
    let d: Date = date
        .parse()
        .map_err(|e| format!("date \"{date}\" is not YYYY-MM-DD: {e}"))?;
    if time.len() != 12 || time.as_bytes()[2] != b':' || time.as_bytes()[5] != b':' {
        return Err(format!("time \"{time}\" is not HH:MM:SS.sss"));
    }
    let t: jiff::civil::Time = time
        .parse()
        .map_err(|e| format!("time \"{time}\" is not HH:MM:SS.sss: {e}"))?;
    jiff::tz::TimeZone::UTC
        .to_timestamp(DateTime::from_parts(d, t))
        .map_err(|e| format!("{date} {time}: {e}"))
}

/// Parses one data line; `Err` carries the reason.
fn parse_data_line(line: &str) -> Result<Sample, String> {
    let tokens: Vec<&str> = line.split_whitespace().collect();
    if tokens.len() != 7 {
        return Err(format!(
            "a data line has date, time, day of year and 4 values; found {} fields",
            tokens.len()
        ));
    }
    let time = parse_time(tokens[0], tokens[1])?;
    let doy: i16 = tokens[2]
        .parse()
        .map_err(|_| format!("day of year \"{}\" is not a number", tokens[2]))?;
    let date: Date = tokens[0].parse().expect("parsed above");
    if doy != date.day_of_year() {
        return Err(format!(
            "day of year {doy} does not match the date {} (day {})",
            tokens[0],
            date.day_of_year()
        ));
    }
    let mut values = [Value::Missing; 4];
    for (k, tok) in tokens[3..].iter().enumerate() {
        let v: f64 = tok
            .parse()
            .map_err(|_| format!("value {} \"{tok}\" is not a number", k + 1))?;
        if !v.is_finite() {
            return Err(format!("value {} \"{tok}\" is not a finite number", k + 1));
        }
        values[k] = Value::from_file(v);
    }
    Ok(Sample { time, values })
}

/// The header of a file as read up to its column header line.
struct HeaderPart {
    header: Header,
    /// The line of each mandatory label.
    seen: [Option<usize>; 12],
    /// The column names and their elements' letters.
    columns: Option<([String; 4], [char; 4])>,
    /// The number of lines read, the column header line included.
    lines_read: usize,
}

/// Reads the header lines up to the column header line.
fn read_header(lines: &[&str]) -> Result<HeaderPart, (usize, String)> {
    let mut header = Header::default();
    let mut seen = [None::<usize>; 12];
    let mut columns: Option<([String; 4], [char; 4])> = None;
    let mut k = 0;
    while k < lines.len() {
        let line = lines[k].trim_end_matches('\r');
        let n = k + 1;
        k += 1;
        if line.trim().is_empty() {
            return Err((n, "empty line in the header".into()));
        }
        if line.starts_with("DATE") {
            let tokens: Vec<&str> = line.trim_end_matches('|').split_whitespace().collect();
            if tokens.len() != 7 || tokens[1] != "TIME" || tokens[2] != "DOY" {
                return Err((
                    n,
                    format!(
                        "column header must be DATE TIME DOY and four column names, found {}",
                        quoted(line.trim_end())
                    ),
                ));
            }
            let names: [String; 4] = std::array::from_fn(|c| tokens[3 + c].to_string());
            let elements: [char; 4] = std::array::from_fn(|c| {
                names[c].chars().last().unwrap_or('?').to_ascii_uppercase()
            });
            columns = Some((names, elements));
            break;
        }
        if line.chars().count() > LINE_WIDTH {
            return Err((
                n,
                format!(
                    "header line is {} characters long (at most {LINE_WIDTH})",
                    line.chars().count()
                ),
            ));
        }
        if !line.starts_with(' ') {
            return Err((
                n,
                format!("header lines start with a space: \"{}\"", line.trim_end()),
            ));
        }
        if let Some(rest) = line.strip_prefix(" #") {
            let body = rest.trim_end().trim_end_matches('|').trim();
            header.comments.push(body.to_string());
            continue;
        }
        let (label, value) = header_label_value(line);
        match MANDATORY_LABELS
            .iter()
            .position(|l| l.eq_ignore_ascii_case(&label))
        {
            Some(idx) => {
                if seen[idx].is_some() {
                    return Err((n, format!("header line \"{label}\" appears twice")));
                }
                seen[idx] = Some(n);
                header.mandatory[idx] = value;
            }
            None => header.other.push((label, value)),
        }
    }
    Ok(HeaderPart {
        header,
        seen,
        columns,
        lines_read: k,
    })
}

/// Checks the header against the format: the column header, every mandatory label, the
/// format's name and the columns against `Reported`; gives the columns.
fn check_header(
    part: &HeaderPart,
    lines: usize,
) -> Result<([String; 4], [char; 4]), (usize, String)> {
    let (header, seen, column_line) = (&part.header, &part.seen, part.lines_read);
    let Some((names, elements)) = part.columns.clone() else {
        return Err((
            lines,
            "no column header line (DATE TIME DOY ...) before the end of the file".into(),
        ));
    };
    if let Some(idx) = seen.iter().position(Option::is_none) {
        return Err((
            column_line,
            format!(
                "mandatory header line \"{}\" is missing",
                MANDATORY_LABELS[idx]
            ),
        ));
    }
    if !header.mandatory[0]
        .to_ascii_uppercase()
        .starts_with("IAGA-2002")
    {
        return Err((
            seen[0].unwrap_or(column_line),
            format!("Format is {}, not IAGA-2002", quoted(&header.mandatory[0])),
        ));
    }
    let reported = header.reported().to_ascii_uppercase();
    let column_elements: String = elements.iter().collect();
    if reported.len() == 4 && reported != column_elements {
        return Err((
            column_line,
            format!(
                "columns {} do not match Reported \"{}\"",
                names.join(" "),
                header.reported()
            ),
        ));
    }
    Ok((names, elements))
}

/// Reads the data lines after the header (from line index `k`): samples in time order, and a
/// last line still being written, if any.
fn read_data(
    lines: &[&str],
    mut k: usize,
    ends_with_newline: bool,
) -> Result<(Vec<Sample>, Option<Truncated>), (usize, String)> {
    let mut samples: Vec<Sample> = Vec::new();
    let mut truncated = None;
    while k < lines.len() {
        let raw = lines[k];
        let line = raw.trim_end_matches('\r');
        let n = k + 1;
        let last = k + 1 == lines.len();
        k += 1;
        if line.trim().is_empty() {
            if last {
                continue;
            }
            return Err((n, "empty line among the data lines".into()));
        }
        let parsed = if line.chars().count() > LINE_WIDTH {
            Err(format!(
                "data line is {} characters long (at most {LINE_WIDTH})",
                line.chars().count()
            ))
        } else {
            parse_data_line(line)
        };
        match parsed {
            Ok(sample) => {
                if let Some(prev) = samples.last()
                    && sample.time <= prev.time
                {
                    return Err((
                        n,
                        format!(
                            "time {} is not after the previous line's {}",
                            sample.time, prev.time
                        ),
                    ));
                }
                samples.push(sample);
            }
            // A last line without its line end, still being written, is not an error.
            Err(_) if last && !ends_with_newline && line.chars().count() < LINE_WIDTH => {
                truncated = Some(Truncated {
                    line: n,
                    text: line.to_string(),
                });
            }
            Err(reason) => return Err((n, reason)),
        }
    }
    Ok((samples, truncated))
}

/// Parses the text of a file; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<IagaFile, ParseError> {
    let err = |(line, reason): (usize, String)| ParseError {
        file: file.to_string(),
        line,
        reason,
    };
    let lines: Vec<&str> = text.lines().collect();
    let part = read_header(&lines).map_err(err)?;
    let (names, elements) = check_header(&part, lines.len()).map_err(err)?;
    let (samples, truncated) =
        read_data(&lines, part.lines_read, text.ends_with('\n')).map_err(err)?;
    Ok(IagaFile {
        header: part.header,
        columns: names,
        elements,
        samples,
        truncated,
    })
}

/// Parses data lines that were appended to a file already read: `text` holds whole lines
/// only (each ending in a line end), the first of them line `first_line` (1-based) of the
/// file, and every sample must come after `after`, the time of the file's last sample read
/// before. `file` names the file in errors, as [`parse`] would.
pub fn parse_appended(
    text: &str,
    first_line: usize,
    after: Option<Timestamp>,
    file: &str,
) -> Result<Vec<Sample>, ParseError> {
    let err = |(line, reason): (usize, String)| ParseError {
        file: file.to_string(),
        line: line + first_line - 1,
        reason,
    };
    let lines: Vec<&str> = text.lines().collect();
    let (samples, _) = read_data(&lines, 0, true).map_err(err)?;
    if let (Some(after), Some(first)) = (after, samples.first())
        && first.time <= after
    {
        return Err(err((
            1,
            format!(
                "time {} is not after the previous line's {after}",
                first.time
            ),
        )));
    }
    Ok(samples)
}

/// Reads the text of a file, which must be ASCII or UTF-8.
pub fn read_text(path: &std::path::Path) -> Result<String, ParseError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ParseError {
        file: name.clone(),
        line: 0,
        reason: format!("cannot read: {e}"),
    })?;
    String::from_utf8(bytes).map_err(|e| ParseError {
        file: name,
        line: 1 + e.as_bytes()[..e.utf8_error().valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count(),
        reason: "not ASCII/UTF-8 text".into(),
    })
}

/// Reads and parses a file.
pub fn read(path: &std::path::Path) -> Result<IagaFile, ParseError> {
    parse(&read_text(path)?, &path.display().to_string())
}

/// Why a file cannot be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WriteError {
    /// A header value or comment too long for its line.
    #[error("header \"{label}\": value \"{value}\" does not fit in {width} characters")]
    HeaderTooLong {
        /// Label of the line (or `#` for a comment).
        label: String,
        /// The value.
        value: String,
        /// Room on the line.
        width: usize,
    },
    /// A value that does not fit F9.2 or is a code-like number.
    #[error("sample {index}, column {column}: {value} cannot be written in F9.2")]
    ValueOutOfRange {
        /// Sample index.
        index: usize,
        /// 1-based column.
        column: usize,
        /// The value.
        value: f64,
    },
    /// A column name too long for the column header.
    #[error("column name \"{0}\" is empty, has a space or is longer than 6 characters")]
    ColumnName(String),
    /// Samples not in increasing time order.
    #[error("sample {0} is not after the previous one")]
    Order(usize),
    /// A time that is not on a whole millisecond, or out of the years 0000-9999.
    #[error("sample {0}: time cannot be written as YYYY-MM-DD HH:MM:SS.sss")]
    Time(usize),
}

fn header_line(out: &mut String, label: &str, value: &str) -> Result<(), WriteError> {
    if label.len() > 23 || value.chars().count() > 45 {
        return Err(WriteError::HeaderTooLong {
            label: label.into(),
            value: value.into(),
            width: 45,
        });
    }
    let _ = write!(out, " {label:<23}{value:<45}|\r\n");
    Ok(())
}

/// Writes a file: every line 70 characters plus CR LF.
pub fn write(file: &IagaFile) -> Result<String, WriteError> {
    let mut out = String::with_capacity(72 * (file.samples.len() + 20));
    for (label, value) in MANDATORY_LABELS.iter().zip(&file.header.mandatory) {
        header_line(&mut out, label, value)?;
    }
    for (label, value) in &file.header.other {
        header_line(&mut out, label, value)?;
    }
    for c in &file.header.comments {
        if c.chars().count() > 66 {
            return Err(WriteError::HeaderTooLong {
                label: "#".into(),
                value: c.clone(),
                width: 66,
            });
        }
        let _ = write!(out, " # {c:<66}|\r\n");
    }
    for name in &file.columns {
        if name.len() > 6 || name.is_empty() || name.contains(char::is_whitespace) {
            return Err(WriteError::ColumnName(name.clone()));
        }
    }
    // Names start in columns 33, 43, 53 and 63, as in the format's own example.
    let _ = write!(
        out,
        "{:<32}{:<10}{:<10}{:<10}{:<7}|\r\n",
        "DATE       TIME         DOY",
        file.columns[0],
        file.columns[1],
        file.columns[2],
        file.columns[3]
    );
    let mut prev: Option<Timestamp> = None;
    for (index, s) in file.samples.iter().enumerate() {
        if prev.is_some_and(|p| s.time <= p) {
            return Err(WriteError::Order(index));
        }
        prev = Some(s.time);
        let dt = jiff::tz::TimeZone::UTC.to_datetime(s.time);
        if s.time.subsec_nanosecond() % 1_000_000 != 0 || !(0..=9999).contains(&dt.year()) {
            return Err(WriteError::Time(index));
        }
        let _ = write!(
            out,
            "{:04}-{:02}-{:02} {:02}:{:02}:{:02}.{:03} {:03}   ",
            dt.year(),
            dt.month(),
            dt.day(),
            dt.hour(),
            dt.minute(),
            dt.second(),
            dt.subsec_nanosecond() / 1_000_000,
            dt.date().day_of_year()
        );
        for (c, v) in s.values.iter().enumerate() {
            let x = v.to_file();
            let coded = !matches!(v, Value::Number(_));
            let text = format!("{x:.2}");
            let ok = x.is_finite()
                && text.len() <= 9
                && (coded || matches!(Value::from_file(x), Value::Number(_)));
            if !ok {
                return Err(WriteError::ValueOutOfRange {
                    index,
                    column: c + 1,
                    value: x,
                });
            }
            let _ = write!(out, " {text:>9}");
        }
        out.push_str("\r\n");
    }
    Ok(out)
}
