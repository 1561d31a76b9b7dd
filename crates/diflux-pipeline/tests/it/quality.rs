//! The quality limits of the configuration's `[quality]` are the ones the observation's sets
//! are judged by.

use crate::stored::{fresh_store, plan, store_completed};
use crate::synthetic;
use diflux_config::{Config, SIMULATED_TOML};
use diflux_model::Baseline;
use diflux_model::time::timestamp;
use diflux_pipeline as pipeline;
use diflux_pipeline::quality::EarlierSet;
use diflux_pipeline::reduce_settings;
use diflux_sequencer::Observation;

/// Flag codes of the synthetic set reduced with `config`'s settings, after `recent` nights.
fn flags(config: &Config, recent: &[EarlierSet]) -> Vec<&'static str> {
    flags_of(&synthetic::observation(config), config, recent)
}

/// Flag codes of `observation`'s set reduced with `config`'s settings, after `recent` nights.
fn flags_of(
    observation: &Observation,
    config: &Config,
    recent: &[EarlierSet],
) -> Vec<&'static str> {
    let sets = reduce(observation, config, recent);
    assert!(sets[0].exact.is_ok(), "{:?}", sets[0].exact);
    sets[0].flags.iter().map(|f| f.code).collect()
}

/// `observation` reduced with `config`'s settings, after `recent` nights.
fn reduce(
    observation: &Observation,
    config: &Config,
    recent: &[EarlierSet],
) -> Vec<pipeline::ReducedSet> {
    pipeline::reduce_observation(
        observation,
        &reduce_settings(config),
        &|t| Some(synthetic::variometer(t)),
        recent,
    )
}

/// The last three nights' sets, N0 `dn0_nt` away from the set's.
fn recent(dn0_nt: f64) -> [EarlierSet; 3] {
    let Baseline::Hez { n0, d0, z0 } = synthetic::baseline() else {
        unreachable!("the synthetic station is HEZ")
    };
    [EarlierSet {
        baseline: Baseline::Hez {
            n0: n0 + dn0_nt,
            d0,
            z0,
        },
        fluxgate_scale: None,
        observed_at: synthetic::T0 - 86_400.0,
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

#[tokio::test]
async fn a_lone_scale_reading_is_judged_by_the_scale_values_stored_before_it() {
    let config = Config::simulated();
    let observation = synthetic::observation(&config);
    let completed = pipeline::completed_observation(
        &observation,
        &reduce(&observation, &config, &[]),
        plan(),
        &reduce_settings(&config),
        timestamp(synthetic::T0 + 400.0),
        400.0,
    );
    let (dir, store) = fresh_store("quality-scale").await;
    for nights_before in [3.0, 2.0, 1.0] {
        let started = synthetic::T0 - nights_before * 86_400.0;
        store_completed(&store, &config, &completed, started).await;
    }
    let recent = pipeline::recent_sets(&store, timestamp(synthetic::T0 - 60.0))
        .await
        .unwrap();
    assert_eq!(recent.len(), 3);
    for earlier in &recent {
        let k = earlier.fluxgate_scale.expect("measured by scale readings");
        assert!((k - synthetic::FLUXGATE_SCALE).abs() < 1e-5, "{k}");
    }
    assert_eq!(flags(&config, &recent), Vec::<&str>::new());

    // The I1 scale reading lost (it left the linear range), the D1 one disturbed by 1 nT
    // (the scale value then departs by about 0.002): nothing in the set disagrees, the earlier
    // nights do.
    let mut lone = observation;
    let set = &mut lone.sets[0];
    set.readings
        .retain(|r| !(r.scale && r.position == diflux_model::Position::I1));
    let d1_scale = set.readings.iter_mut().find(|r| r.scale).unwrap();
    d1_scale.measurement.s_nt += 1.0;
    let sets = reduce(&lone, &config, &[]);
    let exact = sets[0].exact.as_ref().unwrap();
    assert_eq!(
        exact.fluxgate_scale.readings, 1,
        "{:?}",
        exact.fluxgate_scale
    );
    assert_eq!(flags_of(&lone, &config, &[]), Vec::<&str>::new());
    assert_eq!(flags_of(&lone, &config, &recent), ["scale_jump"]);
    store.close().await;
    let _ = std::fs::remove_dir_all(dir);
}
