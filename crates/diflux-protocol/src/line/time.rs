//! The layouts of a line's time fields: a calendar date, a time of day, or both, in UTC,
//! written with `strftime`-like directives of fixed width.
//!
//! The directives are read strictly (every digit present, nothing else accepted) and the
//! calendar is `civil`'s: a 13th month, 29 February of a common year or second 60 name no
//! time. (jiff's own `strptime` is lenient about widths and reads second 60 as 59, which
//! would let a malformed or leap-second line through as another time.)

use crate::civil;

/// What a time field's text is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum TimeKind {
    /// A calendar date; its value is the Unix time (ms) of its 00:00 UTC.
    Date,
    /// A time of day (UTC); its value is milliseconds since midnight.
    TimeOfDay,
    /// A date and time (UTC); its value is the Unix time in milliseconds.
    DateTime,
}

/// One directive or literal character of a layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Item {
    Literal(char),
    Year,
    Month,
    Day,
    Hour,
    Minute,
    Second,
    /// Fractional seconds: exactly the given number of digits, or (without) 1 to 9 digits
    /// read and 3 written.
    Fraction(Option<usize>),
}

impl Item {
    fn width(self) -> usize {
        match self {
            Self::Year => 4,
            _ => 2,
        }
    }
}

/// A checked layout of one time field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct TimeLayout {
    items: Vec<Item>,
}

/// The directives a layout may use, for error messages.
const DIRECTIVES: &str = "%Y (4-digit year), %m, %d, %H, %M, %S (2 digits each), %f (fraction \
     of a second, 1 to 9 digits; %1f..%9f exactly that many), %% (a literal %)";

impl TimeLayout {
    /// Reads a layout such as `%Y%m%d` or `%H%M%S.%1f` and checks that it has the directives
    /// its kind needs, each once.
    pub(crate) fn new(kind: TimeKind, layout: &str) -> Result<Self, String> {
        let mut items = Vec::new();
        let mut chars = layout.chars().peekable();
        while let Some(c) = chars.next() {
            if c != '%' {
                items.push(Item::Literal(c));
                continue;
            }
            let item = match chars.next() {
                Some('%') => Item::Literal('%'),
                Some('Y') => Item::Year,
                Some('m') => Item::Month,
                Some('d') => Item::Day,
                Some('H') => Item::Hour,
                Some('M') => Item::Minute,
                Some('S') => Item::Second,
                Some('f') => Item::Fraction(None),
                Some(n @ '1'..='9') if chars.peek() == Some(&'f') => {
                    chars.next();
                    Item::Fraction(Some(n as usize - '0' as usize))
                }
                Some(other) => {
                    return Err(format!(
                        "unknown directive %{other} in \"{layout}\" (known: {DIRECTIVES})"
                    ));
                }
                None => return Err(format!("\"{layout}\" ends with a lone %")),
            };
            items.push(item);
        }
        let (date, time) = match kind {
            TimeKind::Date => (true, false),
            TimeKind::TimeOfDay => (false, true),
            TimeKind::DateTime => (true, true),
        };
        let needed = [
            ("%Y", Item::Year, date),
            ("%m", Item::Month, date),
            ("%d", Item::Day, date),
            ("%H", Item::Hour, time),
            ("%M", Item::Minute, time),
            ("%S", Item::Second, time),
        ];
        for (name, item, wanted) in needed {
            match (wanted, items.iter().filter(|i| **i == item).count()) {
                (true, 1) | (false, 0) => {}
                (true, 0) => return Err(format!("\"{layout}\" has no {name}")),
                (true, _) => return Err(format!("\"{layout}\" has {name} more than once")),
                (false, _) => {
                    return Err(format!(
                        "\"{layout}\" has {name}, which a {} does not have",
                        kind.noun()
                    ));
                }
            }
        }
        match items
            .iter()
            .filter(|i| matches!(i, Item::Fraction(_)))
            .count()
        {
            0 => {}
            1 if time => {}
            1 => return Err(format!("\"{layout}\" has %f, which a date does not have")),
            _ => return Err(format!("\"{layout}\" has %f more than once")),
        }
        Ok(Self { items })
    }

    /// Reads `text` exactly in the layout: the Unix ms of the date's midnight, the ms since
    /// midnight of a time of day, or the Unix ms of a date and time; `None` if the text is
    /// not in the layout or names no time. Digits finer than a millisecond are dropped.
    pub(crate) fn read(&self, text: &str) -> Option<i64> {
        let mut rest = text;
        let mut fields = [1970u32, 1, 1, 0, 0, 0, 0];
        for item in &self.items {
            let (slot, digits) = match *item {
                Item::Literal(c) => {
                    rest = rest.strip_prefix(c)?;
                    continue;
                }
                Item::Fraction(width) => {
                    let n = rest.bytes().take_while(u8::is_ascii_digit).count();
                    let n = match width {
                        Some(w) if n >= w => w,
                        None if (1..=9).contains(&n) => n,
                        _ => return None,
                    };
                    let (digits, tail) = rest.split_at(n);
                    rest = tail;
                    // Milliseconds: the first three digits, padded on the right.
                    let ms: String = digits.chars().chain("00".chars()).take(3).collect();
                    fields[6] = ms.parse().ok()?;
                    continue;
                }
                Item::Year => (0, 4),
                Item::Month => (1, 2),
                Item::Day => (2, 2),
                Item::Hour => (3, 2),
                Item::Minute => (4, 2),
                Item::Second => (5, 2),
            };
            let digits_here = rest.get(..digits)?;
            if !digits_here.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            fields[slot] = digits_here.parse().ok()?;
            rest = &rest[digits..];
        }
        if !rest.is_empty() {
            return None;
        }
        let [year, month, day, hour, minute, second, ms] = fields;
        civil::unix_ms_of_fields(year, month, day, hour, minute, second, ms)
    }

    /// Writes the instant `unix_ms` in the layout (a date layout its date, a time-of-day
    /// layout its time of day, both UTC).
    pub(crate) fn write(&self, unix_ms: i64) -> String {
        let t = civil::utc_datetime(unix_ms);
        let mut out = String::new();
        for item in &self.items {
            let value = match *item {
                Item::Literal(c) => {
                    out.push(c);
                    continue;
                }
                Item::Fraction(width) => {
                    let nanos = format!("{:09}", t.subsec_nanosecond());
                    out.push_str(&nanos[..width.unwrap_or(3)]);
                    continue;
                }
                Item::Year => i32::from(t.year()),
                Item::Month => i32::from(t.month()),
                Item::Day => i32::from(t.day()),
                Item::Hour => i32::from(t.hour()),
                Item::Minute => i32::from(t.minute()),
                Item::Second => i32::from(t.second()),
            };
            out.push_str(&format!("{value:0width$}", width = item.width()));
        }
        out
    }
}

impl TimeKind {
    fn noun(self) -> &'static str {
        match self {
            Self::Date => "date",
            Self::TimeOfDay => "time of day",
            Self::DateTime => "date and time",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: i64 = 1_797_063_330_500; // 2026-12-12 08:15:30.5

    #[test]
    fn the_gsm90_layouts_read_and_write_exactly() {
        let date = TimeLayout::new(TimeKind::Date, "%Y%m%d").unwrap();
        let time = TimeLayout::new(TimeKind::TimeOfDay, "%H%M%S.%1f").unwrap();
        assert_eq!(date.write(T), "20261212");
        assert_eq!(time.write(T), "081530.5");
        assert_eq!(
            date.read("20261212").unwrap() + time.read("081530.5").unwrap(),
            T
        );
        assert_eq!(time.read("000000.0"), Some(0));
    }

    #[test]
    fn a_date_and_time_with_a_t_and_milliseconds() {
        let l = TimeLayout::new(TimeKind::DateTime, "%Y-%m-%dT%H:%M:%S.%fZ").unwrap();
        assert_eq!(l.write(T), "2026-12-12T08:15:30.500Z");
        assert_eq!(l.read("2026-12-12T08:15:30.500Z"), Some(T));
        assert_eq!(l.read("2026-12-12T08:15:30.5Z"), Some(T));
        // Finer digits are dropped, as the civil conversions do.
        assert_eq!(l.read("2026-12-12T08:15:30.500999Z"), Some(T));
        assert_eq!(l.read("2026-12-12T08:15:30.Z"), None);
        assert_eq!(l.read("2026-12-12 08:15:30.5Z"), None);
        assert_eq!(l.read("2026-12-12T08:15:30.5"), None);
        assert_eq!(l.read("2026-12-12T08:15:30.5Zx"), None);
    }

    #[test]
    fn what_names_no_time_is_refused() {
        let l = TimeLayout::new(TimeKind::DateTime, "%Y%m%d %H%M%S").unwrap();
        assert!(l.read("20261212 081530").is_some());
        for bad in [
            "20261312 081530",
            "20250229 081530",
            "20261212 081560",
            "20261212 241530",
            "2026121 081530",
            "2026121x 081530",
            "+2026121 081530",
            "20261212 08153",
            "",
        ] {
            assert_eq!(l.read(bad), None, "{bad}");
        }
        let f = TimeLayout::new(TimeKind::TimeOfDay, "%H%M%S.%1f").unwrap();
        assert_eq!(f.read("081530.55"), None);
        assert_eq!(f.read("081530."), None);
    }

    #[test]
    fn layouts_must_fit_their_kind() {
        let err = |k, l| TimeLayout::new(k, l).unwrap_err();
        assert!(err(TimeKind::Date, "%Y%m").contains("no %d"));
        assert!(err(TimeKind::Date, "%Y%m%d%H").contains("%H, which a date"));
        assert!(err(TimeKind::Date, "%Y%m%d.%f").contains("%f, which a date"));
        assert!(err(TimeKind::TimeOfDay, "%H%M").contains("no %S"));
        assert!(err(TimeKind::TimeOfDay, "%H%M%S%S").contains("more than once"));
        assert!(err(TimeKind::TimeOfDay, "%H%M%S.%f%f").contains("more than once"));
        assert!(err(TimeKind::DateTime, "%Y%m%dT%H%M%S%z").contains("unknown directive %z"));
        assert!(err(TimeKind::DateTime, "%Y%m%dT%H%M%S%").contains("lone %"));
        let pct = TimeLayout::new(TimeKind::TimeOfDay, "%H%%%M%S").unwrap();
        assert_eq!(pct.read("08%1530"), Some(29_730_000));
        assert_eq!(pct.write(T), "08%1530");
    }
}
