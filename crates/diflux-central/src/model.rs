//! What the central store holds of a station, in the station store's own types: built from
//! the station's database to be sent, and read back from the central store, so that the two
//! compare with `==`.

use std::collections::HashMap;

use diflux_store::{
    AttemptKey, ObservationKey, ObservationRecord, ObservationSummary, Outcome, Plan, Reading,
    ResultKey, SetResult,
};
use jiff::Timestamp;
use uuid::Uuid;

use crate::CentralError;
use crate::error::Result;

/// One observation of a station, with its plan, sets, readings and every result.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralObservation {
    /// The observation's stable id.
    pub uuid: Uuid,
    /// The instrument that made it (`automatic`, `manual`).
    pub instrument: String,
    /// Its row as the station stored it (complete, aborted or failed: a running observation
    /// is not sent). Its `id` is the row number in the station's database: shown in exports,
    /// so that the station's files and the centre's name the same rows; never a key here.
    pub summary: ObservationSummary,
    /// The whole configuration text it ran with.
    pub config_text: String,
    /// Its plan (complete observations only).
    pub plan: Option<Plan>,
    /// Its sets, in order.
    pub sets: Vec<CentralSet>,
}

/// One set with its raw readings and every result computed for it.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralSet {
    /// Index of the set within its observation.
    pub set_index: u32,
    /// Its row number in the station's database: shown in exports, so that the station's
    /// files and the centre's name the same rows; never a key here.
    pub station_row: i64,
    /// First reading's start.
    pub started_at: Timestamp,
    /// Last reading's end.
    pub ended_at: Timestamp,
    /// The raw readings, in order.
    pub readings: Vec<Reading>,
    /// Every result, in the order the station stored them.
    pub results: Vec<CentralResult>,
}

/// One result with its stable id.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralResult {
    /// The result's stable id.
    pub uuid: Uuid,
    /// Its row number in the station's database: shown in exports, so that the station's
    /// files and the centre's name the same rows; never a key here.
    pub station_row: i64,
    /// Its place among the results of its set in the order the station stored them (0 the
    /// first); the last is the set's current result.
    pub seq: u32,
    /// The result and its quality flags.
    pub result: SetResult,
}

/// A result added to a set after its observation was sent (a reprocess at the station).
#[derive(Debug, Clone, PartialEq)]
pub struct LateResult {
    /// The observation of its set.
    pub observation_uuid: Uuid,
    /// Its set's index.
    pub set_index: u32,
    /// The result.
    pub result: CentralResult,
}

/// An attempt that produced no complete observation.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralAttempt {
    /// The attempt's stable id.
    pub uuid: Uuid,
    /// The observation it started, if any.
    pub observation_uuid: Option<Uuid>,
    /// The scheduled run it was for.
    pub scheduled_at: Option<Timestamp>,
    /// When it happened.
    pub at: Timestamp,
    /// What came of it.
    pub outcome: Outcome,
    /// Where it stopped.
    pub stage: String,
    /// Why.
    pub reason: String,
}

/// Parses a UUID the station's database holds.
pub(crate) fn parse_uuid(text: &str) -> Result<Uuid> {
    Uuid::parse_str(text)
        .map_err(|e| CentralError::Corrupt(format!("uuid {text:?} of the station database: {e}")))
}

impl CentralObservation {
    /// The observation `record` of the station database as the central store holds it: its
    /// key gives its stable id and instrument, `result_uuids` (by result row number) its
    /// results' ids. A result missing from `result_uuids` is left out: it was added after
    /// the ids were listed, and a later sync sends it as a [`LateResult`].
    pub fn from_station(
        key: &ObservationKey,
        record: &ObservationRecord,
        result_uuids: &HashMap<i64, Uuid>,
    ) -> Result<CentralObservation> {
        let sets = record
            .sets
            .iter()
            .map(|set| {
                let results = set
                    .results
                    .iter()
                    .enumerate()
                    .filter_map(|(seq, r)| {
                        result_uuids.get(&r.id).map(|uuid| CentralResult {
                            uuid: *uuid,
                            station_row: r.id,
                            seq: seq as u32,
                            result: r.result.clone(),
                        })
                    })
                    .collect();
                Ok(CentralSet {
                    set_index: set.set_index,
                    station_row: set.id,
                    started_at: set.started_at,
                    ended_at: set.ended_at,
                    readings: set.readings.clone(),
                    results,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(CentralObservation {
            uuid: parse_uuid(&key.uuid)?,
            instrument: key.instrument.clone(),
            summary: record.summary.clone(),
            config_text: record.config_text.clone(),
            plan: record.plan.clone(),
            sets,
        })
    }
}

impl CentralAttempt {
    /// The attempt `key` of the station database as the central store holds it.
    pub fn from_station(key: &AttemptKey) -> Result<CentralAttempt> {
        let a = &key.attempt;
        Ok(CentralAttempt {
            uuid: parse_uuid(&key.uuid)?,
            observation_uuid: key
                .observation_uuid
                .as_deref()
                .map(parse_uuid)
                .transpose()?,
            scheduled_at: a.scheduled_at,
            at: a.at,
            outcome: a.outcome,
            stage: a.stage.clone(),
            reason: a.reason.clone(),
        })
    }
}

/// The result uuids of the station database by result row number.
pub(crate) fn result_uuids(keys: &[ResultKey]) -> Result<HashMap<i64, Uuid>> {
    keys.iter()
        .map(|k| Ok((k.id, parse_uuid(&k.uuid)?)))
        .collect()
}
