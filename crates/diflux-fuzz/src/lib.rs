//! Mutations of valid input files for the fuzz tests of the parsers of outside input.
//!
//! A fuzz test starts from a valid file of the repository and applies a few random edits
//! (bytes replaced, inserted or deleted, lines dropped or repeated, digits changed), so that
//! most cases get past the first line and reach the checks deep in a parser. The tests run
//! proptest's default number of cases in the suite; `PROPTEST_CASES` sets a longer campaign.

use proptest::prelude::*;

/// One edit of a file's bytes; positions are taken modulo the length at the time.
#[derive(Debug, Clone)]
pub enum Edit {
    /// The byte at a position replaced by another.
    Replace(usize, u8),
    /// Bytes inserted at a position.
    Insert(usize, Vec<u8>),
    /// Up to a number of bytes deleted from a position.
    Delete(usize, usize),
    /// A line deleted with its line end.
    DropLine(usize),
    /// A line written twice.
    RepeatLine(usize),
    /// A digit changed to another digit, so that numbers stay numbers.
    Digit(usize, u8),
}

/// One random edit.
pub fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(at, b)| Edit::Replace(at, b)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..12))
            .prop_map(|(at, bytes)| Edit::Insert(at, bytes)),
        (any::<usize>(), 1usize..40).prop_map(|(at, n)| Edit::Delete(at, n)),
        any::<usize>().prop_map(Edit::DropLine),
        any::<usize>().prop_map(Edit::RepeatLine),
        (any::<usize>(), 0u8..10).prop_map(|(at, d)| Edit::Digit(at, d)),
    ]
}

/// A few random edits, applied in turn by [`mutate`].
pub fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(), 1..6)
}

/// The byte ranges of the lines of `bytes`, each with its line end.
fn line_ranges(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut ranges = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            ranges.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        ranges.push((start, bytes.len()));
    }
    ranges
}

/// `seed` with the edits applied, as text (invalid UTF-8 replaced, as a reader of a file
/// with a bad byte would see it through a lossy decoding).
pub fn mutate(seed: &str, edits: &[Edit]) -> String {
    let mut bytes = seed.as_bytes().to_vec();
    for e in edits {
        let len = bytes.len().max(1);
        match e {
            Edit::Replace(at, b) => {
                if !bytes.is_empty() {
                    bytes[at % len] = *b;
                }
            }
            Edit::Insert(at, new) => {
                let at = at % (bytes.len() + 1);
                bytes.splice(at..at, new.iter().copied());
            }
            Edit::Delete(at, n) => {
                let at = at % len;
                let end = (at + n).min(bytes.len());
                bytes.drain(at.min(end)..end);
            }
            Edit::DropLine(k) | Edit::RepeatLine(k) => {
                let lines = line_ranges(&bytes);
                if lines.is_empty() {
                    continue;
                }
                let (a, b) = lines[k % lines.len()];
                if matches!(e, Edit::DropLine(_)) {
                    bytes.drain(a..b);
                } else {
                    let line = bytes[a..b].to_vec();
                    bytes.splice(b..b, line);
                }
            }
            Edit::Digit(at, d) => {
                let digits: Vec<usize> = (0..bytes.len())
                    .filter(|&i| bytes[i].is_ascii_digit())
                    .collect();
                if !digits.is_empty() {
                    bytes[digits[at % digits.len()]] = b'0' + d;
                }
            }
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// The number of lines of a text as an editor counts them, for checking that an error's
/// line lies within the file.
pub fn line_count(text: &str) -> usize {
    text.lines().count()
}
