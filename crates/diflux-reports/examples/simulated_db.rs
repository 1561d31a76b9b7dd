//! Writes a simulated year of nightly results (2026, station TST, HEZ, two sets a night, a few
//! flagged) into a new database, to try `difluxd export`, `plot` and `report` on:
//!
//! ```text
//! cargo run -p diflux-reports --example simulated_db -- /tmp/year.sqlite
//! difluxd plot --db /tmp/year.sqlite --out /tmp/year.svg
//! ```

use diflux_reports::synthetic::{YearSpec, write_year};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: simulated_db DATABASE (a file that does not exist yet)")?;
    let path = std::path::PathBuf::from(path);
    if path.exists() {
        return Err(format!("{} exists: give a new file", path.display()).into());
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let sets = rt.block_on(async {
        let store = diflux_store::Store::open(&path).await?;
        let n = write_year(&store, &YearSpec::default(), 0..365).await?;
        store.close().await;
        Ok::<_, Box<dyn std::error::Error>>(n)
    })?;
    println!("{}: 365 observations, {sets} sets", path.display());
    Ok(())
}
