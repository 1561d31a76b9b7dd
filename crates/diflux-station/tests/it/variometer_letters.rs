//! The station reads its variometer files by their column letters: MagPy's `example5.sec`
//! (`E H Z F`) gives h from the H column and e from the E column, and a configured
//! orientation that contradicts the letters is refused naming both.

use diflux_station::observation::variometer_source;
use std::path::{Path, PathBuf};

/// The simulated station's configuration with its variometer at the WIC test file.
fn config(orientation: &str) -> diflux_config::Config {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("config/simulated.toml")).unwrap();
    let dir = root.join("tests/data/magpy/variometer");
    let text = text
        .replace(
            "directory = \"difluxd-sim/variometer\"",
            &format!("directory = \"{}\"", dir.display()),
        )
        .replace("iaga_code = \"SIM\"", "iaga_code = \"WIC\"")
        .replace(
            "orientation = \"HEZ\"",
            &format!("orientation = \"{orientation}\""),
        );
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("wic-{orientation}.toml"));
    std::fs::write(&out, text).unwrap();
    diflux_config::Config::load(&out).unwrap()
}

#[test]
fn the_daemon_reads_e_h_z_f_by_the_letters() {
    let mut v = variometer_source(&config("HEZ")).unwrap();
    // 2018-08-29 07:00:00.000 241 36.06 21011.99 43859.46 48626.39 (E H Z F).
    let t: jiff::Timestamp = "2018-08-29T07:00:00Z".parse().unwrap();
    let x = v.vector_at(t).unwrap();
    assert_eq!(x.vector, [21011.99, 36.06, 43859.46]);
    let e = variometer_source(&config("XYZ"))
        .unwrap()
        .vector_at(t)
        .unwrap_err()
        .to_string();
    assert!(e.contains("wic20180829vsec.sec"), "{e}");
    assert!(
        e.contains("columns E H Z F name an HEZ variometer, but the orientation given is XYZ"),
        "{e}"
    );
}
