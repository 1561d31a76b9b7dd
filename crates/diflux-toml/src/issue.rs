//! What is wrong with a configuration: one [`Issue`] per problem, gathered into a
//! [`ConfigError`] that names the file.

use std::fmt;
use std::path::{Path, PathBuf};

/// A 1-based line and column in a configuration file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Location {
    /// The line, counted from 1.
    pub line: usize,
    /// The column in characters, counted from 1.
    pub column: usize,
}

impl Location {
    /// Finds the line and column of the byte `offset` in `text`.
    pub fn of_offset(text: &str, offset: usize) -> Self {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let line_start = before.rfind('\n').map_or(0, |newline| newline + 1);
        Location {
            line: before.matches('\n').count() + 1,
            column: before[line_start..].chars().count() + 1,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, column {}", self.line, self.column)
    }
}

/// One problem in a configuration: the key path it concerns (e.g. `schedule.times[1]`), why
/// it is a problem, and where the key is in the file when that is known.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// The dotted key path, with `[i]` for array elements; empty for the file as a whole.
    pub path: String,
    /// What is wrong, in words.
    pub reason: String,
    /// Where the key or its value is in the file.
    pub location: Option<Location>,
}

impl Issue {
    /// Creates an issue at `path` without a location; a [`Document`](crate::Document) adds
    /// the location when the issue is reported for a parsed file.
    pub fn new(path: impl Into<String>, reason: impl Into<String>) -> Self {
        Issue {
            path: path.into(),
            reason: reason.into(),
            location: None,
        }
    }
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.path.as_str(), self.location) {
            ("", Some(at)) => write!(f, "{at}: {}", self.reason),
            ("", None) => f.write_str(&self.reason),
            (path, Some(at)) => write!(f, "{path}: {} ({at})", self.reason),
            (path, None) => write!(f, "{path}: {}", self.reason),
        }
    }
}

/// Every issue found in one configuration, with the file it was read from. It is the error
/// of every fallible configuration function in the workspace.
#[derive(Debug, Clone, Default, PartialEq, Eq, thiserror::Error)]
pub struct ConfigError {
    /// The file, when the configuration was read from one.
    pub file: Option<PathBuf>,
    /// The issues, in the order the checks found them.
    pub issues: Vec<Issue>,
}

impl ConfigError {
    /// Tells whether no issue was found.
    pub fn is_empty(&self) -> bool {
        self.issues.is_empty()
    }

    /// Lists the key path of every issue (handy in tests and summaries).
    pub fn paths(&self) -> Vec<&str> {
        self.issues.iter().map(|i| i.path.as_str()).collect()
    }

    /// Names `file` as the file the issues are in.
    pub fn in_file(mut self, file: &Path) -> Self {
        self.file = Some(file.to_path_buf());
        self
    }

    /// Adds the issues of a failed `result` to these and returns the value of a successful
    /// one. A file with several owners gathers every owner's issues this way before failing.
    ///
    /// An issue at a key path already reported is left out: two owners may judge one key (the
    /// daemon's sections explain a removed `[devices]` key that the devices' own parse only
    /// calls unknown), and the first, more specific reason is the one to read.
    pub fn gather<T>(&mut self, result: Result<T, ConfigError>) -> Option<T> {
        match result {
            Ok(value) => Some(value),
            Err(error) => {
                for issue in error.issues {
                    let reported = !issue.path.is_empty()
                        && self.issues.iter().any(|known| known.path == issue.path);
                    if !reported {
                        self.issues.push(issue);
                    }
                }
                None
            }
        }
    }
}

impl From<Issue> for ConfigError {
    fn from(issue: Issue) -> Self {
        ConfigError {
            file: None,
            issues: vec![issue],
        }
    }
}

impl From<Vec<Issue>> for ConfigError {
    fn from(issues: Vec<Issue>) -> Self {
        ConfigError { file: None, issues }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.issues.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            match &self.file {
                Some(file) => write!(f, "{}: {issue}", file.display())?,
                None => write!(f, "{issue}")?,
            }
        }
        Ok(())
    }
}

/// The issues one section's checks find, each key named relative to the section and
/// reported under the section's own key path.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Issues {
    root: String,
    found: Vec<Issue>,
}

impl Issues {
    /// Starts collecting the issues of the section at key path `root` (empty for the
    /// document's top level).
    pub fn under(root: impl Into<String>) -> Self {
        Issues {
            root: root.into(),
            found: Vec::new(),
        }
    }

    /// Gives the full key path of `key`, a key path relative to the section.
    pub fn path(&self, key: &str) -> String {
        join(&self.root, key)
    }

    /// Records that `key` (relative to the section; empty for the section itself) has a
    /// problem.
    pub fn push(&mut self, key: impl AsRef<str>, reason: impl Into<String>) {
        let path = self.path(key.as_ref());
        self.found.push(Issue::new(path, reason));
    }

    /// Tells whether no issue was found.
    pub fn is_empty(&self) -> bool {
        self.found.is_empty()
    }

    /// Returns the issues found, in the order they were recorded.
    pub fn into_vec(self) -> Vec<Issue> {
        self.found
    }

    /// Returns `Ok` when no issue was found, and the issues as an error otherwise.
    pub fn into_result(self) -> Result<(), ConfigError> {
        if self.found.is_empty() {
            Ok(())
        } else {
            Err(self.found.into())
        }
    }
}

/// Joins a section's key path and a key path relative to it.
pub(crate) fn join(root: &str, key: &str) -> String {
    match (root, key) {
        ("", key) => key.to_string(),
        (root, "") => root.to_string(),
        (root, key) if key.starts_with('[') => format!("{root}{key}"),
        (root, key) => format!("{root}.{key}"),
    }
}

/// Reads the configuration file at `path`; a file that cannot be read is an issue of the
/// file as a whole.
pub fn read_file(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| {
        ConfigError::from(Issue::new("", format!("cannot read the file: {e}"))).in_file(path)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locations_count_lines_and_characters_from_one() {
        let text = "a = 1\nb = \"é\" x\n";
        assert_eq!(
            Location::of_offset(text, 0),
            Location { line: 1, column: 1 }
        );
        assert_eq!(
            Location::of_offset(text, 6),
            Location { line: 2, column: 1 }
        );
        // After the two-byte é: the ninth column, not the tenth.
        let x = text.find('x').unwrap();
        assert_eq!(
            Location::of_offset(text, x),
            Location { line: 2, column: 9 }
        );
        assert_eq!(
            Location::of_offset(text, 1000),
            Location { line: 3, column: 1 }
        );
    }

    #[test]
    fn an_issue_names_its_key_then_where_it_is() {
        let mut issue = Issue::new("schedule.times[1]", "hour 25 is outside 0-23");
        assert_eq!(
            issue.to_string(),
            "schedule.times[1]: hour 25 is outside 0-23"
        );
        issue.location = Some(Location {
            line: 48,
            column: 19,
        });
        assert_eq!(
            issue.to_string(),
            "schedule.times[1]: hour 25 is outside 0-23 (line 48, column 19)"
        );
        let whole = Issue {
            path: String::new(),
            reason: "unclosed table".into(),
            location: Some(Location {
                line: 15,
                column: 12,
            }),
        };
        assert_eq!(whole.to_string(), "line 15, column 12: unclosed table");
    }

    #[test]
    fn a_config_error_names_the_file_on_every_line() {
        let error = ConfigError::from(vec![Issue::new("a", "one"), Issue::new("b.c", "two")])
            .in_file(Path::new("/etc/difluxd/difluxd.toml"));
        assert_eq!(
            error.to_string(),
            "/etc/difluxd/difluxd.toml: a: one\n/etc/difluxd/difluxd.toml: b.c: two"
        );
        assert_eq!(error.paths(), ["a", "b.c"]);
    }

    #[test]
    fn issues_are_recorded_under_their_section() {
        let mut issues = Issues::under("sim");
        issues.push("clock.speed", "must be positive");
        issues.push("", "is empty");
        issues.push("[2]", "is odd");
        let paths: Vec<String> = issues.into_vec().into_iter().map(|i| i.path).collect();
        assert_eq!(paths, ["sim.clock.speed", "sim", "sim[2]"]);
        let mut top = Issues::under("");
        assert_eq!(top.path("station.name"), "station.name");
        assert_eq!(top.clone().into_result(), Ok(()));
        top.push("station.name", "must not be empty");
        assert_eq!(
            top.into_result().unwrap_err().to_string(),
            "station.name: must not be empty"
        );
    }

    #[test]
    fn gathering_keeps_every_owner_s_issues_once() {
        let mut all = ConfigError::default();
        assert_eq!(all.gather(Ok::<_, ConfigError>(3)), Some(3));
        let first = ConfigError::from(vec![
            Issue::new("devices.fluxgate.polarity", "is no longer a key"),
            Issue::new("", "cannot read"),
        ]);
        assert_eq!(all.gather(Err::<(), _>(first)), None);
        let second = ConfigError::from(vec![
            Issue::new("devices.fluxgate.polarity", "unknown field"),
            Issue::new("devices.inclinometer.timeout", "unknown field"),
            Issue::new("", "cannot read either"),
        ]);
        assert_eq!(all.gather(Err::<(), _>(second)), None);
        let reasons: Vec<&str> = all.issues.iter().map(|i| i.reason.as_str()).collect();
        assert_eq!(
            reasons,
            [
                "is no longer a key",
                "cannot read",
                "unknown field",
                "cannot read either"
            ]
        );
    }

    #[test]
    fn an_unreadable_file_is_named() {
        let missing = Path::new("/nonexistent/difluxd.toml");
        let error = read_file(missing).unwrap_err();
        assert_eq!(error.file.as_deref(), Some(missing));
        assert!(
            error
                .to_string()
                .starts_with("/nonexistent/difluxd.toml: cannot read the file: "),
            "{error}"
        );
    }
}
