//! Requests per second on the RS-485 bus and the Modbus TCP round trip, drivers against the
//! simulator. Run: `cargo bench -p diflux-devices --bench links`.
//!
//! Two simulator clocks: at 1× the simulator answers as the documented hardware would (2 ms
//! latency plus the reply's characters at 19200 baud), so the RTU figures are what a real
//! bus gives; at 1000× the device side costs next to nothing and the figures are the
//! overhead of the driver stack (task, framing, pseudo-terminal or loopback socket,
//! the RTU 3.5-character silence).

use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use diflux_devices::config::{DevicesConfig, ModbusVia};
use diflux_devices::{Devices, connect};
use diflux_sim::{SimConfig, SimHandle, Simulator};

struct Bench {
    rt: tokio::runtime::Runtime,
    sim: Option<SimHandle>,
    dir: PathBuf,
}

impl Bench {
    fn start(speed: f64) -> Self {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("runtime");
        let dir = std::env::temp_dir().join(format!(
            "diflux-devices-bench-{}-{speed}",
            std::process::id()
        ));
        let mut cfg = SimConfig::default();
        cfg.clock.speed = speed;
        cfg.endpoints.tcp_port = 0;
        cfg.variometer.backfill = false;
        let sim = rt.block_on(Simulator::start(cfg, &dir)).expect("simulator");
        Self {
            rt,
            sim: Some(sim),
            dir,
        }
    }

    fn devices(&self, via: ModbusVia) -> Devices {
        let t = self.sim.as_ref().expect("running").devices();
        let endpoints = t.endpoints();
        let speed = self.sim.as_ref().expect("running").clock().speed();
        let profiles = diflux_protocol::DeviceProfiles::default();
        let mut cfg = DevicesConfig::for_endpoints(&endpoints, &profiles, speed, via);
        // The benchmark needs the Modbus units only.
        cfg.mark_detector = None;
        cfg.scalar = None;
        let _guard = self.rt.enter();
        connect(&cfg).expect("configuration")
    }
}

impl Drop for Bench {
    fn drop(&mut self) {
        if let Some(s) = self.sim.take() {
            let _guard = self.rt.enter();
            s.shutdown();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn modbus(c: &mut Criterion) {
    for (speed, label) in [(1.0, "sim 1x"), (1000.0, "sim 1000x")] {
        let bench = Bench::start(speed);
        for (via, name) in [(ModbusVia::Rtu, "rtu"), (ModbusVia::Tcp, "tcp")] {
            let d = bench.devices(via);
            // One encoder read: position and status in one request (a round trip).
            let mut g = c.benchmark_group(format!("{name} ({label})"));
            g.sample_size(20).measurement_time(Duration::from_secs(3));
            g.throughput(Throughput::Elements(1));
            let enc = d.azimuth.encoder.clone();
            g.bench_function("encoder read", |b| {
                b.to_async(&bench.rt)
                    .iter(|| async { enc.read().await.expect("encoder read") })
            });
            // All four units at once: the bus task serialises them, TCP pipelines nothing
            // either (one connection, one request in flight).
            g.throughput(Throughput::Elements(4));
            let (ma, me) = (d.azimuth.motor.clone(), d.elevation.motor.clone());
            let (ea, ee) = (d.azimuth.encoder.clone(), d.elevation.encoder.clone());
            g.bench_function("4 units concurrently", |b| {
                b.to_async(&bench.rt).iter(|| async {
                    let (a, b, c, d) = tokio::join!(ma.state(), me.state(), ea.read(), ee.read());
                    a.and(b).expect("motor");
                    c.and(d).expect("encoder");
                })
            });
            g.finish();
        }
    }
}

criterion_group!(benches, modbus);
criterion_main!(benches);
