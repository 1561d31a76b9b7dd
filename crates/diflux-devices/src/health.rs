//! The devices' health over the life of the process: how many requests of each device
//! failed, what the last failure was, and how often each link (bus, TCP connection, serial
//! line) had to be reopened. The drivers and transports count; the status page and the
//! metrics read a [`HealthReport`].
//!
//! The counters live in one registry per process, so that a transport task deep inside a
//! link counts without being handed anything; they only ever grow.

use std::collections::BTreeMap;
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::SystemTime;

use crate::error::{DeviceError, DeviceErrorKind};

/// What the registry knows about one device.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DeviceCounts {
    /// Failed requests since the process started.
    pub errors: u64,
    /// The last failure in words, and when it happened.
    pub last_error: Option<(SystemTime, String)>,
}

/// A copy of every counter at one instant.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HealthReport {
    /// Per configured device name.
    pub devices: BTreeMap<String, DeviceCounts>,
    /// Reopenings after a loss, per link endpoint (port path or `tcp://` address); the first
    /// open is not counted.
    pub reconnects: BTreeMap<String, u64>,
}

impl HealthReport {
    /// Returns the counts of the device `name` (zero when it never failed).
    pub fn device(&self, name: &str) -> DeviceCounts {
        self.devices.get(name).cloned().unwrap_or_default()
    }

    /// Returns how often the link at `endpoint` was reopened.
    pub fn reconnects_of(&self, endpoint: &str) -> u64 {
        self.reconnects.get(endpoint).copied().unwrap_or(0)
    }
}

fn registry() -> MutexGuard<'static, HealthReport> {
    static REGISTRY: OnceLock<Mutex<HealthReport>> = OnceLock::new();
    REGISTRY
        .get_or_init(Mutex::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Makes the error of a failed request of the device `name` and counts it: the one way the
/// drivers make their errors. Two kinds say nothing about the device's health and are not
/// counted: a saturated fluxgate (the field is outside its range; the station re-points) and
/// an argument refused before anything was sent.
pub(crate) fn failure(name: &str, kind: impl Into<DeviceErrorKind>) -> DeviceError {
    let error = DeviceError::new(name, kind);
    let healthy = matches!(
        error.kind,
        DeviceErrorKind::Saturated | DeviceErrorKind::InvalidArgument(_)
    );
    if !healthy {
        record_error(name, &error.kind);
    }
    error
}

/// Counts a failed request of the device `name`, with what went wrong.
pub fn record_error(name: &str, error: &dyn std::fmt::Display) {
    let mut r = registry();
    let counts = r.devices.entry(name.to_string()).or_default();
    counts.errors += 1;
    counts.last_error = Some((SystemTime::now(), error.to_string()));
}

/// Counts a reopening of the link at `endpoint` after it was lost.
pub fn record_reconnect(endpoint: &str) {
    *registry()
        .reconnects
        .entry(endpoint.to_string())
        .or_default() += 1;
}

/// Returns a copy of every counter.
pub fn report() -> HealthReport {
    registry().clone()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn counts_only_grow_and_keep_the_last_error() {
        let before = report();
        assert_eq!(before.device("health-test-encoder").errors, 0);
        record_error("health-test-encoder", &"no reply within 200 ms");
        record_error("health-test-encoder", &"malformed reply: CRC");
        record_reconnect("/dev/health-test");
        record_reconnect("/dev/health-test");
        let after = report();
        let counts = after.device("health-test-encoder");
        assert_eq!(counts.errors, 2);
        assert_eq!(
            counts.last_error.map(|(_, text)| text).as_deref(),
            Some("malformed reply: CRC")
        );
        assert_eq!(after.reconnects_of("/dev/health-test"), 2);

        // A saturated fluxgate is a state of the field, not of the device.
        let e = failure("health-test-fluxgate", DeviceErrorKind::Saturated);
        assert_eq!(e.to_string(), "health-test-fluxgate: fluxgate saturated");
        failure(
            "health-test-fluxgate",
            crate::LinkError::Timeout(Duration::from_millis(5)),
        );
        assert_eq!(report().device("health-test-fluxgate").errors, 1);
        assert_eq!(after.reconnects_of("/dev/never-opened"), 0);
    }
}
