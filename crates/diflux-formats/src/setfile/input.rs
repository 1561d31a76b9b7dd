//! The input document and its conversion to the model's [`ReadingSet`].

use super::SetFileError;
use diflux_model::angles::{ARCSEC, DEG, wrap_tau};
use diflux_model::time::{timestamp, unix_seconds};
use diflux_model::{Kind, Limits, Method, Orientation, Pose, Position, Reading, ReadingSet};
use serde::{Deserialize, Serialize};

/// Reduction method named in a set file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MethodName {
    /// The exact reduction.
    Exact,
    /// The first-order compensation.
    FirstOrder,
}

impl From<MethodName> for Method {
    fn from(m: MethodName) -> Self {
        match m {
            MethodName::Exact => Method::Exact,
            MethodName::FirstOrder => Method::FirstOrder,
        }
    }
}

/// One set file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetFile {
    /// Preferred method; the command line overrides it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<MethodName>,
    /// The azimuth mark; without it φ is already true azimuth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mark: Option<MarkFile>,
    /// Pier difference: F at the DI pier minus F at the scalar pier (nT).
    #[serde(rename = "delta_f_nT", default)]
    pub delta_f_nt: f64,
    /// The variometer; without it the field is constant over the set and no baselines result.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variometer: Option<VariometerFile>,
    /// Largest accepted residual after the exact fit (nT, default 5).
    #[serde(
        rename = "max_residual_nT",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub max_residual_nt: Option<f64>,
    /// Largest accepted distance of a reading from its nominal position (degrees, default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_stop_deviation_deg: Option<f64>,
    /// The fluxgate's scale value assumed when no reading is a scale reading (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fluxgate_scale: Option<f64>,
    /// The fluxgate readings.
    pub readings: Vec<ReadingFile>,
}

/// The azimuth mark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkFile {
    /// True azimuth of the mark from the DI pier (degrees).
    pub azimuth_deg: f64,
    /// Circle readings pointing at the mark, in both faces.
    pub readings: Vec<MarkReadingFile>,
}

/// One pointing at the mark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkReadingFile {
    /// Raw horizontal circle (degrees).
    pub phi_deg: f64,
    /// Horizontal axis, about 0 or 180 (degrees).
    pub beta_deg: f64,
}

/// The variometer's orientation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariometerFile {
    /// `"HEZ"` or `"XYZ"`.
    pub orientation: String,
}

/// Variometer components at one reading (`h, e, z` or `x, y, z`, nT).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VarValues {
    /// HEZ: magnetic-north component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h: Option<f64>,
    /// HEZ: magnetic-east component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub e: Option<f64>,
    /// XYZ: north component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    /// XYZ: east component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    /// Vertical component (both orientations).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<f64>,
}

/// One fluxgate reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReadingFile {
    /// `"D"` or `"I"`.
    pub kind: String,
    /// `"D1"` … `"I4"`, when the producer knows it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<String>,
    /// RFC 3339 time of the reading.
    pub time: String,
    /// Horizontal circle φ (degrees).
    pub phi_deg: f64,
    /// Horizontal axis β (degrees).
    pub beta_deg: f64,
    /// Fluxgate output S (nT).
    #[serde(rename = "s_nT")]
    pub s_nt: f64,
    /// Vertical-axis tilt A (arcsec).
    #[serde(default)]
    pub tilt_a_arcsec: f64,
    /// Vertical-axis tilt B (arcsec).
    #[serde(default)]
    pub tilt_b_arcsec: f64,
    /// Scalar F at the scalar pier (nT).
    #[serde(rename = "f_nT", default, skip_serializing_if = "Option::is_none")]
    pub f_nt: Option<f64>,
    /// Variometer values at this time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub var: Option<VarValues>,
    /// Taken at a deliberate offset from its position's null to measure the fluxgate's scale
    /// value (the position is then the one it is offset from).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub scale_reading: bool,
}

/// Largest accepted |angle| in a set file (degrees).
const MAX_ANGLE_DEG: f64 = 360.0;
/// Largest accepted |tilt| (arcsec): beyond this an inclinometer is out of its range.
const MAX_TILT_ARCSEC: f64 = 3600.0;
/// Largest accepted |S| (nT): beyond this no fluxgate is near a null.
const MAX_S_NT: f64 = 100_000.0;
/// Accepted total intensities (nT): the Earth's field is 22 000 to 67 000 nT.
const F_RANGE_NT: (f64, f64) = (10_000.0, 100_000.0);

fn invalid(path: impl Into<String>, reason: impl Into<String>) -> SetFileError {
    SetFileError::Invalid {
        path: path.into(),
        reason: reason.into(),
    }
}

fn check_range(path: &str, value: f64, lo: f64, hi: f64) -> Result<(), SetFileError> {
    if !value.is_finite() {
        return Err(invalid(path, "not a finite number"));
    }
    if value < lo || value > hi {
        return Err(invalid(
            path,
            format!("{value} is out of range [{lo}, {hi}]"),
        ));
    }
    Ok(())
}

impl SetFile {
    /// The variometer orientation, if any.
    pub fn orientation(&self) -> Result<Option<Orientation>, SetFileError> {
        match self.variometer.as_ref().map(|v| v.orientation.as_str()) {
            None => Ok(None),
            Some("HEZ") => Ok(Some(Orientation::Hez)),
            Some("XYZ") => Ok(Some(Orientation::Xyz)),
            Some(other) => Err(invalid(
                "variometer.orientation",
                format!("\"{other}\" is neither \"HEZ\" nor \"XYZ\""),
            )),
        }
    }

    /// Checks every field against the format's ranges.
    pub fn check(&self) -> Result<(), SetFileError> {
        let orientation = self.orientation()?;
        check_range("delta_f_nT", self.delta_f_nt, -1000.0, 1000.0)?;
        if let Some(v) = self.max_residual_nt {
            check_range("max_residual_nT", v, 1e-6, 1e6)?;
        }
        if let Some(v) = self.max_stop_deviation_deg {
            check_range("max_stop_deviation_deg", v, 1e-6, 45.0)?;
        }
        if let Some(v) = self.fluxgate_scale {
            check_range("fluxgate_scale", v, 0.5, 1.5)?;
        }
        if let Some(mark) = &self.mark {
            check_range(
                "mark.azimuth_deg",
                mark.azimuth_deg,
                -MAX_ANGLE_DEG,
                MAX_ANGLE_DEG,
            )?;
            if mark.readings.is_empty() {
                return Err(invalid(
                    "mark.readings",
                    "at least one mark reading is needed",
                ));
            }
            for (k, m) in mark.readings.iter().enumerate() {
                check_range(
                    &format!("mark.readings[{k}].phi_deg"),
                    m.phi_deg,
                    -MAX_ANGLE_DEG,
                    MAX_ANGLE_DEG,
                )?;
                check_range(
                    &format!("mark.readings[{k}].beta_deg"),
                    m.beta_deg,
                    -MAX_ANGLE_DEG,
                    MAX_ANGLE_DEG,
                )?;
            }
        }
        if self.readings.is_empty() {
            return Err(invalid("readings", "the set has no readings"));
        }
        for (k, r) in self.readings.iter().enumerate() {
            let p = |field: &str| format!("readings[{k}].{field}");
            let kind = match r.kind.as_str() {
                "D" => Kind::Declination,
                "I" => Kind::Inclination,
                other => {
                    return Err(invalid(
                        p("kind"),
                        format!("\"{other}\" is neither \"D\" nor \"I\""),
                    ));
                }
            };
            if let Some(pos) = &r.position {
                match Position::parse(pos) {
                    None => {
                        return Err(invalid(
                            p("position"),
                            format!("\"{pos}\" is not one of D1..D4, I1..I4"),
                        ));
                    }
                    Some(position) if position.kind() != kind => {
                        return Err(invalid(
                            p("position"),
                            format!("{pos} is not a position of kind \"{}\"", r.kind),
                        ));
                    }
                    Some(_) => {}
                }
            }
            r.time.parse::<jiff::Timestamp>().map_err(|e| {
                invalid(
                    p("time"),
                    format!("\"{}\" is not an RFC 3339 time: {e}", r.time),
                )
            })?;
            check_range(&p("phi_deg"), r.phi_deg, -MAX_ANGLE_DEG, MAX_ANGLE_DEG)?;
            check_range(&p("beta_deg"), r.beta_deg, -MAX_ANGLE_DEG, MAX_ANGLE_DEG)?;
            check_range(&p("s_nT"), r.s_nt, -MAX_S_NT, MAX_S_NT)?;
            check_range(
                &p("tilt_a_arcsec"),
                r.tilt_a_arcsec,
                -MAX_TILT_ARCSEC,
                MAX_TILT_ARCSEC,
            )?;
            check_range(
                &p("tilt_b_arcsec"),
                r.tilt_b_arcsec,
                -MAX_TILT_ARCSEC,
                MAX_TILT_ARCSEC,
            )?;
            if let Some(f) = r.f_nt {
                check_range(&p("f_nT"), f, F_RANGE_NT.0, F_RANGE_NT.1)?;
            }
            match (orientation, &r.var) {
                (None, Some(_)) => {
                    return Err(invalid(
                        p("var"),
                        "variometer values given but the set has no \"variometer\"",
                    ));
                }
                (Some(_), None) => {
                    return Err(invalid(p("var"), "missing: the set has a variometer"));
                }
                (Some(o), Some(v)) => {
                    v.components(o).map_err(|(field, reason)| {
                        invalid(format!("{}.{field}", p("var")), reason)
                    })?;
                }
                (None, None) => {}
            }
        }
        if self.readings.iter().all(|r| r.scale_reading) {
            return Err(invalid(
                "readings",
                "every reading is a scale reading: the set needs its position readings",
            ));
        }
        if self.readings.iter().all(|r| r.f_nt.is_none()) {
            return Err(invalid(
                "readings",
                "no reading carries f_nT: the set needs scalar F",
            ));
        }
        Ok(())
    }

    /// Converts the checked file to the model's set, applying the mark and the pier difference.
    pub fn to_reading_set(&self) -> Result<ReadingSet, SetFileError> {
        self.check()?;
        let orientation = self.orientation()?;
        let offset = match &self.mark {
            Some(mark) => {
                let readings: Vec<(f64, f64)> = mark
                    .readings
                    .iter()
                    .map(|m| (m.phi_deg * DEG, m.beta_deg * DEG))
                    .collect();
                diflux_model::mark::circle_offset(mark.azimuth_deg * DEG, &readings)?
            }
            None => 0.0,
        };
        let mut limits = Limits::default();
        if let Some(v) = self.max_residual_nt {
            limits.max_residual_nt = v;
        }
        if let Some(v) = self.max_stop_deviation_deg {
            limits.max_stop_deviation = v * DEG;
        }
        let to_model = |r: &ReadingFile| {
            let time: jiff::Timestamp = r.time.parse().expect("checked");
            Reading {
                kind: if r.kind == "D" {
                    Kind::Declination
                } else {
                    Kind::Inclination
                },
                position: r.position.as_deref().and_then(Position::parse),
                time: unix_seconds(time),
                pose: Pose {
                    phi: wrap_tau(r.phi_deg * DEG + offset),
                    beta: r.beta_deg * DEG,
                    tilt_a: r.tilt_a_arcsec * ARCSEC,
                    tilt_b: r.tilt_b_arcsec * ARCSEC,
                },
                s_nt: r.s_nt,
                scalar_nt: r.f_nt.map(|f| f + self.delta_f_nt),
                variometer: orientation
                    .and_then(|o| r.var.as_ref().and_then(|v| v.components(o).ok())),
            }
        };
        let (scale, readings): (Vec<&ReadingFile>, Vec<&ReadingFile>) =
            self.readings.iter().partition(|r| r.scale_reading);
        Ok(ReadingSet {
            readings: readings.into_iter().map(to_model).collect(),
            scale_readings: scale.into_iter().map(to_model).collect(),
            fluxgate_scale: self.fluxgate_scale.unwrap_or(1.0),
            orientation,
            limits,
        })
    }

    /// The circle offset the mark gives (radians), if the file has a mark.
    pub fn circle_offset(&self) -> Result<Option<f64>, SetFileError> {
        match &self.mark {
            None => Ok(None),
            Some(mark) => {
                let readings: Vec<(f64, f64)> = mark
                    .readings
                    .iter()
                    .map(|m| (m.phi_deg * DEG, m.beta_deg * DEG))
                    .collect();
                Ok(Some(diflux_model::mark::circle_offset(
                    mark.azimuth_deg * DEG,
                    &readings,
                )?))
            }
        }
    }
}

impl VarValues {
    /// The three components in the orientation's order, or the field that is wrong.
    pub fn components(&self, o: Orientation) -> Result<[f64; 3], (&'static str, String)> {
        let (names, values, foreign) = match o {
            Orientation::Hez => (
                ["h", "e", "z"],
                [self.h, self.e, self.z],
                [("x", self.x), ("y", self.y)],
            ),
            Orientation::Xyz => (
                ["x", "y", "z"],
                [self.x, self.y, self.z],
                [("h", self.h), ("e", self.e)],
            ),
        };
        for (name, v) in foreign {
            if v.is_some() {
                let label = if o == Orientation::Hez { "HEZ" } else { "XYZ" };
                return Err((name, format!("not a component of an {label} variometer")));
            }
        }
        let mut out = [0.0; 3];
        for k in 0..3 {
            let v = values[k].ok_or((names[k], "missing".to_string()))?;
            if !v.is_finite() || v.abs() > 100_000.0 {
                return Err((names[k], format!("{v} is out of range [-100000, 100000]")));
            }
            out[k] = v;
        }
        Ok(out)
    }
}

/// How a model set is written out as a set file.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteOptions {
    /// Mark azimuth and the mark readings (raw circle, degrees), if the set is written with raw
    /// circle readings; `circle_offset` is then subtracted from every φ.
    pub mark: Option<MarkFile>,
    /// The mark's circle offset (true azimuth = raw circle + offset, radians), subtracted from
    /// every reading's true azimuth to write raw circle readings.
    pub circle_offset: f64,
    /// Pier difference (nT), subtracted from each reading's F at the DI pier.
    pub delta_f_nt: f64,
}

impl SetFile {
    /// Writes a model set in the file format (the inverse of [`SetFile::to_reading_set`]).
    pub fn from_reading_set(set: &ReadingSet, options: &WriteOptions) -> SetFile {
        let readings = set
            .readings
            .iter()
            .map(|r| (r, false))
            .chain(set.scale_readings.iter().map(|r| (r, true)))
            .map(|(r, scale_reading)| {
                let time = timestamp(r.time).to_string();
                let var = match (set.orientation, r.variometer) {
                    (Some(Orientation::Hez), Some(v)) => Some(VarValues {
                        h: Some(v[0]),
                        e: Some(v[1]),
                        z: Some(v[2]),
                        ..VarValues::default()
                    }),
                    (Some(Orientation::Xyz), Some(v)) => Some(VarValues {
                        x: Some(v[0]),
                        y: Some(v[1]),
                        z: Some(v[2]),
                        ..VarValues::default()
                    }),
                    _ => None,
                };
                ReadingFile {
                    kind: match r.kind {
                        Kind::Declination => "D".into(),
                        Kind::Inclination => "I".into(),
                    },
                    position: r.position.map(|p| p.to_string()),
                    time,
                    phi_deg: wrap_tau(r.pose.phi - options.circle_offset) / DEG,
                    beta_deg: r.pose.beta / DEG,
                    s_nt: r.s_nt,
                    tilt_a_arcsec: r.pose.tilt_a / ARCSEC,
                    tilt_b_arcsec: r.pose.tilt_b / ARCSEC,
                    f_nt: r.scalar_nt.map(|f| f - options.delta_f_nt),
                    var,
                    scale_reading,
                }
            })
            .collect();
        SetFile {
            method: None,
            mark: options.mark.clone(),
            delta_f_nt: options.delta_f_nt,
            variometer: set.orientation.map(|o| VariometerFile {
                orientation: match o {
                    Orientation::Hez => "HEZ".into(),
                    Orientation::Xyz => "XYZ".into(),
                },
            }),
            max_residual_nt: None,
            max_stop_deviation_deg: None,
            fluxgate_scale: (set.fluxgate_scale != 1.0).then_some(set.fluxgate_scale),
            readings,
        }
    }
}
