//! A simulator and the drivers connected to it, and recorded observations without an
//! instrument ([`synthetic`]), for the station's integration tests.

#![allow(dead_code)]

pub mod synthetic;

use diflux_devices::config::ModbusVia;
use diflux_devices::{Devices, connect};
use diflux_sim::{SimConfig, SimHandle, Simulator};
use diflux_station::simulated::devices_config;
use std::path::PathBuf;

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
    let devices = connect(&devices_config(&sim, &config, ModbusVia::Rtu)).unwrap();
    Bench {
        dir,
        config,
        sim,
        devices,
    }
}
