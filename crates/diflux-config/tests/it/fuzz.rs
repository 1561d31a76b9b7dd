//! The configuration file against mutated copies of the shipped ones (`diflux-fuzz`), read
//! as the daemon reads it: the document, then each section by its owner. No case may panic,
//! and every issue that has a place names a line of the file.
//!
//! A longer campaign: `PROPTEST_CASES=100000 cargo test --release -p diflux-config --test it fuzz`.

use diflux_config::{Config, ConfigError, Document, SIMULATED_TOML};
use diflux_fuzz::{edits, line_count, mutate};
use proptest::prelude::*;

const EXAMPLE_TOML: &str = include_str!("../../../../config/station.example.toml");

/// Every issue with a location lies within the text.
fn located_within(text: &str, error: &ConfigError) -> Result<(), TestCaseError> {
    let lines = line_count(text).max(1);
    for issue in &error.issues {
        if let Some(at) = issue.location {
            prop_assert!(
                at.line >= 1 && at.line <= lines + 1 && at.column >= 1,
                "{}: line {} column {} of {lines}: {}",
                issue.path,
                at.line,
                at.column,
                issue.reason
            );
        }
    }
    Ok(())
}

/// Reads a configuration text as the daemon does, checking where each issue points.
fn read_all(text: &str) -> Result<(), TestCaseError> {
    let document = match Document::parse(text) {
        Ok(document) => document,
        Err(e) => return located_within(text, &e),
    };
    if let Err(e) = Config::from_document(&document) {
        located_within(text, &e)?;
    }
    if let Some(devices) = document.section("devices")
        && let Err(e) = diflux_devices::DevicesConfig::from_section(&devices)
    {
        located_within(text, &e)?;
    }
    if let Some(sim) = document.section("sim")
        && let Err(e) = diflux_sim::SimConfig::from_section(&sim)
    {
        located_within(text, &e)?;
    }
    Ok(())
}

proptest! {
    #[test]
    fn fuzz_configuration_files(example in any::<bool>(), edits in edits()) {
        let seed = if example { EXAMPLE_TOML } else { SIMULATED_TOML };
        read_all(&mutate(seed, &edits))?;
    }
}
