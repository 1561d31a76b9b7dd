//! One station's observations in the central store, read as the exports, plots and reports
//! read a station's own database.

use diflux_reports::{LoadedObservation, ObservationSource, ReportError};
use diflux_store::{ObservationRecord, StoredResult, StoredSet};
use jiff::Timestamp;

use crate::{Central, CentralObservation};

/// A station of the central store, as a source of the exports, plots and reports.
#[derive(Debug, Clone)]
pub struct CentralStation {
    central: Central,
    station: String,
}

impl CentralStation {
    /// Returns the source of `station`'s observations in `central`.
    pub fn new(central: Central, station: &str) -> CentralStation {
        CentralStation {
            central,
            station: station.to_string(),
        }
    }
}

impl CentralObservation {
    /// Returns the observation as the station's database holds it, its rows numbered as
    /// the station numbered them.
    pub fn into_loaded(self) -> LoadedObservation {
        let observation_id = self.summary.id;
        let sets = self
            .sets
            .into_iter()
            .map(|set| StoredSet {
                id: set.station_row,
                set_index: set.set_index,
                started_at: set.started_at,
                ended_at: set.ended_at,
                readings: set.readings,
                results: set
                    .results
                    .into_iter()
                    .map(|r| StoredResult {
                        id: r.station_row,
                        set_id: set.station_row,
                        observation_id,
                        result: r.result,
                    })
                    .collect(),
            })
            .collect();
        LoadedObservation {
            instrument: self.instrument,
            record: ObservationRecord {
                summary: self.summary,
                config_text: self.config_text,
                plan: self.plan,
                sets,
            },
        }
    }
}

impl ObservationSource for CentralStation {
    fn describe(&self) -> String {
        format!(
            "the central store {} (station {})",
            self.central.server(),
            self.station
        )
    }

    async fn observations_between(
        &self,
        from: Timestamp,
        to: Timestamp,
    ) -> Result<Vec<LoadedObservation>, ReportError> {
        let observations = self
            .central
            .observations_between(&self.station, from, to)
            .await
            .map_err(|e| ReportError::Source(Box::new(e)))?;
        Ok(observations
            .into_iter()
            .map(CentralObservation::into_loaded)
            .collect())
    }
}
