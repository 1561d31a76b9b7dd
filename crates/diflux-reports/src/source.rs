//! Where the exports, plots and reports read a station's observations from: the station's
//! own database (implemented here) or the network's central store (implemented in
//! `diflux-central`). A source only loads; everything the reports make of what it loads is
//! the same whichever it is.

use std::future::Future;

use diflux_store::{ObservationRecord, Store};
use jiff::Timestamp;

use crate::ReportError;

/// One stored observation with the instrument that made it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedObservation {
    /// Instrument (`automatic`, `manual`, ...).
    pub instrument: String,
    /// Everything stored about it.
    pub record: ObservationRecord,
}

/// A station's stored observations, wherever they are kept.
pub trait ObservationSource {
    /// Names the source in messages: the database file, or the central store and the
    /// station.
    fn describe(&self) -> String;

    /// Loads every observation started in `[from, to)`, oldest first, with its plan, sets,
    /// readings, results and flags.
    fn observations_between(
        &self,
        from: Timestamp,
        to: Timestamp,
    ) -> impl Future<Output = Result<Vec<LoadedObservation>, ReportError>> + Send;
}

impl ObservationSource for Store {
    fn describe(&self) -> String {
        self.path().display().to_string()
    }

    async fn observations_between(
        &self,
        from: Timestamp,
        to: Timestamp,
    ) -> Result<Vec<LoadedObservation>, ReportError> {
        let mut out = Vec::new();
        for summary in Store::observations_between(self, from, to).await? {
            // Gone between the listing and the read: a concurrent prune, nothing to show.
            let Some(record) = self.observation(summary.id).await? else {
                continue;
            };
            out.push(LoadedObservation {
                instrument: self.instrument(summary.id).await?,
                record,
            });
        }
        Ok(out)
    }
}
