//! Writes the BLV "Comments:" text that says how the adopted baseline was obtained.

use crate::calendar::date_string;
use crate::config::{AdoptConfig, Extrapolation, Method, Smoothing};
use crate::{AdoptedBaseline, Curve};

/// The longest comment line an IBFV2.00 file allows, in characters.
pub const BLV_COMMENT_WIDTH: usize = 53;

/// One component's adopted baseline, with the name and unit the comments give it.
#[derive(Debug, Clone, Copy)]
pub struct ComponentFit<'a> {
    /// Component name as in the file, e.g. "H", "D", "Z", "F".
    pub name: &'a str,
    /// Unit of its values, e.g. "nT" or "min".
    pub unit: &'a str,
    /// Its adopted baseline.
    pub fit: &'a AdoptedBaseline,
}

/// Writes the comment lines (each at most [`BLV_COMMENT_WIDTH`] characters) that describe the
/// method, the configuration, the discontinuities and each component's scatter.
pub fn describe(components: &[ComponentFit<'_>]) -> Vec<String> {
    let mut paragraphs = Vec::new();
    let Some(first) = components.first() else {
        return Vec::new();
    };
    let shared = components.iter().all(|c| c.fit.config == first.fit.config);
    if shared {
        paragraphs.push(format!(
            "Adopted baselines: {}",
            method_sentence(&first.fit.config)
        ));
    } else {
        for c in components {
            paragraphs.push(format!(
                "Adopted {} baseline: {}",
                c.name,
                method_sentence(&c.fit.config)
            ));
        }
    }
    let discontinuities = &first.fit.discontinuities;
    if discontinuities.is_empty() {
        paragraphs.push("No discontinuity declared: one segment.".to_string());
    } else {
        let list: Vec<String> = discontinuities
            .iter()
            .map(|d| {
                if d.reason.trim().is_empty() {
                    date_string(d.time)
                } else {
                    format!("{} ({})", date_string(d.time), d.reason.trim())
                }
            })
            .collect();
        paragraphs.push(format!(
            "Segments split at declared discontinuities: {}; flag d on those days.",
            list.join(", ")
        ));
    }
    for c in components {
        let many = c.fit.segments.len() > 1;
        for (k, seg) in c.fit.segments.iter().enumerate() {
            let label = if many {
                format!("{} segment {}", c.name, k + 1)
            } else {
                c.name.to_string()
            };
            if seg.curve == Curve::Empty {
                paragraphs.push(format!("{label}: no usable set, no adopted value."));
                continue;
            }
            let mut text = format!(
                "{label}: {} used, {} rejected, {} flagged",
                seg.used, seg.rejected, seg.flagged
            );
            if let Some(d) = seg.degree
                && (c.fit.config.method == Method::Spline || d != c.fit.config.degree)
            {
                text.push_str(&format!(", fitted with degree {d}"));
            }
            text.push_str(&format!(
                "; RMS {} {u}, robust sigma {} {u}.",
                fmt_stat(seg.rms),
                fmt_stat(seg.robust_sigma),
                u = c.unit
            ));
            paragraphs.push(text);
        }
    }
    paragraphs
        .iter()
        .flat_map(|p| wrap(p, BLV_COMMENT_WIDTH))
        .collect()
}

/// Writes the one sentence that describes the configured method.
fn method_sentence(cfg: &AdoptConfig) -> String {
    let curve = match cfg.method {
        Method::Polynomial => match cfg.degree {
            0 => "robust constant".to_string(),
            1 => "robust straight line".to_string(),
            d => format!("robust polynomial of degree {d}"),
        },
        Method::Spline => {
            let smoothing = match cfg.smoothing {
                Smoothing::Fixed(l) => format!("smoothing {}", trim_number(l)),
                Smoothing::Auto(_) => "smoothing by GCV".to_string(),
            };
            format!(
                "robust cubic smoothing spline (knots every {} d, {smoothing})",
                trim_number(cfg.knot_spacing_days)
            )
        }
    };
    let weights = match cfg.weight {
        crate::WeightFunction::None => "least squares".to_string(),
        w => format!(
            "reweighted least squares, {} c={}",
            w.name(),
            trim_number(cfg.tuning_constant())
        ),
    };
    let rejection = if cfg.reject_sigma.is_finite() {
        format!(
            "sets beyond {} robust sigma rejected",
            trim_number(cfg.reject_sigma)
        )
    } else {
        "no rejection".to_string()
    };
    let sources = if cfg.sources.is_empty() {
        String::new()
    } else {
        format!(" Fitted: sets of {} only.", cfg.sources.join(", "))
    };
    let ends = match cfg.extrapolation {
        Extrapolation::Hold => "held constant outside a segment's first and last set",
        Extrapolation::Extend => "extrapolated outside a segment's first and last set",
    };
    format!(
        "{curve}, fitted per segment by {weights}; {rejection}; flagged sets excluded; {ends}.{sources}"
    )
}

/// Formats a statistic with two decimals, or three below 0.1 (D baselines in minutes of arc).
fn fmt_stat(v: f64) -> String {
    if v.abs() < 0.1 {
        format!("{v:.3}")
    } else {
        format!("{v:.2}")
    }
}

/// Formats a configured number without trailing zeros, or with three decimals when it has a
/// fraction and would be longer than eight characters.
fn trim_number(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') && s.len() > 8 {
        format!("{v:.3}")
    } else {
        s
    }
}

/// Word-wraps `text` to lines of at most `width` characters; a word longer than `width`
/// is cut.
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let mut word = word.to_string();
        while word.chars().count() > width {
            if !line.is_empty() {
                lines.push(std::mem::take(&mut line));
            }
            let head: String = word.chars().take(width).collect();
            word = word.chars().skip(width).collect();
            lines.push(head);
        }
        let needed = line.chars().count() + usize::from(!line.is_empty()) + word.chars().count();
        if needed > width && !line.is_empty() {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(&word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_respects_width_and_keeps_words() {
        let text = "Adopted baselines: robust straight line per segment by reweighted least squares (Tukey biweight, c=4.685)";
        let lines = wrap(text, 53);
        assert!(lines.len() > 1);
        assert!(lines.iter().all(|l| l.chars().count() <= 53));
        assert_eq!(lines.join(" "), text);
        let long = wrap(&"x".repeat(120), 53);
        assert_eq!(long.len(), 3);
        assert_eq!(long.concat(), "x".repeat(120));
    }
}
