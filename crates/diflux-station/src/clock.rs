//! Time as the observation sees it: the system clock on a real instrument, the simulator's
//! (possibly faster) clock in a simulation.

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

/// A source of Unix time and of waiting in that time.
pub trait Clock: Send + Sync {
    /// Now, in Unix seconds.
    fn now(&self) -> f64;
    /// Waits `seconds` of this clock's time.
    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>>;
    /// The real time that `seconds` of this clock's time take.
    fn real_duration(&self, seconds: f64) -> Duration {
        Duration::from_secs_f64(seconds.max(0.0))
    }
}

/// The system clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> f64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0)
    }

    fn sleep(&self, seconds: f64) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        Box::pin(tokio::time::sleep(Duration::from_secs_f64(
            seconds.max(0.0),
        )))
    }
}
