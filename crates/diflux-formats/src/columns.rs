//! Which columns of a variometer file hold which vector component, decided by the columns'
//! letters in whatever order they come (`EHZF`, `HEZF`, `HDZF`, `XYZF`, `DHZF`, …), with a
//! configured orientation only as an override that must agree with the letters.
//!
//! `H E Z` is an HEZ-oriented variometer; `H D Z` is one too, with D in minutes of arc turned
//! into E (nT); `X Y Z` is XYZ. Letters that name none of these (e.g. `U V Z`) need the
//! override, which then takes the first three non-scalar columns in file order.

use diflux_model::Orientation;

/// Minutes of arc in a radian.
const ARCMIN_PER_RAD: f64 = 180.0 * 60.0 / std::f64::consts::PI;

/// Where a file's vector components are and how to read them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// The variometer orientation the values are given in.
    pub orientation: Orientation,
    /// The column of each component, in the orientation's order (h, e, z or x, y, z); for a
    /// file with D, the second is the D column.
    pub columns: [usize; 3],
    /// Whether the second column is D in minutes of arc, to be turned into E.
    pub declination: bool,
}

/// Why the columns cannot be read as a vector.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// Letters that name no orientation, and no override.
    #[error(
        "columns {letters} name no variometer orientation (H E Z, H D Z or X Y Z, in any \
         order): give the orientation"
    )]
    Unknown {
        /// The file's column letters.
        letters: String,
    },
    /// Letters that name one orientation, an override that names the other.
    #[error(
        "columns {letters} name an {named} variometer, but the orientation given is {given}: \
         the file's letters decide (drop the override or correct it)"
    )]
    Contradicts {
        /// The file's column letters.
        letters: String,
        /// The orientation they name.
        named: &'static str,
        /// The orientation given.
        given: &'static str,
    },
}

/// The name of an orientation as the files and the configuration write it.
pub fn orientation_name(o: Orientation) -> &'static str {
    match o {
        Orientation::Hez => "HEZ",
        Orientation::Xyz => "XYZ",
    }
}

pub(crate) fn spaced(elements: &[char]) -> String {
    elements
        .iter()
        .map(char::to_string)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The layout of a file whose columns hold `elements` (upper-case letters, as
/// [`crate::iaga2002::IagaFile::elements`]); `given` is the configured orientation, if any.
pub fn layout(elements: &[char; 4], given: Option<Orientation>) -> Result<Layout, LayoutError> {
    let at = |c: char| elements.iter().position(|&e| e == c);
    let named = match (at('H'), at('E'), at('D'), at('X'), at('Y'), at('Z')) {
        (Some(h), Some(e), _, _, _, Some(z)) => Some((Orientation::Hez, [h, e, z], false)),
        (Some(h), None, Some(d), _, _, Some(z)) => Some((Orientation::Hez, [h, d, z], true)),
        (_, _, _, Some(x), Some(y), Some(z)) => Some((Orientation::Xyz, [x, y, z], false)),
        _ => None,
    };
    let letters = spaced(elements);
    match (named, given) {
        (Some((o, columns, declination)), g) => {
            if let Some(g) = g
                && g != o
            {
                return Err(LayoutError::Contradicts {
                    letters,
                    named: orientation_name(o),
                    given: orientation_name(g),
                });
            }
            Ok(Layout {
                orientation: o,
                columns,
                declination,
            })
        }
        (None, Some(g)) => {
            let vector: Vec<usize> = (0..4)
                .filter(|&k| !matches!(elements[k], 'F' | 'G' | 'S'))
                .take(3)
                .collect();
            match vector[..] {
                [a, b, c] => Ok(Layout {
                    orientation: g,
                    columns: [a, b, c],
                    declination: false,
                }),
                _ => Err(LayoutError::Unknown { letters }),
            }
        }
        (None, None) => Err(LayoutError::Unknown { letters }),
    }
}

impl Layout {
    /// The file's letters of the three columns used, in the orientation's order (e.g.
    /// `['H', 'D', 'Z']`).
    pub fn letters(&self, elements: &[char; 4]) -> [char; 3] {
        self.columns.map(|c| elements[c])
    }

    /// The vector from the three columns' values (in [`Layout::columns`] order): H and D
    /// (minutes of arc) become h = H cos D and e = H sin D, the components of an HEZ
    /// variometer whose h axis is the direction D is counted from.
    pub fn vector(&self, values: [f64; 3]) -> [f64; 3] {
        if self.declination {
            let (h, d) = (values[0], values[1] / ARCMIN_PER_RAD);
            [h * d.cos(), h * d.sin(), values[2]]
        } else {
            values
        }
    }
}
