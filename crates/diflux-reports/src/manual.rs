//! Manual DI measurements in MagPy's DI text format, imported as observations of a second
//! instrument: parsed, reduced with the same engine as the automatic sets (exact and
//! first-order), judged by the same quality checks (against the station's recent sets,
//! when stored), and stored with their raw readings.

use std::path::Path;

use diflux_formats::magpy::{self, ImportOptions, ImportReport, MagpyDi};
use diflux_formats::setfile::{ReadingFile, SetFile};
use diflux_formats::variometer::VariometerSource;
use diflux_model::angles::{ARCSEC, DEG};
use diflux_model::time::unix_seconds;
use diflux_model::{Method, Orientation, Reduction, reduce};
use diflux_pipeline::quality::{self, QualityLimits};
use diflux_pipeline::{recent_sets, result_row};
use diflux_store as store;
use jiff::Timestamp;

use crate::ReportError;

/// Instrument name of imported manual DI measurements.
pub const MANUAL: &str = "manual";

/// A manual measurement ready to store, with what the import decided.
#[derive(Debug, Clone)]
pub struct ManualSet {
    /// The DI file.
    pub file: std::path::PathBuf,
    /// IAGA code the observation is stored under.
    pub station: String,
    /// The set it became (reduce format v1).
    pub set: SetFile,
    /// What the conversion decided (mark face, meridian, F source, ...).
    pub report: ImportReport,
    /// The circle offset the mark gives (radians).
    pub circle_offset: Option<f64>,
    /// The exact reduction.
    pub exact: Reduction,
    /// The first-order reduction, when it succeeds.
    pub first_order: Option<Reduction>,
    /// The observation row to begin.
    pub observation: store::NewObservation,
    /// Its readings and results.
    pub completed: store::CompletedObservation,
}

fn err(file: &Path, reason: impl std::fmt::Display) -> ReportError {
    ReportError::Import {
        file: file.to_path_buf(),
        reason: reason.to_string(),
    }
}

fn parse_time(file: &Path, text: &str) -> Result<Timestamp, ReportError> {
    text.parse::<Timestamp>()
        .map_err(|e| err(file, format!("reading time {text:?}: {e}")))
}

fn store_reading(
    file: &Path,
    r: &ReadingFile,
    orientation: Orientation,
) -> Result<store::Reading, ReportError> {
    let t = parse_time(file, &r.time)?;
    let variometer = match &r.var {
        Some(v) => Some(store::VariometerSample {
            orientation: match orientation {
                Orientation::Hez => store::VarOrientation::Hez,
                Orientation::Xyz => store::VarOrientation::Xyz,
            },
            h_x_nt: v
                .h
                .or(v.x)
                .ok_or_else(|| err(file, "reading without H/X"))?,
            e_y_nt: v
                .e
                .or(v.y)
                .ok_or_else(|| err(file, "reading without E/Y"))?,
            z_nt: v.z.ok_or_else(|| err(file, "reading without Z"))?,
        }),
        None => None,
    };
    Ok(store::Reading {
        position: r.position.clone().unwrap_or_else(|| r.kind.clone()),
        kind: if r.kind == "D" {
            store::ReadingKind::Declination
        } else {
            store::ReadingKind::Inclination
        },
        started_at: t,
        ended_at: t,
        phi_rad: r.phi_deg * DEG,
        beta_rad: r.beta_deg * DEG,
        // An observer reads one residual: one sample, no spread.
        fluxgate: Some(store::FluxgateStats {
            mean_nt: r.s_nt,
            std_nt: 0.0,
            n: 1,
        }),
        dip_along_rad: None,
        dip_across_rad: None,
        inclinometer_reads: None,
        tilt_rad: Some((r.tilt_a_arcsec * ARCSEC, r.tilt_b_arcsec * ARCSEC)),
        variometer,
        scalar_f_nt: r.f_nt,
        repointed: false,
        detail: None,
    })
}

/// Converts and reduces a parsed DI file; nothing is stored. `text` is the file's text,
/// kept with the observation as its provenance.
pub fn prepare(
    path: &Path,
    text: &str,
    di: &MagpyDi,
    vario: &mut dyn VariometerSource,
    options: &ImportOptions,
    station: &str,
    now: Timestamp,
) -> Result<ManualSet, ReportError> {
    let (set, report) = magpy::to_set_file(di, vario, options).map_err(|e| err(path, e))?;
    let readings = set.to_reading_set().map_err(|e| err(path, e))?;
    let circle_offset = set.circle_offset().map_err(|e| err(path, e))?;
    let exact = reduce(&readings, Method::Exact)
        .map_err(|e| err(path, format!("the set does not reduce: {e}")))?;
    let first_order = reduce(&readings, Method::FirstOrder).ok();
    let tilt = readings
        .readings
        .first()
        .map(|r| (r.pose.tilt_a, r.pose.tilt_b));
    // Judged when stored ([`store`]), where the recent sets are known.
    let mut results = vec![result_row(&exact, &[], tilt, now)];
    if let Some(fo) = &first_order {
        results.push(result_row(fo, &[], tilt, now));
    }
    let orientation = report.orientation;
    let mut stored = Vec::new();
    let first_time = set
        .readings
        .first()
        .map(|r| parse_time(path, &r.time))
        .transpose()?
        .unwrap_or(now);
    if let Some(mark) = &set.mark {
        for (k, m) in mark.readings.iter().enumerate() {
            let upright =
                m.beta_deg.rem_euclid(360.0) < 90.0 || m.beta_deg.rem_euclid(360.0) > 270.0;
            stored.push(store::Reading {
                position: format!("{}{}", if upright { "MarkUp" } else { "MarkDown" }, k + 1),
                kind: store::ReadingKind::Mark,
                started_at: first_time,
                ended_at: first_time,
                phi_rad: m.phi_deg * DEG,
                beta_rad: m.beta_deg * DEG,
                fluxgate: None,
                dip_along_rad: None,
                dip_across_rad: None,
                inclinometer_reads: None,
                tilt_rad: None,
                variometer: None,
                scalar_f_nt: None,
                repointed: false,
                detail: Some(
                    serde_json::json!({ "mark_azimuth_deg": mark.azimuth_deg }).to_string(),
                ),
            });
        }
    }
    for r in &set.readings {
        stored.push(store_reading(path, r, orientation)?);
    }
    let times: Vec<Timestamp> = set
        .readings
        .iter()
        .map(|r| parse_time(path, &r.time))
        .collect::<Result<_, _>>()?;
    let started = times.iter().min().copied().unwrap_or(now);
    let ended = times.iter().max().copied().unwrap_or(now);
    let positions = set
        .readings
        .iter()
        .map(|r| store::PlannedPosition {
            set_index: 0,
            position: r.position.clone().unwrap_or_else(|| r.kind.clone()),
            phi_rad: r.phi_deg * DEG,
            beta_rad: r.beta_deg * DEG,
        })
        .collect();
    let config_text = format!(
        "# manual DI measurement imported from {} by difluxd {}\n\
         # residual sign {}, mark face {:?}, F from {:?}, variometer {:?}, pier difference {}\n{}",
        path.display(),
        env!("CARGO_PKG_VERSION"),
        options.residual_sign,
        report.mark_face,
        report.scalar,
        report.orientation,
        set.delta_f_nt,
        text
    );
    let observation = store::NewObservation {
        scheduled_at: None,
        trigger: store::Trigger::Manual,
        attempt: 1,
        started_at: started,
        station: station.to_string(),
        config_text,
        software_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    let completed = store::CompletedObservation {
        ended_at: ended,
        instrument_time_s: unix_diff(started, ended),
        moves: 0,
        plan: store::Plan {
            basis: store::PlanBasis::Configured,
            predicted_d_rad: exact.field.declination,
            predicted_i_rad: exact.field.inclination,
            sets: 1,
            readings_per_position: 1,
            positions,
        },
        sets: vec![store::SetRecord {
            set_index: 0,
            started_at: started,
            ended_at: ended,
            readings: stored,
            results,
        }],
    };
    Ok(ManualSet {
        file: path.to_path_buf(),
        station: station.to_string(),
        set,
        report,
        circle_offset,
        exact,
        first_order,
        observation,
        completed,
    })
}

fn unix_diff(a: Timestamp, b: Timestamp) -> f64 {
    unix_seconds(b) - unix_seconds(a)
}

/// Reads and prepares a DI file (see [`prepare`]).
pub fn read(
    path: &Path,
    vario: &mut dyn VariometerSource,
    options: &ImportOptions,
    station: &str,
    now: Timestamp,
) -> Result<ManualSet, ReportError> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, e))?;
    let di = magpy::parse(&text, &path.display().to_string()).map_err(|e| ReportError::Import {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    prepare(path, &text, &di, vario, options, station, now)
}

/// Stores a prepared manual set as a complete observation of instrument [`MANUAL`], its
/// exact result judged with `limits` against the station's baselines of the
/// [`RECENT_DAYS`](diflux_pipeline::RECENT_DAYS) before it (automatic and manual);
/// returns its id and the quality flags. Fails (storing nothing) while another observation
/// is running.
pub async fn store(
    db: &store::Store,
    m: &ManualSet,
    limits: &QualityLimits,
) -> Result<(store::ObservationId, Vec<quality::Flag>), ReportError> {
    let mut recent = recent_sets(db, m.observation.started_at).await?;
    // The manual theodolite's fluxgate is another probe than the automatic instrument's: its
    // scale value is not judged by theirs.
    for set in &mut recent {
        set.fluxgate_scale = None;
    }
    let flags = quality::check(&m.exact, &recent, limits);
    let mut completed = m.completed.clone();
    let exact_row = &mut completed.sets[0].results[0];
    *exact_row = result_row(&m.exact, &flags, exact_row.tilt_rad, exact_row.computed_at);
    let id = db.begin_observation(&m.observation).await?;
    // Named before its readings are written: if that fails, the aborted record says manual.
    db.set_instrument(id, MANUAL).await?;
    if let Err(e) = db.finish_observation(id, &completed).await {
        let _ = db
            .abort_observation(id, Timestamp::now(), "import", &e.to_string())
            .await;
        return Err(e.into());
    }
    Ok((id, flags))
}
