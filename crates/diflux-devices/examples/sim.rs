//! The standalone simulator with its defaults (what `difluxd sim` runs), for trying the
//! probe from a second terminal: `cargo run -p diflux-devices --example sim`.

fn main() -> std::process::ExitCode {
    let dir = std::path::Path::new(diflux_sim::DEFAULT_DIR);
    match diflux_sim::run_standalone_blocking(None, dir) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}
