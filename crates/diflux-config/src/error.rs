//! Configuration errors that name the key and, where possible, the line.

use std::fmt;
use std::ops::Range;
use std::path::PathBuf;

use toml::de::{DeTable, DeValue};

/// One problem in a configuration: the key path (e.g. `schedule.times[1]`), the reason, and
/// the line and column in the file when known.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted key path, with `[i]` for array elements; empty for a document-level problem.
    pub path: String,
    /// What is wrong, in words.
    pub reason: String,
    /// 1-based line and column of the offending key or value.
    pub location: Option<(usize, usize)>,
}

impl ConfigError {
    /// A problem at `path`, without a location (filled in when parsing from text).
    pub fn new(path: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigError {
            path: path.into(),
            reason: reason.into(),
            location: None,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.path[..], self.location) {
            ("", Some((l, c))) => write!(f, "line {l}, column {c}: {}", self.reason),
            ("", None) => f.write_str(&self.reason),
            (p, Some((l, c))) => write!(f, "{p}: {} (line {l}, column {c})", self.reason),
            (p, None) => write!(f, "{p}: {}", self.reason),
        }
    }
}

/// Every problem found in one configuration, with the file it came from.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ConfigErrors {
    /// The file, when the configuration was read from one.
    pub file: Option<PathBuf>,
    /// The problems, in document order where known.
    pub errors: Vec<ConfigError>,
}

impl ConfigErrors {
    /// The path strings of all errors (handy in tests and summaries).
    pub fn paths(&self) -> Vec<&str> {
        self.errors.iter().map(|e| e.path.as_str()).collect()
    }
}

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.errors.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            match &self.file {
                Some(file) => write!(f, "{}: {e}", file.display())?,
                None => write!(f, "{e}")?,
            }
        }
        Ok(())
    }
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(before.chars().count(), |nl| {
        before[nl + 1..].chars().count()
    }) + 1;
    (line, col)
}

enum Seg<'a> {
    Key(&'a str),
    Index(usize),
}

fn segments(path: &str) -> Option<Vec<Seg<'_>>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            out.push(Seg::Key(key));
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let end = stripped.find(']')?;
            out.push(Seg::Index(stripped[..end].parse().ok()?));
            rest = &stripped[end + 1..];
        }
    }
    Some(out)
}

/// The byte span of the value at `path`, or of its deepest existing ancestor.
fn span_of(root: &DeTable<'_>, path: &str) -> Option<Range<usize>> {
    let segs = segments(path)?;
    let mut span = None;
    let mut table = Some(root);
    let mut array: Option<&toml::de::DeArray<'_>> = None;
    for seg in segs {
        let next = match seg {
            Seg::Key(k) => table.and_then(|t| t.get(k)),
            Seg::Index(i) => array.and_then(|a| a.get(i)),
        };
        let Some(value) = next else { break };
        span = Some(value.span());
        table = None;
        array = None;
        match value.get_ref() {
            DeValue::Table(t) => table = Some(t),
            DeValue::Array(a) => array = Some(a),
            _ => {}
        }
    }
    span
}

/// Fills in the line and column of every error whose key can be found in `text`.
pub(crate) fn locate_all(text: &str, errors: &mut [ConfigError]) {
    let Ok(root) = DeTable::parse(text) else {
        return;
    };
    for e in errors.iter_mut().filter(|e| e.location.is_none()) {
        if let Some(span) = span_of(root.get_ref(), &e.path) {
            e.location = Some(line_col(text, span.start));
        }
    }
}
