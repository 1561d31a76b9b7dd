//! One observation on the simulated instrument over the real protocol links.

use diflux_devices::config::{Endpoints, ModbusVia};
use diflux_devices::{DevicesConfig, connect};
use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi};
use diflux_model::{Limits, Method, reduce};
use diflux_sequencer::{InputOptions, MarkPlan, Plan, Prediction, Sequencer, reading_set};
use diflux_sim::{SimConfig, Simulator};
use diflux_station::{Clock, Progress, RunSettings, run_sequence};
use std::future::Future;
use std::pin::Pin;

struct Sim(diflux_sim::SimClock);

impl Clock for Sim {
    fn now(&self) -> f64 {
        self.0.now_s()
    }
    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        let d = self.0.real(seconds);
        Box::pin(tokio::time::sleep(d))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_observation_on_the_simulator() {
    let dir = std::env::temp_dir().join(format!("diflux-station-sim-{}", std::process::id()));
    let mut cfg = SimConfig::default();
    cfg.clock.speed = 20.0;
    let sim = Simulator::start(cfg.clone(), &dir).await.unwrap();
    let t = sim.devices();
    let endpoints = Endpoints {
        rs485: t.rs485.clone(),
        tcp: t.tcp,
        inclinometer: t.inclinometer.clone(),
        fluxgate: t.fluxgate.clone(),
        mark: t.mark.clone(),
        scalar: t.scalar.clone(),
        units: t.units,
    };
    let dc =
        DevicesConfig::for_endpoints(&endpoints, &cfg.profiles, cfg.clock.speed, ModbusVia::Rtu);
    let devices = connect(&dc).unwrap();
    let truth = sim.truth();
    let clock = Sim(sim.clock());
    let mark = MarkPlan {
        azimuth: truth.mark_azimuth(),
        expected_circle: truth.mark_azimuth() - truth.azimuth_zero(),
        half_width: 40.0 * ARCMIN,
        steps: 33,
        min_signal: 0.05,
    };
    let plan = Plan::with_mark(mark);
    let now = clock.now();
    let field = truth.field_at(now);
    let prediction = Prediction {
        declination: field.declination + 3.0 * ARCMIN,
        inclination: field.inclination - 2.0 * ARCMIN,
        intensity: field.intensity,
    };
    let (_tx, rx) = tokio::sync::watch::channel(false);
    let settings = RunSettings {
        settle_s: 1.0,
        fluxgate_samples: 10,
    };
    let outcome = run_sequence(
        Sequencer::new(plan, prediction),
        &devices,
        &clock,
        settings,
        rx,
        |p| {
            if let Progress::Sequence(n) = p {
                eprintln!("{n:?}");
            }
        },
    )
    .await;
    assert!(outcome.error.is_none(), "{:?}", outcome.error);
    let obs = outcome.observation;
    assert!(
        (wrap_pi(obs.circle_offset - truth.azimuth_zero()) / ARCSEC).abs() < 30.0,
        "circle offset {}",
        obs.circle_offset / DEG
    );
    let options = InputOptions {
        circle_offset: obs.circle_offset,
        orientation: None,
        delta_f_nt: truth.pier_difference_nt(),
        limits: Limits::default(),
    };
    let set = reading_set(&obs.sets[0], &options, |_| None).unwrap();
    let r = reduce(&set, Method::Exact).unwrap();
    let f = truth.field_at(r.reference_time);
    eprintln!(
        "D error {:.2}″, I error {:.2}″, instrument time {:.0} s",
        wrap_pi(r.field.declination - f.declination) / ARCSEC,
        (r.field.inclination - f.inclination) / ARCSEC,
        outcome.instrument_time_s
    );
    sim.shutdown();
}
