//! Names of daily IAGA-2002 files: the one pattern syntax of the configuration and the tools.

use std::path::{Path, PathBuf};

use jiff::civil::Date;

/// Why a file name pattern was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{pattern:?} is not a usable file name pattern: {reason}")]
pub struct PatternError {
    /// The pattern as written.
    pub pattern: String,
    /// What is wrong with it.
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Piece {
    Lit(String),
    IagaLower,
    IagaUpper,
    Year4,
    Year2,
    Month,
    Day,
    DayOfYear,
}

/// A daily file name pattern, relative to its directory.
///
/// `{iaga}` is the IAGA code in lower case, `{IAGA}` in upper case; `%Y` the four-digit year,
/// `%y` two digits, `%m` month, `%d` day, `%j` day of year (three digits), `%%` a percent
/// sign. Dates are UTC days, as IAGA-2002 files are. Example: `{iaga}%Y%m%dvsec.sec` gives
/// `sim20261212vsec.sec`. Sub-directories (`%Y/{iaga}%Y%m%d.sec`) are allowed; absolute
/// paths and `..` are not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FilePattern {
    pieces: Vec<Piece>,
}

impl FilePattern {
    /// Parses and checks a pattern: it must name one file per day.
    pub fn parse(pattern: &str) -> Result<FilePattern, PatternError> {
        let err = |reason: &str| PatternError {
            pattern: pattern.to_string(),
            reason: reason.to_string(),
        };
        if pattern.is_empty() {
            return Err(err("it is empty"));
        }
        if Path::new(pattern).is_absolute() {
            return Err(err("it must be relative to the data directory"));
        }
        if pattern.split('/').any(|c| c == "..") {
            return Err(err("it must not leave the data directory (\"..\")"));
        }
        let mut pieces = Vec::new();
        let mut lit = String::new();
        let mut rest = pattern;
        let flush = |lit: &mut String, pieces: &mut Vec<Piece>| {
            if !lit.is_empty() {
                pieces.push(Piece::Lit(std::mem::take(lit)));
            }
        };
        while let Some(ch) = rest.chars().next() {
            if let Some(r) = rest.strip_prefix("{iaga}") {
                flush(&mut lit, &mut pieces);
                pieces.push(Piece::IagaLower);
                rest = r;
            } else if let Some(r) = rest.strip_prefix("{IAGA}") {
                flush(&mut lit, &mut pieces);
                pieces.push(Piece::IagaUpper);
                rest = r;
            } else if ch == '%' {
                let spec = rest[1..].chars().next();
                let piece = match spec {
                    Some('Y') => Piece::Year4,
                    Some('y') => Piece::Year2,
                    Some('m') => Piece::Month,
                    Some('d') => Piece::Day,
                    Some('j') => Piece::DayOfYear,
                    Some('%') => {
                        lit.push('%');
                        rest = &rest[2..];
                        continue;
                    }
                    Some(other) => {
                        return Err(err(&format!(
                            "%{other} is not supported (use %Y %y %m %d %j %% {{iaga}} {{IAGA}})"
                        )));
                    }
                    None => return Err(err("it ends with a lone %")),
                };
                flush(&mut lit, &mut pieces);
                pieces.push(piece);
                rest = &rest[1 + spec.map_or(0, char::len_utf8)..];
            } else if ch == '{' || ch == '}' {
                return Err(err("braces are only allowed in {iaga} and {IAGA}"));
            } else {
                lit.push(ch);
                rest = &rest[ch.len_utf8()..];
            }
        }
        flush(&mut lit, &mut pieces);
        let has = |p: &Piece| pieces.contains(p);
        let year = has(&Piece::Year4) || has(&Piece::Year2);
        let day = has(&Piece::DayOfYear) || (has(&Piece::Month) && has(&Piece::Day));
        if !(year && day) {
            return Err(err(
                "daily files need the date in the name: a year (%Y or %y) and a day (%m and %d, or %j)",
            ));
        }
        Ok(FilePattern { pieces })
    }

    /// The file name for the UTC day `date` at the station with IAGA code `iaga`.
    pub fn file_name(&self, date: Date, iaga: &str) -> String {
        let mut out = String::new();
        for p in &self.pieces {
            match p {
                Piece::Lit(s) => out.push_str(s),
                Piece::IagaLower => out.push_str(&iaga.to_ascii_lowercase()),
                Piece::IagaUpper => out.push_str(&iaga.to_ascii_uppercase()),
                Piece::Year4 => out.push_str(&format!("{:04}", date.year())),
                Piece::Year2 => out.push_str(&format!("{:02}", date.year().rem_euclid(100))),
                Piece::Month => out.push_str(&format!("{:02}", date.month())),
                Piece::Day => out.push_str(&format!("{:02}", date.day())),
                Piece::DayOfYear => out.push_str(&format!("{:03}", date.day_of_year())),
            }
        }
        out
    }

    /// The full path of that day's file under `directory`.
    pub fn path(&self, directory: &Path, date: Date, iaga: &str) -> PathBuf {
        directory.join(self.file_name(date, iaga))
    }
}
