//! A simulator and the drivers connected to it, for the station's integration tests.

#![allow(dead_code)]

use diflux_devices::config::{Endpoints, ModbusVia};
use diflux_devices::{Devices, DevicesConfig, connect};
use diflux_sim::{SimConfig, SimHandle, Simulator};
use diflux_station::Clock;
use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;

/// The simulator's clock.
pub struct Sim(pub diflux_sim::SimClock);

impl Clock for Sim {
    fn now(&self) -> f64 {
        self.0.now_s()
    }
    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        let d = self.0.real(seconds);
        Box::pin(tokio::time::sleep(d))
    }
    fn real_duration(&self, seconds: f64) -> std::time::Duration {
        self.0.real(seconds.max(0.0))
    }
}

/// A running simulator (default station, clock ×`speed`, a free TCP port) and its drivers.
pub struct Bench {
    pub dir: PathBuf,
    pub config: SimConfig,
    pub sim: SimHandle,
    pub devices: Devices,
}

pub async fn start(name: &str, speed: f64) -> Bench {
    let dir = std::env::temp_dir().join(format!("diflux-station-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut config = SimConfig::default();
    config.clock.speed = speed;
    config.endpoints.tcp_port = 0;
    let sim = Simulator::start(config.clone(), &dir).await.unwrap();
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
    let dc = DevicesConfig::for_endpoints(
        &endpoints,
        &config.profiles,
        config.clock.speed,
        ModbusVia::Rtu,
    );
    let devices = connect(&dc).unwrap();
    Bench {
        dir,
        config,
        sim,
        devices,
    }
}
