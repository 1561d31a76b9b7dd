//! The station on the built-in simulator: its clock as the station's clock, and the drivers'
//! configuration for wherever a running simulator serves its devices.

use crate::clock::Clock;
use diflux_devices::DevicesConfig;
use diflux_devices::config::ModbusVia;
use diflux_sim::{SimClock, SimConfig, SimHandle};
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

/// Instrument time of a running simulator (possibly faster than real time).
pub struct SimulatedClock(pub SimClock);

impl Clock for SimulatedClock {
    fn now(&self) -> f64 {
        self.0.now_s()
    }

    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        Box::pin(tokio::time::sleep(self.real_duration(seconds)))
    }

    fn real_duration(&self, seconds: f64) -> Duration {
        self.0.real(seconds.max(0.0))
    }
}

/// The drivers' configuration for the devices `sim` serves (started with `config`), the
/// motors and encoders reached over `via`.
pub fn devices_config(sim: &SimHandle, config: &SimConfig, via: ModbusVia) -> DevicesConfig {
    let t = sim.devices();
    let endpoints = t.endpoints();
    DevicesConfig::for_endpoints(&endpoints, &config.profiles, config.clock.speed, via)
}
