//! What a station shows of itself over HTTP while the daemon runs: Prometheus metrics at
//! `/metrics` and a read-only status page at `/`, both made from the station's database,
//! the devices' health counters and the central store's sync backlog.
//!
//! The `[http]` section ([`HttpConfig`]) turns it on; [`Server`] serves a [`Monitor`] on the
//! daemon's runtime. The page and the metrics are rendered from one [`Status`], gathered
//! at each request (the database reads are reused while nothing new was stored).

pub mod config;
pub mod metrics;
pub mod page;
pub mod server;
pub mod status;

pub use config::HttpConfig;
pub use server::{Limits, Server};
pub use status::{DeviceLink, Monitor, StationInfo, Status, SyncBacklog};

/// Why the status could not be gathered.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// The database refused.
    #[error(transparent)]
    Store(#[from] diflux_store::StoreError),
    /// The stored series could not be loaded.
    #[error(transparent)]
    Report(#[from] diflux_reports::ReportError),
}
