//! Shared test helpers: the MagPy test data, unzipped once per test binary.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The repository's copy of the MagPy test data (`tests/data/magpy`, sources in its
/// `SOURCE.md`).
pub fn magpy_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/magpy");
    assert!(
        dir.join("SOURCE.md").exists(),
        "MagPy test data not found at {}",
        dir.display()
    );
    dir
}

/// A directory holding the unzipped one-second variometer files (needs Debian's `unzip`).
pub fn variometer_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("magpy-variometer");
        std::fs::create_dir_all(&out).expect("temp dir");
        for zip in ["NXY20150204vsec.zip", "SXY20200303vsec.zip"] {
            let sec = out.join(zip.replace(".zip", ".sec"));
            if sec.exists() {
                continue;
            }
            // Unzip beside and rename, so that an interrupted run never leaves half a file.
            let tmp = out.join(format!("tmp-{}", std::process::id()));
            std::fs::create_dir_all(&tmp).expect("temp dir");
            let status = Command::new("unzip")
                .arg("-o")
                .arg("-q")
                .arg(magpy_dir().join("variometer").join(zip))
                .arg("-d")
                .arg(&tmp)
                .status()
                .expect("the tests need Debian's unzip");
            assert!(status.success(), "unzip {zip} failed");
            std::fs::rename(tmp.join(sec.file_name().unwrap()), &sec).expect("unzipped file");
            let _ = std::fs::remove_dir_all(&tmp);
        }
        out
    })
}

/// The twelve mandatory header lines of a one-second variation file of TST reporting
/// `reported` (e.g. `HEZF`).
pub fn iaga_header(reported: &str) -> diflux_formats::iaga2002::Header {
    let mut h = diflux_formats::iaga2002::Header::default();
    let values = [
        "IAGA-2002",
        "Test",
        "Testing",
        "TST",
        "48.200",
        "16.300",
        "200",
        reported,
        "HEZ",
        "1-second",
        "1-second (instantaneous)",
        "variation",
    ];
    for (k, v) in values.iter().enumerate() {
        h.mandatory[k] = v.to_string();
    }
    h
}
