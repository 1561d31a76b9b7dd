//! A configuration file parsed once, and the sections its owners deserialise from it with
//! every position kept.

use std::ops::Range;

use serde::Deserialize;
use serde::de::DeserializeOwned;
use toml::Spanned;
use toml::de::{DeArray, DeTable, DeValue, ValueDeserializer};

use crate::issue::{ConfigError, Issue, Issues, Location, join};

/// A configuration file parsed once: its text, and every table, key and value with its
/// position in the text.
#[derive(Debug, Clone)]
pub struct Document<'a> {
    text: &'a str,
    root: Spanned<DeTable<'a>>,
}

impl<'a> Document<'a> {
    /// Parses `text` as TOML; a syntax error is an issue at its line and column.
    pub fn parse(text: &'a str) -> Result<Self, ConfigError> {
        let root = DeTable::parse(text).map_err(|e| {
            let location = e.span().map(|s| Location::of_offset(text, s.start));
            ConfigError::from(Issue {
                path: String::new(),
                reason: e.message().trim_end().to_string(),
                location,
            })
        })?;
        Ok(Document { text, root })
    }

    /// Returns the text the document was parsed from.
    pub fn text(&self) -> &'a str {
        self.text
    }

    /// Returns the whole document as a section: the daemon's own keys, or a file that holds
    /// one owner's keys alone.
    pub fn root(&self) -> Section<'_, 'a> {
        Section {
            document: self,
            path: String::new(),
            value: Spanned::new(
                self.root.span(),
                DeValue::Table(self.root.get_ref().clone()),
            ),
        }
    }

    /// Returns the top-level table or value `key`, if the document has it.
    pub fn section(&self, key: &str) -> Option<Section<'_, 'a>> {
        self.root.get_ref().get(key).map(|value| Section {
            document: self,
            path: key.to_string(),
            value: value.clone(),
        })
    }

    /// Returns the value at a key path (`a.b[2].c`) as a plain TOML value, if the document
    /// has one there.
    pub fn value(&self, path: &str) -> Option<toml::Value> {
        let (value, found) = self.lookup(path)?;
        if !found {
            return None;
        }
        toml::Value::deserialize(ValueDeserializer::from(value.clone())).ok()
    }

    /// Finds where the value at a key path is, or where its deepest ancestor in the document
    /// is when the key itself is missing.
    pub fn locate(&self, path: &str) -> Option<Location> {
        let (value, _) = self.lookup(path)?;
        Some(self.location_of(value.span()))
    }

    /// Adds the location of every issue of `error` that has none and whose key path (or an
    /// ancestor of it) is in the document.
    pub fn place(&self, mut error: ConfigError) -> ConfigError {
        for issue in error.issues.iter_mut().filter(|i| i.location.is_none()) {
            issue.location = self.locate(&issue.path);
        }
        error
    }

    fn location_of(&self, span: Range<usize>) -> Location {
        Location::of_offset(self.text, span.start)
    }

    /// Walks a key path down from the root: the value at its end (`true`), or at the deepest
    /// key of it that exists (`false`); `None` when not even the first key exists or the
    /// path cannot be read.
    fn lookup(&self, path: &str) -> Option<(&Spanned<DeValue<'a>>, bool)> {
        let mut table: Option<&DeTable<'a>> = Some(self.root.get_ref());
        let mut array: Option<&DeArray<'a>> = None;
        let mut deepest = None;
        for step in steps(path)? {
            let next = match step {
                Step::Key(key) => table.and_then(|t| t.get(key)),
                Step::Index(i) => array.and_then(|a| a.get(i)),
            };
            let Some(value) = next else {
                return deepest.map(|v| (v, false));
            };
            deepest = Some(value);
            (table, array) = match value.get_ref() {
                DeValue::Table(t) => (Some(t), None),
                DeValue::Array(a) => (None, Some(a)),
                _ => (None, None),
            };
        }
        deepest.map(|v| (v, true))
    }
}

/// One step of a key path: a key of a table, or an index into an array.
enum Step<'p> {
    Key(&'p str),
    Index(usize),
}

/// Splits a key path (`schedule.times[1]`) into its steps; `None` when it is malformed.
fn steps(path: &str) -> Option<Vec<Step<'_>>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !key.is_empty() {
            out.push(Step::Key(key));
        }
        while let Some(inside) = rest.strip_prefix('[') {
            let end = inside.find(']')?;
            out.push(Step::Index(inside[..end].parse().ok()?));
            rest = &inside[end + 1..];
        }
    }
    Some(out)
}

/// One part of a document handed to the crate that owns it: its key path and its value,
/// with the position of everything in it.
#[derive(Debug, Clone)]
pub struct Section<'d, 'a> {
    document: &'d Document<'a>,
    path: String,
    value: Spanned<DeValue<'a>>,
}

impl<'d, 'a> Section<'d, 'a> {
    /// Returns the section's key path (empty for the whole document).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Returns the document the section is part of.
    pub fn document(&self) -> &'d Document<'a> {
        self.document
    }

    /// Tells whether the section is a table without keys.
    pub fn is_empty(&self) -> bool {
        self.value
            .get_ref()
            .as_table()
            .is_some_and(|t| t.is_empty())
    }

    /// Deserialises the section into its owner's type. The first structural problem (an
    /// unknown key, a wrong type, a missing key) is an issue at its key path and line.
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        let deserializer = ValueDeserializer::from(self.value.clone());
        serde_path_to_error::deserialize(deserializer).map_err(|e| {
            let within = e.path().to_string();
            let path = join(&self.path, if within == "." { "" } else { &within });
            let location = e
                .inner()
                .span()
                .map(|span| self.document.location_of(span))
                .or_else(|| self.document.locate(&path));
            ConfigError::from(Issue {
                path,
                reason: e.inner().message().trim_end().to_string(),
                location,
            })
        })
    }

    /// Deserialises the section into its owner's type, as [`Section::parse`] does, then
    /// runs the owner's `check` of the values on it; every problem of the values is returned
    /// at once, each at its line in the document.
    pub fn parse_and_check<T: DeserializeOwned>(
        &self,
        check: impl FnOnce(&T, &mut Issues),
    ) -> Result<T, ConfigError> {
        let value: T = self.parse()?;
        let mut issues = self.issues();
        check(&value, &mut issues);
        self.finish(issues.into_vec())?;
        Ok(value)
    }

    /// Starts collecting the issues of this section's checks.
    pub fn issues(&self) -> Issues {
        Issues::under(self.path.clone())
    }

    /// Returns `Ok` when the section's checks found no issue, and otherwise the issues,
    /// each at its line in the document.
    pub fn finish(&self, issues: Vec<Issue>) -> Result<(), ConfigError> {
        if issues.is_empty() {
            Ok(())
        } else {
            Err(self.document.place(issues.into()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "\
title = \"x\"

[schedule]
times = [\"01:00\", \"25:00\"]

[devices.fluxgate]
serial = { port = \"/dev/ttyS1\" }
polarity = -1
";

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Schedule {
        times: Vec<String>,
        retries: u32,
    }

    #[test]
    fn a_syntax_error_is_located() {
        let error = Document::parse("[station\nname = 1\n").unwrap_err();
        assert_eq!(error.paths(), [""]);
        let at = error.issues[0].location.unwrap();
        assert_eq!((at.line, at.column), (1, 9));
    }

    #[test]
    fn keys_values_and_missing_keys_are_located() {
        let doc = Document::parse(TEXT).unwrap();
        let at = |path| doc.locate(path).map(|l| (l.line, l.column));
        assert_eq!(at("schedule.times[1]"), Some((4, 19)));
        assert_eq!(at("devices.fluxgate.polarity"), Some((8, 12)));
        // A missing key is placed at its deepest ancestor that exists.
        assert_eq!(at("schedule.times[7]"), at("schedule.times"));
        assert_eq!(at("schedule.retries"), Some((3, 1)));
        assert_eq!(at("station.name"), None);
        assert_eq!(at("schedule.times[x]"), None);
        assert_eq!(
            doc.value("devices.fluxgate.polarity"),
            Some(toml::Value::Integer(-1))
        );
        assert_eq!(doc.value("devices.fluxgate.baud"), None);
    }

    #[test]
    fn a_section_reports_under_its_own_key_path() {
        let doc = Document::parse(TEXT).unwrap();
        let schedule = doc.section("schedule").unwrap();
        assert_eq!(schedule.path(), "schedule");
        assert!(!schedule.is_empty());
        let error = schedule.parse::<Schedule>().unwrap_err();
        assert_eq!(error.paths(), ["schedule"]);
        assert!(
            error.to_string().contains("missing field `retries`"),
            "{error}"
        );

        let typo = Document::parse("[schedule]\ntimes = []\nretries = 1\nretry = 2\n").unwrap();
        let error = typo
            .section("schedule")
            .unwrap()
            .parse::<Schedule>()
            .unwrap_err();
        assert_eq!(
            error.to_string(),
            "schedule.retry: unknown field `retry`, expected `times` or `retries` (line 4, column 1)"
        );

        let mut issues = schedule.issues();
        issues.push("times[1]", "hour 25 is outside 0-23");
        issues.push("retries", "is required");
        let error = schedule.finish(issues.into_vec()).unwrap_err();
        assert_eq!(
            error.to_string(),
            "schedule.times[1]: hour 25 is outside 0-23 (line 4, column 19)\n\
             schedule.retries: is required (line 3, column 1)"
        );
        assert_eq!(schedule.finish(Vec::new()), Ok(()));

        // Parsed and checked in one: the checks see the parsed value.
        let good = Document::parse("[schedule]\ntimes = [\"01:00\"]\nretries = 0\n").unwrap();
        let section = good.section("schedule").unwrap();
        let error = section
            .parse_and_check(|s: &Schedule, issues| {
                if s.retries == 0 {
                    issues.push("retries", "must be at least 1");
                }
            })
            .unwrap_err();
        assert_eq!(
            error.to_string(),
            "schedule.retries: must be at least 1 (line 3, column 11)"
        );
        let parsed = section.parse_and_check(|_: &Schedule, _| {}).unwrap();
        assert_eq!(parsed.times, ["01:00"]);
    }

    #[test]
    fn the_root_section_is_the_whole_document() {
        let doc = Document::parse("[schedule]\ntimes = [1]\nretries = 1\n").unwrap();
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct File {
            schedule: Schedule,
        }
        let error = doc.root().parse::<File>().unwrap_err();
        assert_eq!(error.paths(), ["schedule.times[0]"]);
        assert_eq!(
            error.issues[0].location,
            Some(Location {
                line: 2,
                column: 10
            })
        );
        assert!(
            Document::parse("[empty]\n")
                .unwrap()
                .section("empty")
                .unwrap()
                .is_empty()
        );
    }
}
