//! Runs the simulator standalone, as `difluxd sim` does: `cargo run -p diflux-sim --example
//! standalone -- [CONFIG.toml] [DIR]`.

fn main() {
    // The simulator logs a device that fails while serving; show it on standard error.
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .init();
    let mut args = std::env::args().skip(1);
    let config = args.next().map(std::path::PathBuf::from);
    let dir = args
        .next()
        .unwrap_or_else(|| diflux_sim::DEFAULT_DIR.to_string());
    if let Err(e) =
        diflux_sim::run_standalone_blocking(config.as_deref(), std::path::Path::new(&dir))
    {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
