//! Input quoted back in messages. A bad value is shown so that whoever reads the message
//! recognises it in the file, but never whole when it is long (a 10 MB line, a number written
//! with 309 digits): the message would bury the problem, or a terminal under it.

/// The most characters of a bad value that a message shows.
pub const MAX_CHARS: usize = 40;

/// Returns `text` quoted as a message shows it: in double quotes with control characters
/// escaped, cut after [`MAX_CHARS`] characters with the length of the whole said.
pub fn quoted(text: &str) -> String {
    match cut(text, MAX_CHARS) {
        None => format!("{text:?}"),
        Some((head, length)) => format!("{head:?}… ({length} characters)"),
    }
}

/// The first `max` characters of `text` and its length in characters, when it is longer.
fn cut(text: &str, max: usize) -> Option<(String, usize)> {
    let length = text.chars().count();
    (length > max).then(|| (text.chars().take(max).collect(), length))
}

/// The most characters of a message made by another library around a bad value.
pub const MAX_MESSAGE_CHARS: usize = 200;

/// Returns `message` cut after [`MAX_MESSAGE_CHARS`] characters with the length of the whole
/// said: for a message that quotes input whole (serde's `invalid type: string "…"`).
pub fn clipped(message: &str) -> String {
    match cut(message, MAX_MESSAGE_CHARS) {
        None => message.to_string(),
        Some((head, length)) => format!("{head}… ({length} characters)"),
    }
}

/// Returns a number as a message shows it: as Rust writes it when that is short, else in
/// scientific notation (`1e308`, not 309 digits).
pub fn number(value: f64) -> String {
    let plain = value.to_string();
    if plain.len() <= 24 {
        plain
    } else {
        format!("{value:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_text_is_cut_and_its_length_said() {
        assert_eq!(quoted("I9"), "\"I9\"");
        assert_eq!(quoted("a\u{1b}[2J"), "\"a\\u{1b}[2J\"");
        let long = "x".repeat(10_000_000);
        let q = quoted(&long);
        assert!(q.len() < 80, "{q}");
        assert!(q.ends_with("… (10000000 characters)"), "{q}");
        assert_eq!(
            quoted(&"é".repeat(41))
                .chars()
                .filter(|&c| c == 'é')
                .count(),
            40
        );
    }

    #[test]
    fn huge_and_tiny_numbers_are_written_short() {
        assert_eq!(number(12.5), "12.5");
        assert_eq!(number(-100000.0), "-100000");
        assert_eq!(number(1e308), "1e308");
        assert_eq!(number(-1.5e-300), "-1.5e-300");
        assert!(number(f64::MAX).len() < 30);
    }
}
