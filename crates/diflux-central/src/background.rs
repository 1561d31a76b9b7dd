//! The daemon's sync after each observation: started in the background, limited in time,
//! its failures logged and never passed on, so the central store cannot hold up or fail an
//! observation.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use diflux_store::Store;
use tokio::task::JoinHandle;

use crate::{Central, CentralConfig, SyncReport, sync};

/// Starts syncs of one station's database into the central store in the background, one at a
/// time.
#[derive(Debug, Clone)]
pub struct BackgroundSync {
    config: CentralConfig,
    store: Store,
    station: String,
    busy: Arc<AtomicBool>,
    last: Arc<Mutex<Option<SyncReport>>>,
}

/// Clears the busy flag when the sync's task ends, however it ends.
struct Done(Arc<AtomicBool>);

impl Drop for Done {
    fn drop(&mut self) {
        self.0.store(false, Ordering::SeqCst);
    }
}

impl BackgroundSync {
    /// Syncs of `store`, the database of station `station` (its IAGA code), as `config` says.
    pub fn new(config: CentralConfig, store: Store, station: &str) -> BackgroundSync {
        BackgroundSync {
            config,
            store,
            station: station.to_string(),
            busy: Arc::new(AtomicBool::new(false)),
            last: Arc::new(Mutex::new(None)),
        }
    }

    /// Returns the report of the last sync that reached the central store (one that stopped
    /// on an error gives what it had done by then and the backlog it left), or `None` before
    /// the first. Its `backlog` is what the station still has to send, e.g. for a metric.
    pub fn last_report(&self) -> Option<SyncReport> {
        *self
            .last
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    fn remember(&self, report: SyncReport) {
        *self
            .last
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner()) = Some(report);
    }

    /// Starts a sync on the current tokio runtime and returns at once, with its task; `None`
    /// when the previous one is still running (it sends the newest rows as well, or the next
    /// one does). The task gives up after the section's `timeout_s` and logs what it did or
    /// why it failed; it never panics on a failure of the central store.
    pub fn start(&self) -> Option<JoinHandle<Option<SyncReport>>> {
        if self.busy.swap(true, Ordering::SeqCst) {
            tracing::info!("central store: the previous sync is still running");
            return None;
        }
        let done = Done(self.busy.clone());
        let this = self.clone();
        Some(tokio::spawn(async move {
            let _done = done;
            this.run_once().await
        }))
    }

    async fn run_once(&self) -> Option<SyncReport> {
        let server = self.config.server();
        let attempt = async {
            let central = Central::connect_station(&self.config)
                .await
                .map_err(|e| e.to_string())?;
            let result = sync(&self.store, &central, &self.station, self.config.batch_size).await;
            central.close().await;
            result.map_err(|e| {
                self.remember(e.report);
                format!(
                    "{e} (sent {}; left to send {})",
                    e.report.sent, e.report.backlog
                )
            })
        };
        match tokio::time::timeout(self.config.timeout(), attempt).await {
            Ok(Ok(report)) => {
                self.remember(report);
                tracing::info!(
                    server,
                    "central store: sent {}; already there {}",
                    report.sent,
                    report.already_there
                );
                Some(report)
            }
            Ok(Err(e)) => {
                tracing::warn!(
                    server,
                    "central store: sync failed, retried after the next observation: {e}"
                );
                None
            }
            Err(_) => {
                tracing::warn!(
                    server,
                    "central store: sync gave up after {} s (central.timeout_s), retried after \
                     the next observation",
                    self.config.timeout_s
                );
                None
            }
        }
    }
}
