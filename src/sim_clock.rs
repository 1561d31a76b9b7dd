//! The simulator's clock as the station's clock, for observations on the simulated instrument.

use diflux_station::Clock;
use std::future::Future;
use std::pin::Pin;

/// Instrument time of a running simulator (possibly faster than real time).
pub struct SimulatedClock(pub diflux_sim::SimClock);

impl Clock for SimulatedClock {
    fn now(&self) -> f64 {
        self.0.now_s()
    }

    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        Box::pin(tokio::time::sleep(self.0.real(seconds.max(0.0))))
    }

    fn real_duration(&self, seconds: f64) -> std::time::Duration {
        self.0.real(seconds.max(0.0))
    }
}

/// The drivers' configuration for wherever a running simulator serves its devices.
pub fn devices_for(
    sim: &diflux_sim::SimHandle,
    config: &diflux_sim::SimConfig,
) -> diflux_devices::DevicesConfig {
    let t = sim.devices();
    let endpoints = diflux_devices::config::Endpoints {
        rs485: t.rs485.clone(),
        tcp: t.tcp,
        inclinometer: t.inclinometer.clone(),
        fluxgate: t.fluxgate.clone(),
        mark: t.mark.clone(),
        scalar: t.scalar.clone(),
        units: t.units,
    };
    diflux_devices::DevicesConfig::for_endpoints(
        &endpoints,
        &config.profiles,
        config.clock.speed,
        diflux_devices::config::ModbusVia::Rtu,
    )
}
