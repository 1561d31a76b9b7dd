//! Round trip of one Modbus request (read two input registers) to the simulator over the
//! RS-485 pseudo-terminal and over TCP, and of one inclinometer query. The simulated device
//! latency is scaled away (clock at 1000×), so this measures transport and simulator
//! overhead: the floor under what a driver can reach. Run: `cargo bench -p diflux-sim`.

#[path = "../tests/it/support.rs"]
mod support;

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use diflux_protocol::inclinometer;
use diflux_protocol::modbus::Request;
use support::{Serial, Tcp};

fn roundtrip(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut cfg = support::fast_config();
    cfg.clock.speed = 1000.0;
    let (_dir, h) = rt.block_on(support::start("bench", cfg));
    let mut bus = rt.block_on(async { Serial::open(&h.devices().rs485).unwrap() });
    let mut tcp = rt.block_on(Tcp::connect(h.devices().tcp)).unwrap();
    let mut tilt = rt.block_on(async { Serial::open(&h.devices().inclinometer).unwrap() });
    let req = Request::ReadInput {
        address: 0,
        count: 2,
    };
    let mut g = c.benchmark_group("simulator round trip");
    g.measurement_time(Duration::from_secs(3));
    g.bench_function("modbus rtu on pty, read 2 input registers", |b| {
        b.iter(|| rt.block_on(bus.rtu(11, &req)).unwrap())
    });
    g.bench_function("modbus tcp, read 2 input registers", |b| {
        b.iter(|| rt.block_on(tcp.req(11, &req)).unwrap())
    });
    let q = inclinometer::encode_query();
    g.bench_function("inclinometer query on pty", |b| {
        b.iter(|| rt.block_on(tilt.query(&q, Duration::from_secs(1))).unwrap())
    });
    g.finish();
    drop(h);
}

criterion_group!(benches, roundtrip);
criterion_main!(benches);
