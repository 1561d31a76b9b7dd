//! `difluxd network status`: the network's view from the central store; and the choice,
//! shared by `export`, `plot` and `report`, between a station's database and the central
//! store as the source of a station's observations.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Result, bail};
use diflux_central::{
    Central, CentralStation, DEFAULT_FLAG_WINDOW, DEFAULT_SILENT_AFTER, StationStatus,
    StatusOptions,
};
use diflux_model::angles::ARCMIN;
use diflux_reports::{LoadedObservation, ObservationSource, ReportError};
use diflux_store::{Baselines, Severity, Store};
use jiff::{SignedDuration, Timestamp};

use super::export;

/// Arguments of `difluxd network`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub action: Action,
}

/// What to show.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum Action {
    /// Every station with its last observation, its age, its latest baselines, the quality
    /// flags of its recent sets, and the stations gone silent.
    Status {
        /// The central store's URL (a reader's role, e.g. `postgres://reader@host/diflux`);
        /// its password comes from PGPASSWORD or ~/.pgpass.
        #[arg(long)]
        central: String,
        /// A station is silent when its last observation started more than this many hours
        /// ago (or it has none).
        #[arg(long, default_value_t = DEFAULT_SILENT_AFTER.as_hours())]
        silent_after_hours: i64,
        /// The days before now whose flagged sets are counted.
        #[arg(long, default_value_t = DEFAULT_FLAG_WINDOW.as_hours() / 24)]
        flag_days: i64,
        /// The moment to measure ages from (RFC 3339, e.g. 2026-03-01T12:00:00Z); default now.
        #[arg(long)]
        at: Option<Timestamp>,
    },
}

/// Carries out `args.action`.
pub fn run(args: &Args) -> Result<()> {
    match &args.action {
        Action::Status {
            central,
            silent_after_hours,
            flag_days,
            at,
        } => {
            if *silent_after_hours <= 0 || *flag_days <= 0 {
                bail!("--silent-after-hours and --flag-days must be more than 0");
            }
            let options = StatusOptions {
                now: at.unwrap_or_else(Timestamp::now),
                silent_after: SignedDuration::from_hours(*silent_after_hours),
                flag_window: SignedDuration::from_hours(flag_days * 24),
            };
            let rt = crate::runtime()?;
            let stations = rt.block_on(async {
                let central = Central::connect_url(central).await?;
                central.check_schema().await?;
                let stations = central.network_status(&options).await;
                central.close().await;
                stations
            })?;
            print!("{}", render_status(&stations, &options));
            Ok(())
        }
    }
}

fn age_text(age: SignedDuration) -> String {
    let hours = age.as_secs_f64() / 3600.0;
    if hours < 48.0 {
        format!("{hours:.1} h")
    } else {
        format!("{:.1} d", hours / 24.0)
    }
}

fn baselines_text(b: &Baselines) -> String {
    match *b {
        Baselines::Hez { h_nt, d_rad, z_nt } => {
            format!("H {h_nt:.2} nT  D {:.3}'  Z {z_nt:.2} nT", d_rad / ARCMIN)
        }
        Baselines::Xyz { x_nt, y_nt, z_nt } => {
            format!("X {x_nt:.2} nT  Y {y_nt:.2} nT  Z {z_nt:.2} nT")
        }
    }
}

/// Returns the status table: one block per station, then the silent stations.
pub fn render_status(stations: &[StationStatus], options: &StatusOptions) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "network status at {} ({} stations; silent: no observation for more than {} h; \
         flags of the last {} days)",
        options.now.strftime("%Y-%m-%d %H:%M:%S UTC"),
        stations.len(),
        options.silent_after.as_hours(),
        options.flag_window.as_hours() / 24,
    );
    for s in stations {
        let name = s
            .name
            .as_deref()
            .map(|n| format!(" {n}"))
            .unwrap_or_default();
        let state = if s.silent { "SILENT" } else { "ok" };
        let simulated = if s.simulated { " (simulations)" } else { "" };
        let _ = writeln!(out, "{}{name}{simulated}: {state}", s.code);
        match (&s.last_observation, s.age) {
            (Some(o), Some(age)) => {
                let reason = o
                    .reason
                    .as_deref()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default();
                let _ = writeln!(
                    out,
                    "  last observation  {} ({} ago), {}{reason}",
                    o.started_at.strftime("%Y-%m-%d %H:%M UTC"),
                    age_text(age),
                    o.status.as_str(),
                );
            }
            _ => {
                let _ = writeln!(out, "  last observation  none");
            }
        }
        match &s.last_baselines {
            Some(b) => {
                let f = b
                    .baseline_f_nt
                    .map(|f| format!("  F {f:.2} nT"))
                    .unwrap_or_default();
                let _ = writeln!(
                    out,
                    "  last baselines    {}{f} (at {})",
                    baselines_text(&b.baselines),
                    b.reference_time.strftime("%Y-%m-%d %H:%M UTC"),
                );
            }
            None => {
                let _ = writeln!(out, "  last baselines    none");
            }
        }
        let flags = if s.flags.is_empty() {
            "none".to_string()
        } else {
            s.flags
                .iter()
                .map(|f| {
                    let severity = match f.severity {
                        Severity::Bad => "bad",
                        Severity::Warning => "warning",
                    };
                    format!("{} ({severity}) {} sets", f.code, f.sets)
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(out, "  flags             {flags}");
    }
    let silent: Vec<&str> = stations
        .iter()
        .filter(|s| s.silent)
        .map(|s| s.code.as_str())
        .collect();
    let _ = writeln!(
        out,
        "silent: {}",
        if silent.is_empty() {
            "none".to_string()
        } else {
            silent.join(", ")
        }
    );
    out
}

/// Where `export`, `plot` and `report` read a station's observations: its database, or the
/// central store and the station's code.
#[derive(Debug, Clone, clap::Args)]
pub struct SourceArgs {
    /// The station database.
    #[arg(long, required_unless_present = "central", conflicts_with = "central")]
    pub db: Option<PathBuf>,
    /// The central store's URL (a reader's role), in place of a station database; with
    /// --station.
    #[arg(long, requires = "station")]
    pub central: Option<String>,
    /// The station's IAGA code in the central store.
    #[arg(long, requires = "central")]
    pub station: Option<String>,
}

/// The source that [`SourceArgs`] names, opened.
pub enum Source {
    /// A station's own database, read-only.
    Database(Store),
    /// One station of the central store.
    Central(CentralStation),
}

impl SourceArgs {
    /// Opens the source on `rt`: the database read-only (it must exist), or the central
    /// store, checking that it knows the station.
    pub fn open(&self) -> Result<(tokio::runtime::Runtime, Source)> {
        match (&self.db, &self.central, &self.station) {
            (Some(db), _, _) => {
                let (rt, store) = export::open(db)?;
                Ok((rt, Source::Database(store)))
            }
            (None, Some(url), Some(station)) => {
                let rt = crate::runtime()?;
                let source = rt.block_on(async {
                    let central = Central::connect_url(url).await?;
                    central.check_readable(station).await?;
                    anyhow::Ok(Source::Central(CentralStation::new(central, station)))
                })?;
                Ok((rt, source))
            }
            _ => bail!(
                "name a station database (--db) or the central store and a station \
                        (--central URL --station CODE)"
            ),
        }
    }
}

impl ObservationSource for Source {
    fn describe(&self) -> String {
        match self {
            Source::Database(store) => store.describe(),
            Source::Central(station) => station.describe(),
        }
    }

    async fn observations_between(
        &self,
        from: Timestamp,
        to: Timestamp,
    ) -> Result<Vec<LoadedObservation>, ReportError> {
        match self {
            Source::Database(store) => {
                ObservationSource::observations_between(store, from, to).await
            }
            Source::Central(station) => station.observations_between(from, to).await,
        }
    }
}
