//! difluxd: station daemon for the automatic fluxgate theodolite.

fn main() {
    println!("difluxd");
}
