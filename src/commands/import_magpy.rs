//! `difluxd import-magpy`: manual DI measurements (MagPy's DI text) reduced and stored as the
//! `manual` instrument, beside the automatic one.

use anyhow::{Context, Result, bail};
use diflux_formats::file_pattern::FilePattern;
use diflux_formats::magpy::{IPositions, ImportOptions, MarkFace, ScalarSource, VarioOrientation};
use diflux_formats::variometer::{GapLimits, Variometer, VariometerConfig};
use diflux_pipeline::quality::QualityLimits;
use diflux_reports::manual;
use diflux_store::Store;
use std::path::PathBuf;

/// Which `Miren:` readings are in the D readings' upright face.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MarkFaceArg {
    /// Readings 1, 2, 5, 6.
    FirstPair,
    /// Readings 3, 4, 7, 8.
    SecondPair,
    /// The face that puts D within ±90° of north (MagPy's rule).
    Auto,
}

/// Where F comes from.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ScalarArg {
    /// The file's PPM: readings if any, else the variometer's F column.
    Auto,
    /// The file's PPM: readings.
    DiFile,
    /// The variometer's F column.
    Variometer,
}

/// How the variometer's vector columns are taken.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum OrientationArg {
    /// By the column letters in any order (H E Z, H D Z, X Y Z).
    AsNamed,
    /// HEZ: must agree with the letters; reads letters that name no orientation as h, e, z.
    Hez,
    /// XYZ: must agree with the letters; reads letters that name no orientation as x, y, z.
    Xyz,
}

/// How the I readings get their positions.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum IPositionsArg {
    /// From their horizontal and vertical angles.
    ByAngles,
    /// By their order in the file, as MagPy takes them (horizontal angles ignored).
    ByOrder,
}

/// Arguments of `difluxd import-magpy`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// MagPy DI files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// The station database (created if missing).
    #[arg(long)]
    pub db: PathBuf,
    /// Directory of the daily IAGA-2002 variometer files.
    #[arg(long)]
    pub variometer_dir: PathBuf,
    /// IAGA code of the variometer files (and of the stored observations).
    #[arg(long)]
    pub iaga: String,
    /// File name pattern of the variometer files, as `variometer.file_pattern` of the
    /// configuration ({iaga}, {IAGA}, %Y, %y, %m, %d, %j, %%).
    #[arg(long, default_value = "{iaga}%Y%m%dvsec.sec")]
    pub pattern: String,
    /// S = sign × residual (+1: a positive residual is a positive field along the sight line).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub residual_sign: f64,
    /// Mark face of the D readings.
    #[arg(long, value_enum, default_value_t = MarkFaceArg::Auto)]
    pub mark_face: MarkFaceArg,
    /// Source of F.
    #[arg(long, value_enum, default_value_t = ScalarArg::Auto)]
    pub scalar: ScalarArg,
    /// Variometer orientation: the files' column letters decide; an orientation given here
    /// must agree with them.
    #[arg(long, value_enum, default_value_t = OrientationArg::AsNamed)]
    pub orientation: OrientationArg,
    /// How the I readings get their positions.
    #[arg(long, value_enum, default_value_t = IPositionsArg::ByAngles)]
    pub i_positions: IPositionsArg,
    /// Pier difference F(DI) − F(scalar) in nT; default the file's Abs-DeltaF.
    #[arg(long, allow_hyphen_values = true)]
    pub delta_f: Option<f64>,
    /// Leave the scale-value reading out (the fluxgate scale value is then taken as 1).
    #[arg(long)]
    pub ignore_scale_reading: bool,
    /// Largest accepted residual of the exact fit (nT).
    #[arg(long)]
    pub max_residual: Option<f64>,
    /// Largest gap the vector variometer values are interpolated across (s).
    #[arg(long, default_value_t = 5.0)]
    pub max_gap: f64,
    /// Largest gap the scalar values are interpolated across (s).
    #[arg(long, default_value_t = 30.0)]
    pub max_scalar_gap: f64,
    /// The station's configuration, for its `[quality]` limits (default: the built-in ones).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

impl Args {
    fn options(&self) -> ImportOptions {
        ImportOptions {
            residual_sign: self.residual_sign,
            mark_face: match self.mark_face {
                MarkFaceArg::FirstPair => MarkFace::FirstPair,
                MarkFaceArg::SecondPair => MarkFace::SecondPair,
                MarkFaceArg::Auto => MarkFace::DeclinationWithin90,
            },
            scalar: match self.scalar {
                ScalarArg::Auto => ScalarSource::Auto,
                ScalarArg::DiFile => ScalarSource::DiFile,
                ScalarArg::Variometer => ScalarSource::Variometer,
            },
            orientation: match self.orientation {
                OrientationArg::AsNamed => VarioOrientation::AsNamed,
                OrientationArg::Hez => VarioOrientation::Hez,
                OrientationArg::Xyz => VarioOrientation::Xyz,
            },
            delta_f_nt: self.delta_f,
            scale_reading: !self.ignore_scale_reading,
            i_positions: match self.i_positions {
                IPositionsArg::ByAngles => IPositions::ByAngles,
                IPositionsArg::ByOrder => IPositions::ByOrder,
            },
            max_residual_nt: self.max_residual,
        }
    }
}

/// Imports every file (all are reduced before any is stored) and prints their results.
pub fn run(args: &Args) -> Result<()> {
    if args.residual_sign.abs() != 1.0 {
        bail!(
            "--residual-sign must be 1 or -1, not {}",
            args.residual_sign
        );
    }
    if !args.variometer_dir.is_dir() {
        bail!(
            "variometer directory {} does not exist",
            args.variometer_dir.display()
        );
    }
    let pattern = FilePattern::parse(&args.pattern).context("--pattern")?;
    let options = args.options();
    let vario = Variometer::new(VariometerConfig {
        dir: args.variometer_dir.clone(),
        pattern,
        iaga: args.iaga.clone(),
        gaps: GapLimits {
            vector_s: args.max_gap,
            scalar_s: args.max_scalar_gap,
        },
    });
    let mut vario = match options.orientation.given() {
        Some(o) => vario.with_orientation(o),
        None => vario,
    };
    let limits = match &args.config {
        Some(path) => QualityLimits::from(&crate::settings::load_or_fail(path)?.config.quality),
        None => QualityLimits::default(),
    };
    let now = jiff::Timestamp::now();
    let sets = args
        .files
        .iter()
        .map(|f| manual::read(f, &mut vario, &options, &args.iaga.to_uppercase(), now))
        .collect::<Result<Vec<_>, _>>()?;
    let rt = crate::runtime()?;
    let store = rt.block_on(Store::open(&args.db))?;
    let mut imported = Vec::new();
    for set in &sets {
        let (id, flags) = rt.block_on(manual::store(&store, set, &limits))?;
        let mut doc = diflux_formats::setfile::result_json(&set.exact, set.circle_offset);
        doc["file"] = set.file.display().to_string().into();
        doc["observation_id"] = id.into();
        doc["instrument"] = manual::MANUAL.into();
        if let Some(note) = &set.report.scale_note {
            doc["fluxgate_scale"]["note"] = note.clone().into();
        }
        doc["station"] = set.station.clone().into();
        doc["quality_flags"] = flags
            .iter()
            .map(|f| serde_json::json!({ "code": f.code, "message": f.message }))
            .collect::<Vec<_>>()
            .into();
        imported.push(doc);
    }
    rt.block_on(store.close());
    let text = serde_json::to_string_pretty(&serde_json::json!({ "imported": imported }))?;
    println!("{text}");
    Ok(())
}
