//! The quality limits of the configuration's `[quality]` are the ones the observation's sets
//! are judged by.

mod common;

use common::synthetic;
use diflux_config::{Config, SIMULATED_TOML};
use diflux_model::Baseline;
use diflux_station::observation::reduce_settings;
use diflux_station::pipeline;

/// Flag codes of the synthetic set reduced with `config`'s settings, after `recent` nights.
fn flags(config: &Config, recent: &[Baseline]) -> Vec<&'static str> {
    let observation = synthetic::observation(config);
    let sets = pipeline::reduce_observation(
        &observation,
        &reduce_settings(config),
        &|t| Some(synthetic::variometer(t)),
        recent,
    );
    assert!(sets[0].exact.is_ok(), "{:?}", sets[0].exact);
    sets[0].flags.iter().map(|f| f.code).collect()
}

/// The last three nights' baselines, N0 `dn0_nt` away from the set's.
fn recent(dn0_nt: f64) -> [Baseline; 3] {
    let Baseline::Hez { n0, d0, z0 } = synthetic::baseline() else {
        unreachable!("the synthetic station is HEZ")
    };
    [Baseline::Hez {
        n0: n0 + dn0_nt,
        d0,
        z0,
    }; 3]
}

fn with_jump_limit(nt: &str) -> Config {
    let key = "max_baseline_jump_nt = 5.0";
    assert!(SIMULATED_TOML.contains(key));
    Config::from_toml(&SIMULATED_TOML.replace(key, &format!("max_baseline_jump_nt = {nt}")))
        .unwrap()
}

#[test]
fn a_changed_limit_changes_the_flags() {
    let default = Config::simulated();
    // A 3 nT jump passes the default 5 nT, and is flagged with a 2 nT limit.
    assert_eq!(flags(&default, &recent(3.0)), Vec::<&str>::new());
    assert_eq!(
        flags(&with_jump_limit("2.0"), &recent(3.0)),
        ["baseline_jump"]
    );
    // An 8 nT jump is flagged by default, and passes a 10 nT limit.
    assert_eq!(flags(&default, &recent(8.0)), ["baseline_jump"]);
    assert_eq!(
        flags(&with_jump_limit("10.0"), &recent(8.0)),
        Vec::<&str>::new()
    );
}
