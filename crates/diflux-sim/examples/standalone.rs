//! Runs the simulator standalone, as `difluxd sim` does: `cargo run -p diflux-sim --example
//! standalone -- [CONFIG.toml] [DIR]` (without DIR, in a new
//! private directory under the system's temporary directory).

fn main() {
    // The simulator logs a device that fails while serving; show it on standard error.
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .init();
    let mut args = std::env::args().skip(1);
    let config = args.next().map(std::path::PathBuf::from);
    let dir = args.next().map(std::path::PathBuf::from);
    if let Err(e) = diflux_sim::run_standalone_blocking(config.as_deref(), dir.as_deref()) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
