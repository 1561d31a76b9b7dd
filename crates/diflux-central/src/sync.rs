//! Store and forward: sends the central store what a station's database holds and the
//! central store does not, oldest first, in bounded batches of one transaction each.
//!
//! What to send is worked out afresh by every sync from the stable ids on both sides, never
//! from a record of what an earlier sync sent: a sync cut off anywhere (the process killed,
//! the connection lost, the server restarted) has committed whole batches only, and the next
//! sync sends what is still missing. Every insert also skips rows the store already holds, so
//! two syncs of one station at the same time leave one copy as well. A central store restored
//! from an older backup is filled up again the same way.

use std::collections::{HashMap, HashSet};
use std::fmt;

use diflux_store::{Holdings, ObservationKey, Purpose, ResultKey, Status, Store};
use jiff::Timestamp;
use uuid::Uuid;

use crate::error::{Ctx, Result};
use crate::model::{parse_uuid, result_uuids};
use crate::write::insert_batch;
use crate::{Central, CentralAttempt, CentralError, CentralObservation, CentralResult, LateResult};

/// A number of observations, attempts and results.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Observations, each with its plan, sets, readings, results and flags.
    pub observations: usize,
    /// Attempts that produced no complete observation.
    pub attempts: usize,
    /// Results, sent with their observation or on their own (added by a reprocess to an
    /// observation sent before).
    pub results: usize,
}

impl Counts {
    /// Whether all three are zero.
    pub fn is_empty(&self) -> bool {
        self.total() == 0
    }

    /// Returns the sum of the three: the items a backlog holds, for a metric.
    pub fn total(&self) -> usize {
        self.observations + self.attempts + self.results
    }
}

impl fmt::Display for Counts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} observations, {} attempts, {} results",
            self.observations, self.attempts, self.results
        )
    }
}

/// What a sync did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SyncReport {
    /// What it sent that the central store did not hold.
    pub sent: Counts,
    /// What the central store held already: before the sync, or found there while sending
    /// (sent by an earlier sync cut off before it could tell, or by one at the same time).
    pub already_there: Counts,
    /// What is still to be sent: nothing after a sync that ended well.
    pub backlog: Counts,
    /// Observations still running at the station, sent once they end.
    pub running: usize,
    /// Transactions committed.
    pub batches: usize,
}

/// A sync that stopped on an error, with what it had done by then (whole batches only).
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct SyncError {
    /// What was sent before the error, and the backlog left.
    pub report: SyncReport,
    /// The error.
    #[source]
    pub error: CentralError,
}

/// One thing to send, in the station's time order: an index into the backlog's lists.
#[derive(Debug, Clone, Copy)]
enum Item {
    Observation(usize),
    Attempt(usize),
    Result(usize),
}

/// A result to send that was added after its observation was sent.
struct PendingResult {
    key: ResultKey,
    uuid: Uuid,
    observation_uuid: Uuid,
}

/// What the station holds that the central store does not, oldest first.
struct Backlog {
    observations: Vec<ObservationKey>,
    attempts: Vec<CentralAttempt>,
    results: Vec<PendingResult>,
    /// Every item, in the order they are sent.
    order: Vec<Item>,
    /// Result ids of the station by row number.
    result_uuids: HashMap<i64, Uuid>,
    /// How many results each observation to be sent has (by its index).
    results_of: HashMap<usize, usize>,
    running: usize,
    already_there: Counts,
}

impl Backlog {
    /// What `items` hold, results of their observations included.
    fn count(&self, items: &[Item]) -> Counts {
        let mut c = Counts::default();
        for item in items {
            match item {
                Item::Observation(i) => {
                    c.observations += 1;
                    c.results += self.results_of.get(i).copied().unwrap_or(0);
                }
                Item::Attempt(_) => c.attempts += 1,
                Item::Result(_) => c.results += 1,
            }
        }
        c
    }
}

/// The ids of `sql`'s rows of `station`.
async fn ids(
    central: &Central,
    station: &str,
    sql: &'static str,
    context: &'static str,
) -> Result<HashSet<Uuid>> {
    let ids: Vec<Uuid> = sqlx::query_scalar(sql)
        .bind(station)
        .fetch_all(&central.pool)
        .await
        .ctx(context)?;
    Ok(ids.into_iter().collect())
}

async fn backlog(store: &Store, central: &Central, station: &str) -> Result<Backlog> {
    let held_observations = ids(
        central,
        station,
        "SELECT uuid FROM observations WHERE station = $1",
        "listing the observations held",
    )
    .await?;
    let held_attempts = ids(
        central,
        station,
        "SELECT uuid FROM attempts WHERE station = $1",
        "listing the attempts held",
    )
    .await?;
    let held_results = ids(
        central,
        station,
        "SELECT uuid FROM results WHERE station = $1",
        "listing the results held",
    )
    .await?;
    let mut already_there = Counts::default();
    let mut running = 0;
    let mut observations = Vec::new();
    // When each observation to be sent started, to send its attempts after it.
    let mut sending: HashMap<Uuid, (Timestamp, usize)> = HashMap::new();
    let mut observation_uuid: HashMap<i64, Uuid> = HashMap::new();
    for key in store.observation_keys().await? {
        let uuid = parse_uuid(&key.uuid)?;
        observation_uuid.insert(key.id, uuid);
        if held_observations.contains(&uuid) {
            already_there.observations += 1;
        } else if key.status == Status::Running {
            running += 1;
        } else {
            sending.insert(uuid, (key.started_at, observations.len()));
            observations.push(key);
        }
    }
    // (time, kind, index): the station's order, observations before what refers to them.
    let mut timeline: Vec<(Timestamp, u8, usize, Item)> = observations
        .iter()
        .enumerate()
        .map(|(i, k)| (k.started_at, 0, i, Item::Observation(i)))
        .collect();

    let mut attempts = Vec::new();
    for key in store.attempt_keys().await? {
        let attempt = CentralAttempt::from_station(&key)?;
        if held_attempts.contains(&attempt.uuid) {
            already_there.attempts += 1;
            continue;
        }
        let at = match attempt.observation_uuid {
            Some(o) if !held_observations.contains(&o) => match sending.get(&o) {
                // After its observation, even if the station's clock says otherwise.
                Some((started, _)) => attempt.at.max(*started),
                // Its observation is still running: both go once it has ended.
                None => continue,
            },
            _ => attempt.at,
        };
        timeline.push((at, 1, attempts.len(), Item::Attempt(attempts.len())));
        attempts.push(attempt);
    }

    let keys = store.result_keys().await?;
    let result_uuids = result_uuids(&keys)?;
    let mut results = Vec::new();
    let mut results_of: HashMap<usize, usize> = HashMap::new();
    for key in keys {
        let uuid = result_uuids[&key.id];
        let Some(&observation) = observation_uuid.get(&key.observation_id) else {
            continue;
        };
        if held_results.contains(&uuid) {
            already_there.results += 1;
        } else if held_observations.contains(&observation) {
            // Added after its observation was sent; the results of an observation still to
            // be sent go with it.
            timeline.push((
                key.computed_at,
                2,
                results.len(),
                Item::Result(results.len()),
            ));
            results.push(PendingResult {
                key,
                uuid,
                observation_uuid: observation,
            });
        } else if let Some((_, i)) = sending.get(&observation) {
            *results_of.entry(*i).or_default() += 1;
        }
    }
    timeline.sort_by_key(|t| (t.0, t.1, t.2));
    Ok(Backlog {
        observations,
        attempts,
        results,
        order: timeline.into_iter().map(|t| t.3).collect(),
        result_uuids,
        results_of,
        running,
        already_there,
    })
}

/// Reads what the items of one batch hold from the station's database.
async fn load_batch(
    store: &Store,
    station: &str,
    backlog: &Backlog,
    items: &[Item],
) -> Result<Loaded> {
    let ids: Vec<i64> = items
        .iter()
        .filter_map(|item| match item {
            Item::Observation(i) => Some(backlog.observations[*i].id),
            _ => None,
        })
        .collect();
    // The batch's observations, each table of the station's database read once for all.
    let mut records = store.observations_whole(&ids).await?.into_iter();
    let mut observations = Vec::new();
    let mut results = Vec::new();
    for item in items {
        match *item {
            Item::Observation(i) => {
                let key = &backlog.observations[i];
                let record = records
                    .next()
                    .filter(|r| r.summary.id == key.id)
                    .ok_or_else(|| {
                        CentralError::Corrupt(format!("observation {} vanished", key.uuid))
                    })?;
                if record.summary.station != station {
                    return Err(CentralError::ForeignObservation {
                        uuid: key.uuid.clone(),
                        found: record.summary.station,
                        expected: station.to_string(),
                    });
                }
                observations.push(CentralObservation::from_station(
                    key,
                    &record,
                    &backlog.result_uuids,
                )?);
            }
            Item::Result(i) => {
                let pending = &backlog.results[i];
                // The set's results in the station's order, for this one's place among them.
                let (seq, stored) = store
                    .results_for_set(pending.key.set_id)
                    .await?
                    .into_iter()
                    .enumerate()
                    .find(|(_, r)| r.id == pending.key.id)
                    .ok_or_else(|| {
                        CentralError::Corrupt(format!("result {} vanished", pending.uuid))
                    })?;
                results.push(LateResult {
                    observation_uuid: pending.observation_uuid,
                    set_index: pending.key.set_index,
                    result: CentralResult {
                        uuid: pending.uuid,
                        station_row: pending.key.id,
                        seq: seq as u32,
                        result: stored.result,
                    },
                });
            }
            Item::Attempt(_) => {}
        }
    }
    Ok((observations, results))
}

/// Sends the central store everything of the station's database `store` that it does not
/// hold yet, oldest first, at most `batch_size` items (observations with all they hold,
/// attempts, later results) per transaction. `central` must be logged in as the role
/// registered for `station`. Whatever happens, the central store holds whole batches: a sync
/// that fails leaves the rest for the next one.
///
/// While one batch is on its way to the server, the next is read from the station's database;
/// batches are still committed one after the other, in order.
pub async fn sync(
    store: &Store,
    central: &Central,
    station: &str,
    batch_size: u32,
) -> std::result::Result<SyncReport, SyncError> {
    let mut report = SyncReport::default();
    let fail = |report: SyncReport, error: CentralError| SyncError { report, error };
    let purpose = match store.holdings().await {
        Ok(Holdings::Nothing) => None,
        Ok(Holdings::Station { .. }) => Some(Purpose::Station),
        Ok(Holdings::Simulation { .. }) => Some(Purpose::Simulation),
        Err(e) => return Err(fail(report, e.into())),
    };
    if let Err(e) = central.check_station(station, purpose).await {
        return Err(fail(report, e));
    }
    let backlog = match backlog(store, central, station).await {
        Ok(b) => b,
        Err(e) => return Err(fail(report, e)),
    };
    report.already_there = backlog.already_there;
    report.running = backlog.running;
    report.backlog = backlog.count(&backlog.order);
    let mut chunks = backlog.order.chunks(batch_size.max(1) as usize);
    let mut next = load_next(store, station, &backlog, chunks.next()).await;
    while let Some((items, loaded)) = next.take() {
        let batch = match loaded {
            Ok(batch) => batch,
            Err(e) => return Err(fail(report, e)),
        };
        let (sent, following) = tokio::join!(
            send_batch(central, station, &backlog, items, batch),
            load_next(store, station, &backlog, chunks.next())
        );
        match sent {
            Ok(outcome) => report.add_batch(backlog.count(items), &outcome),
            Err(e) => return Err(fail(report, e)),
        }
        next = following;
    }
    Ok(report)
}

impl SyncReport {
    /// Counts a committed batch that held `batch` and brought `outcome`.
    fn add_batch(&mut self, batch: Counts, outcome: &crate::write::BatchOutcome) {
        self.batches += 1;
        self.backlog.observations -= batch.observations;
        self.backlog.attempts -= batch.attempts;
        self.backlog.results -= batch.results;
        self.sent.observations += outcome.observations_new;
        self.sent.attempts += outcome.attempts_new;
        self.sent.results += outcome.results_new;
        self.already_there.observations += outcome.observations_held;
        self.already_there.attempts += outcome.attempts_held;
        self.already_there.results += outcome.results_held;
    }
}

/// What one batch holds, read from the station's database.
type Loaded = (Vec<CentralObservation>, Vec<LateResult>);

/// Reads the batch `items` (none when the backlog is through), keeping its items beside it.
async fn load_next<'a>(
    store: &Store,
    station: &str,
    backlog: &Backlog,
    items: Option<&'a [Item]>,
) -> Option<(&'a [Item], Result<Loaded>)> {
    let items = items?;
    Some((items, load_batch(store, station, backlog, items).await))
}

async fn send_batch(
    central: &Central,
    station: &str,
    backlog: &Backlog,
    items: &[Item],
    (observations, results): Loaded,
) -> Result<crate::write::BatchOutcome> {
    let attempts: Vec<&CentralAttempt> = items
        .iter()
        .filter_map(|item| match item {
            Item::Attempt(i) => Some(&backlog.attempts[*i]),
            _ => None,
        })
        .collect();
    let mut tx = central.pool.begin().await.ctx("starting a batch")?;
    let outcome = insert_batch(
        &mut tx,
        station,
        &observations.iter().collect::<Vec<_>>(),
        &attempts,
        &results.iter().collect::<Vec<_>>(),
    )
    .await?;
    tx.commit().await.ctx("committing a batch")?;
    Ok(outcome)
}
