//! The simulated clock: instrument time that may run faster than real time.

use std::sync::Arc;
use std::time::{Duration, Instant};

/// Instrument time as Unix seconds, advancing `speed` times faster than real time.
#[derive(Debug, Clone)]
pub struct SimClock {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    start_unix_s: f64,
    real_start: Instant,
    speed: f64,
}

impl SimClock {
    /// A clock that reads `start_unix_s` now and runs at `speed` × real time.
    pub fn new(start_unix_s: f64, speed: f64) -> Self {
        Self {
            inner: Arc::new(Inner {
                start_unix_s,
                real_start: Instant::now(),
                speed,
            }),
        }
    }

    /// Instrument time now, Unix seconds.
    pub fn now_s(&self) -> f64 {
        self.inner.start_unix_s + self.inner.real_start.elapsed().as_secs_f64() * self.inner.speed
    }

    /// Instrument time now, Unix milliseconds.
    pub fn now_ms(&self) -> i64 {
        (self.now_s() * 1000.0).floor() as i64
    }

    /// Instrument time at which the simulation started, Unix seconds.
    pub fn start_s(&self) -> f64 {
        self.inner.start_unix_s
    }

    /// How many times faster than real time the instrument runs.
    pub fn speed(&self) -> f64 {
        self.inner.speed
    }

    /// The real duration of `sim_s` instrument seconds.
    pub fn real(&self, sim_s: f64) -> Duration {
        Duration::from_secs_f64((sim_s / self.inner.speed).max(0.0))
    }

    /// Sleeps until the instrument clock reads `unix_s`.
    pub async fn sleep_until(&self, unix_s: f64) {
        let d = unix_s - self.now_s();
        if d > 0.0 {
            tokio::time::sleep(self.real(d)).await;
        }
    }

    /// Sleeps for `sim_s` instrument seconds.
    pub async fn sleep(&self, sim_s: f64) {
        tokio::time::sleep(self.real(sim_s)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_faster_than_real_time() {
        let c = SimClock::new(1000.0, 100.0);
        let t0 = c.now_s();
        std::thread::sleep(Duration::from_millis(20));
        let dt = c.now_s() - t0;
        // 20 ms real is at least 2 s instrument time.
        assert!(dt >= 2.0, "{dt}");
        assert_eq!(c.real(1.0), Duration::from_millis(10));
        assert_eq!(c.start_s(), 1000.0);
    }
}
