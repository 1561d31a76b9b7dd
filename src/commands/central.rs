//! `difluxd central`: the network centre's set-up of the central store: its schema, and the
//! registration of a station with a role of its own.

use anyhow::Result;
use diflux_central::{Central, read_password};
use std::path::PathBuf;

/// Arguments of `difluxd central`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The administrator's URL of the central store (`postgres://admin@host/diflux`); its
    /// password comes from PGPASSWORD or ~/.pgpass, never from the command line.
    #[arg(long)]
    pub url: String,
    #[command(subcommand)]
    pub action: Action,
}

/// What to do.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum Action {
    /// Apply the central store's migrations it lacks (creates the tables and the roles
    /// diflux_station and diflux_reader).
    Migrate,
    /// Register a station: a new login role, a member of diflux_station, that may insert
    /// and read the station's own rows only.
    AddStation {
        /// The station's IAGA code.
        #[arg(long)]
        code: String,
        /// The station's role.
        #[arg(long)]
        role: String,
        /// A file whose first line is the role's password (the station's password_file).
        #[arg(long)]
        password_file: PathBuf,
        /// The station's name.
        #[arg(long)]
        name: Option<String>,
        /// Register a station for simulations: it takes the observations of a simulated
        /// instrument's database only, and a real station's database is refused there (a
        /// station registered without it takes its instrument's observations only).
        #[arg(long)]
        simulated: bool,
    },
}

/// Carries out `args.action` on the store at `args.url`.
pub fn run(args: &Args) -> Result<()> {
    let rt = crate::runtime()?;
    rt.block_on(async move {
        let central = Central::connect_url(&args.url).await?;
        let server = central.server().to_string();
        match &args.action {
            Action::Migrate => {
                central.migrate().await?;
                println!(
                    "{server}: schema version {}",
                    central.schema_version().await?
                );
            }
            Action::AddStation {
                code,
                role,
                password_file,
                name,
                simulated,
            } => {
                let password = read_password(password_file)?;
                central
                    .create_station(code, name.as_deref(), role, &password, *simulated)
                    .await?;
                let kind = if *simulated {
                    "simulations' station"
                } else {
                    "station"
                };
                println!("{server}: {kind} {code} registered, role {role}");
            }
        }
        central.close().await;
        Ok(())
    })
}
