//! What the metrics and the status page show, gathered in one [`Status`] from the station's
//! database (the daemon's state, the last observation, the last night, the baselines of the
//! last months), the device health counters and the sync backlog.

use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use diflux_devices::health::{self, HealthReport};
use diflux_reports::LoadedObservation;
use diflux_reports::data::{EXPORT_METHOD, utc_date};
use diflux_reports::report::load_night;
use diflux_reports::{DateRange, SetRow, load_sets};
use diflux_store::{
    DaemonState, ObservationKey, ObservationSummary, Status as ObservationStatus, Store,
};
use jiff::{Timestamp, ToSpan};

use crate::WebError;

/// Days of baselines the page plots at most, ending on the day of the last observation.
pub const PLOT_DAYS: i64 = 90;

/// How long the data read from the database are reused while no new observation appears
/// (results added later by `reprocess` show after at most this long).
const REUSE_FOR: Duration = Duration::from_secs(60);

/// The station as the page and the metrics name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StationInfo {
    /// IAGA code, the `station` label of every metric.
    pub code: String,
    /// The station's name.
    pub name: String,
    /// The daemon's version.
    pub version: String,
}

/// One configured device and the link it is reached through.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceLink {
    /// Configured device name.
    pub name: String,
    /// Port path or TCP address of its link (devices on one bus share it).
    pub link: String,
}

/// The number of observations the central store does not hold yet, as the sync last found
/// it. The metric is absent until the sync sets it, so a station without a central store
/// shows none.
#[derive(Debug, Clone)]
pub struct SyncBacklog(Arc<AtomicI64>);

impl Default for SyncBacklog {
    fn default() -> Self {
        SyncBacklog(Arc::new(AtomicI64::new(-1)))
    }
}

impl SyncBacklog {
    /// Records that `observations` observations wait to be sent to the central store.
    pub fn set(&self, observations: u64) {
        let value = i64::try_from(observations).unwrap_or(i64::MAX);
        self.0.store(value, Ordering::Relaxed);
    }

    /// Returns the backlog last set, or `None` when the sync never reported one.
    pub fn get(&self) -> Option<u64> {
        u64::try_from(self.0.load(Ordering::Relaxed)).ok()
    }
}

/// A set of a stored observation with the result shown for it: the latest exact result,
/// else the latest of any method.
#[derive(Debug, Clone, PartialEq)]
pub struct ShownSet {
    /// Observation id.
    pub observation_id: i64,
    /// Index of the set in its observation (0-based).
    pub set_index: u32,
    /// The result shown.
    pub result: diflux_store::SetResult,
}

/// The data read from the database, reused while nothing new was stored.
#[derive(Debug, Clone)]
pub struct StoredData {
    /// The range of the plotted baselines.
    pub window: Option<DateRange>,
    /// The sets of that range with their exact results, oldest first.
    pub rows: Vec<SetRow>,
    /// Every observation of the last observation's UTC date.
    pub night: Vec<LoadedObservation>,
    /// How many stored observations ended complete, aborted and failed, in that order.
    pub ended: [(ObservationStatus, u64); 3],
}

/// The ended observations of `keys` counted by how they ended: complete, aborted, failed.
fn count_ended(keys: &[ObservationKey]) -> [(ObservationStatus, u64); 3] {
    let mut counts = ENDED.map(|s| (s, 0));
    for key in keys {
        if let Some(c) = counts.iter_mut().find(|(s, _)| *s == key.status) {
            c.1 += 1;
        }
    }
    counts
}

/// How an observation can end, in the order the metrics list them.
const ENDED: [ObservationStatus; 3] = [
    ObservationStatus::Complete,
    ObservationStatus::Aborted,
    ObservationStatus::Failed,
];

impl Default for StoredData {
    fn default() -> Self {
        StoredData {
            window: None,
            rows: Vec::new(),
            night: Vec::new(),
            ended: ENDED.map(|s| (s, 0)),
        }
    }
}

/// Everything shown, at one instant.
#[derive(Debug, Clone)]
pub struct Status {
    /// The station.
    pub station: StationInfo,
    /// When it was gathered.
    pub taken_at: Timestamp,
    /// What the daemon last wrote about itself.
    pub daemon: Option<DaemonState>,
    /// The most recently started observation.
    pub last: Option<ObservationSummary>,
    /// The baselines and the last night.
    pub stored: Arc<StoredData>,
    /// The configured devices and their links.
    pub devices: Vec<DeviceLink>,
    /// The device health counters.
    pub health: HealthReport,
    /// The sync backlog, when a sync reported one.
    pub sync_backlog: Option<u64>,
}

impl Status {
    /// Returns the newest set whose result has no bad flag, and the good one before it.
    pub fn last_good_sets(&self) -> (Option<&SetRow>, Option<&SetRow>) {
        let mut good = self.stored.rows.iter().rev().filter(|r| r.is_good());
        (good.next(), good.next())
    }

    /// Returns the sets of the last observation, each with the result shown for it.
    pub fn last_observation_sets(&self) -> Vec<ShownSet> {
        let Some(last) = &self.last else {
            return Vec::new();
        };
        shown_sets(
            self.stored
                .night
                .iter()
                .filter(|o| o.record.summary.id == last.id),
        )
    }

    /// Returns the sets of every observation of the last night.
    pub fn night_sets(&self) -> Vec<ShownSet> {
        shown_sets(self.stored.night.iter())
    }
}

fn shown_sets<'a>(observations: impl Iterator<Item = &'a LoadedObservation>) -> Vec<ShownSet> {
    let mut out = Vec::new();
    for o in observations {
        for set in &o.record.sets {
            let shown = set
                .results
                .iter()
                .rev()
                .find(|r| r.result.method == EXPORT_METHOD)
                .or(set.results.last());
            if let Some(r) = shown {
                out.push(ShownSet {
                    observation_id: o.record.summary.id,
                    set_index: set.set_index,
                    result: r.result.clone(),
                });
            }
        }
    }
    out
}

/// What identifies the stored data: a new observation, or a change of the last one's state,
/// means they must be read again.
type Freshness = Option<(i64, ObservationStatus, Option<Timestamp>)>;

/// The source of every [`Status`]: the station's database, its devices and the sync backlog.
#[derive(Debug)]
pub struct Monitor {
    store: Store,
    station: StationInfo,
    devices: Vec<DeviceLink>,
    sync_backlog: SyncBacklog,
    cache: Mutex<Option<(Freshness, Instant, Arc<StoredData>)>>,
}

impl Monitor {
    /// Creates the monitor of the station `station` with the database `store`, the
    /// configured `devices` and the backlog the central store's sync sets (a clone of it).
    pub fn new(
        store: Store,
        station: StationInfo,
        devices: Vec<DeviceLink>,
        sync_backlog: SyncBacklog,
    ) -> Self {
        Monitor {
            store,
            station,
            devices,
            sync_backlog,
            cache: Mutex::new(None),
        }
    }

    /// Gathers the status now.
    pub async fn status(&self) -> Result<Status, WebError> {
        let daemon = self.store.daemon_state().await?;
        let last = self.store.last_observation().await?;
        let stored = self.stored_data(last.as_ref()).await?;
        Ok(Status {
            station: self.station.clone(),
            taken_at: Timestamp::now(),
            daemon,
            last,
            stored,
            devices: self.devices.clone(),
            health: health::report(),
            sync_backlog: self.sync_backlog.get(),
        })
    }

    async fn stored_data(
        &self,
        last: Option<&ObservationSummary>,
    ) -> Result<Arc<StoredData>, WebError> {
        let freshness = last.map(|o| (o.id, o.status, o.ended_at));
        if let Some((known, at, data)) = &*self.lock_cache()
            && *known == freshness
            && at.elapsed() < REUSE_FOR
        {
            return Ok(data.clone());
        }
        let data = Arc::new(match last {
            Some(last) => self.read(last).await?,
            None => StoredData::default(),
        });
        *self.lock_cache() = Some((freshness, Instant::now(), data.clone()));
        Ok(data)
    }

    fn lock_cache(
        &self,
    ) -> std::sync::MutexGuard<'_, Option<(Freshness, Instant, Arc<StoredData>)>> {
        self.cache.lock().unwrap_or_else(|p| p.into_inner())
    }

    async fn read(&self, last: &ObservationSummary) -> Result<StoredData, WebError> {
        let night = utc_date(last.started_at);
        let window = DateRange {
            from: night.checked_sub((PLOT_DAYS - 1).days()).unwrap_or(night),
            to: night,
        };
        let (rows, _) = load_sets(&self.store, &window).await?;
        // A younger station's plot starts with its first set, as `difluxd plot` does.
        let window = DateRange {
            from: rows
                .first()
                .map_or(window.from, |r| utc_date(r.result.reference_time)),
            ..window
        };
        let night = load_night(&self.store, night).await?;
        let ended = count_ended(&self.store.observation_keys().await?);
        Ok(StoredData {
            window: Some(window),
            rows,
            night,
            ended,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_backlog_is_absent_until_the_sync_sets_it() {
        let backlog = SyncBacklog::default();
        assert_eq!(backlog.get(), None);
        let shared = backlog.clone();
        shared.set(12);
        assert_eq!(backlog.get(), Some(12));
        shared.set(0);
        assert_eq!(backlog.get(), Some(0));
    }
}
