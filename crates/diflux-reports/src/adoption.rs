//! The adopted baseline of the stored series: one robust fit per component (N0, D0, Z0 or
//! X0, Y0, Z0, and the scalar baseline), flagged sets excluded, other instruments' sets
//! carried along for comparison.

use diflux_adopt::{AdoptConfig, AdoptedBaseline, Discontinuity, Observation};
use diflux_store::{AUTOMATIC, Baselines, VarOrientation};
use serde::Deserialize;

use crate::ReportError;
use crate::data::SetRow;
use diflux_model::time::unix_seconds;

/// An adoption configuration file (TOML): the `[adopt]` table of `diflux_adopt` and the
/// declared discontinuities.
///
/// ```toml
/// [adopt]
/// method = "spline"
/// knot_spacing_days = 30
///
/// [[discontinuity]]
/// at = "2026-07-14T10:00:00Z"   # or a date, meaning 00:00 UTC
/// reason = "variometer replaced"
/// ```
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdoptFile {
    /// The fit. When its `sources` is empty, only the automatic instrument is fitted (manual
    /// check measurements are compared, not fitted).
    #[serde(default)]
    pub adopt: AdoptConfig,
    /// Times where the baseline may jump.
    #[serde(default, rename = "discontinuity")]
    pub discontinuities: Vec<DiscontinuityEntry>,
}

/// One declared discontinuity.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscontinuityEntry {
    /// RFC 3339 instant, or a `YYYY-MM-DD` date (00:00 UTC).
    pub at: String,
    /// Why (instrument change, pier change, ...).
    #[serde(default)]
    pub reason: String,
}

impl AdoptFile {
    /// Parses the file's text; `name` names it in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, ReportError> {
        let config = |reason: String| ReportError::Config {
            path: name.to_string(),
            reason,
        };
        let file: AdoptFile = toml::from_str(text).map_err(|e| config(e.to_string()))?;
        file.adopt.validate().map_err(|e| config(e.to_string()))?;
        file.discontinuity_list()
            .map_err(|(k, reason)| config(format!("discontinuity {}: {reason}", k + 1)))?;
        Ok(file)
    }

    /// Reads and parses a file.
    pub fn read(path: &std::path::Path) -> Result<Self, ReportError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReportError::Config {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The discontinuities in time order, or the index of one that is wrong and why.
    pub fn discontinuity_list(&self) -> Result<Vec<Discontinuity>, (usize, String)> {
        let mut out = Vec::new();
        for (k, d) in self.discontinuities.iter().enumerate() {
            let t = if let Ok(t) = d.at.parse::<jiff::Timestamp>() {
                t
            } else {
                let date = crate::data::parse_date(&d.at).map_err(|_| {
                    (
                        k,
                        format!("at = {:?} is neither an RFC 3339 instant nor a date", d.at),
                    )
                })?;
                crate::data::midnight(date)
            };
            out.push(Discontinuity {
                time: unix_seconds(t),
                reason: d.reason.clone(),
            });
        }
        out.sort_by(|a, b| a.time.total_cmp(&b.time));
        Ok(out)
    }

    /// The fit configuration as used: `sources` defaults to the automatic instrument.
    pub fn effective_config(&self) -> AdoptConfig {
        let mut c = self.adopt.clone();
        if c.sources.is_empty() {
            c.sources = vec![AUTOMATIC.to_string()];
        }
        c
    }
}

/// One baseline component of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Component {
    /// Name in the BLV file and its comments ("H", "D", "Z", "X", "Y", "F").
    pub name: &'static str,
    /// Identifier in the plot and exports ("N0", "D0", "Z0", "X0", "Y0", "F0").
    pub id: &'static str,
    /// Panel heading.
    pub title: &'static str,
    /// Unit of the values ("nT" or "min" of arc).
    pub unit: &'static str,
}

const HEZ: [Component; 4] = [
    Component {
        name: "H",
        id: "N0",
        title: "N0: horizontal (magnetic north) baseline",
        unit: "nT",
    },
    Component {
        name: "D",
        id: "D0",
        title: "D0: declination baseline",
        unit: "min",
    },
    Component {
        name: "Z",
        id: "Z0",
        title: "Z0: vertical baseline",
        unit: "nT",
    },
    Component {
        name: "F",
        id: "F0",
        title: "F0: scalar baseline F(DI) - F(scalar)",
        unit: "nT",
    },
];
const XYZ: [Component; 4] = [
    Component {
        name: "X",
        id: "X0",
        title: "X0: north baseline",
        unit: "nT",
    },
    Component {
        name: "Y",
        id: "Y0",
        title: "Y0: east baseline",
        unit: "nT",
    },
    Component {
        name: "Z",
        id: "Z0",
        title: "Z0: vertical baseline",
        unit: "nT",
    },
    Component {
        name: "F",
        id: "F0",
        title: "F0: scalar baseline F(DI) - F(scalar)",
        unit: "nT",
    },
];

/// The four components of an orientation: three vector baselines and the scalar baseline.
pub fn components(o: VarOrientation) -> [Component; 4] {
    match o {
        VarOrientation::Hez => HEZ,
        VarOrientation::Xyz => XYZ,
    }
}

/// A set's value of component `k` (0..4) in the component's unit (D0 in minutes of arc).
pub fn component_value(row: &SetRow, k: usize) -> Option<f64> {
    let v = match (row.result.baselines, k) {
        (Baselines::Hez { h_nt, .. }, 0) => h_nt,
        (Baselines::Hez { d_rad, .. }, 1) => d_rad.to_degrees() * 60.0,
        (Baselines::Xyz { x_nt, .. }, 0) => x_nt,
        (Baselines::Xyz { y_nt, .. }, 1) => y_nt,
        (Baselines::Hez { z_nt, .. } | Baselines::Xyz { z_nt, .. }, 2) => z_nt,
        (_, 3) => return row.result.baseline_f_nt,
        _ => return None,
    };
    Some(v)
}

/// The fit of one component.
#[derive(Debug, Clone)]
pub struct ComponentAdoption {
    /// Which component.
    pub component: Component,
    /// The fit; `None` when no set has this component (e.g. no scalar baseline stored).
    pub fit: Option<AdoptedBaseline>,
    /// For each of the fit's observations (in order), the index of its row.
    pub rows: Vec<usize>,
}

/// The adopted baselines of a series.
#[derive(Debug, Clone)]
pub struct Adoption {
    /// Orientation of the series.
    pub orientation: VarOrientation,
    /// The configuration used (with `sources` filled in).
    pub config: AdoptConfig,
    /// The discontinuities declared.
    pub discontinuities: Vec<Discontinuity>,
    /// One per component, in file order.
    pub components: Vec<ComponentAdoption>,
}

impl Adoption {
    /// Whether a row's instrument is fitted (the others are compared).
    pub fn is_fitted(&self, row: &SetRow) -> bool {
        self.config.sources.contains(&row.instrument)
    }

    /// The comment lines of the BLV file describing the fits.
    pub fn describe(&self) -> Vec<String> {
        let fits: Vec<diflux_adopt::ComponentFit<'_>> = self
            .components
            .iter()
            .filter_map(|c| {
                c.fit.as_ref().map(|fit| diflux_adopt::ComponentFit {
                    name: c.component.name,
                    unit: c.component.unit,
                    fit,
                })
            })
            .collect();
        diflux_adopt::describe(&fits)
    }

    /// The adopted value of component `k` at Unix time `t`.
    pub fn value_at(&self, k: usize, t: f64) -> Option<f64> {
        self.components.get(k)?.fit.as_ref()?.value_at(t)
    }
}

fn orientation_name(o: VarOrientation) -> &'static str {
    o.as_str()
}

/// The orientation shared by every row (the fitted instrument's first set decides);
/// an error names the first set that differs.
pub fn series_orientation(
    rows: &[SetRow],
    config: &AdoptConfig,
) -> Result<VarOrientation, ReportError> {
    let first = rows
        .iter()
        .find(|r| config.sources.contains(&r.instrument))
        .or(rows.first())
        .map_or(VarOrientation::Hez, SetRow::orientation);
    if let Some(odd) = rows.iter().find(|r| r.orientation() != first) {
        return Err(ReportError::MixedOrientation {
            set_id: odd.set_id,
            observation_id: odd.observation_id,
            instrument: odd.instrument.clone(),
            found: orientation_name(odd.orientation()),
            expected: orientation_name(first),
        });
    }
    Ok(first)
}

/// Fits every component over `rows`: flagged (bad) sets excluded, only the configured
/// instruments fitted (default: the automatic one), the rest carried with residuals.
pub fn adopt(rows: &[SetRow], file: &AdoptFile) -> Result<Adoption, ReportError> {
    let config = file.effective_config();
    let discontinuities = file
        .discontinuity_list()
        .map_err(|(k, reason)| ReportError::Config {
            path: "adoption".into(),
            reason: format!("discontinuity {}: {reason}", k + 1),
        })?;
    let orientation = series_orientation(rows, &config)?;
    let mut out = Vec::new();
    for (k, component) in components(orientation).into_iter().enumerate() {
        let mut obs = Vec::new();
        let mut idx = Vec::new();
        for (i, row) in rows.iter().enumerate() {
            if let Some(v) = component_value(row, k) {
                let mut o = Observation::new(row.time(), v, row.instrument.clone());
                if !row.is_good() {
                    o = o.flagged();
                }
                obs.push(o);
                idx.push(i);
            }
        }
        // A scalar baseline only the compared instruments have is no series to adopt.
        let fitted = obs.iter().any(|o| config.sources.contains(&o.source));
        let fit = if obs.is_empty() || (k == 3 && !fitted) {
            None
        } else {
            Some(
                diflux_adopt::fit(&obs, &discontinuities, &config).map_err(|source| {
                    ReportError::Adopt {
                        component: component.id.to_string(),
                        source,
                    }
                })?,
            )
        };
        out.push(ComponentAdoption {
            component,
            fit,
            rows: idx,
        });
    }
    Ok(Adoption {
        orientation,
        config,
        discontinuities,
        components: out,
    })
}
