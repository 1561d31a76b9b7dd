//! The network's status: every station with its last observation, the baselines of its
//! latest result, the quality flags of its recent sets, and whether it has gone silent.

use diflux_store::{Baselines, Severity, Status};
use jiff::{SignedDuration, Timestamp};
use sqlx::postgres::PgRow;

use crate::Central;
use crate::error::{Ctx, Result};
use crate::instant::Instant;
use crate::read::{baselines_from_row, col, opt_ts, text_enum};

/// How long a station may go without an observation reaching the central store before
/// `network status` calls it silent, when not told otherwise: two nights missed.
pub const DEFAULT_SILENT_AFTER: SignedDuration = SignedDuration::from_hours(48);

/// How far back `network status` counts quality flags, when not told otherwise.
pub const DEFAULT_FLAG_WINDOW: SignedDuration = SignedDuration::from_hours(7 * 24);

/// The method whose results the status shows (the one exports use).
const STATUS_METHOD: &str = diflux_reports::data::EXPORT_METHOD;

/// What the network status is computed for: the moment, and the two spans it measures from
/// it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusOptions {
    /// The moment the ages and windows are measured from (now, outside tests).
    pub now: Timestamp,
    /// A station whose last observation started longer ago than this (or that has none) is
    /// silent: its instrument, its daemon or its link has stopped.
    pub silent_after: SignedDuration,
    /// The span before `now` whose flagged sets are counted.
    pub flag_window: SignedDuration,
}

impl StatusOptions {
    /// Returns the options for `now` with the default spans.
    pub fn at(now: Timestamp) -> StatusOptions {
        StatusOptions {
            now,
            silent_after: DEFAULT_SILENT_AFTER,
            flag_window: DEFAULT_FLAG_WINDOW,
        }
    }
}

/// The last observation of a station that reached the central store.
#[derive(Debug, Clone, PartialEq)]
pub struct LastObservation {
    /// When it started.
    pub started_at: Timestamp,
    /// How it ended.
    pub status: Status,
    /// Why it failed or was aborted.
    pub reason: Option<String>,
}

/// The latest result of a station (of the method exports use).
#[derive(Debug, Clone, PartialEq)]
pub struct LastBaselines {
    /// The result's reference time.
    pub reference_time: Timestamp,
    /// Its baselines.
    pub baselines: Baselines,
    /// Its baseline of F, nT, when a scalar reading was made.
    pub baseline_f_nt: Option<f64>,
}

/// How many of a station's sets in the flag window carry one quality flag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FlagCount {
    /// The flag's code.
    pub code: String,
    /// Its severity.
    pub severity: Severity,
    /// Sets carrying it.
    pub sets: i64,
}

/// One station of the network as the central store sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct StationStatus {
    /// The IAGA code.
    pub code: String,
    /// The name it was registered with.
    pub name: Option<String>,
    /// Whether it is registered for simulations.
    pub simulated: bool,
    /// Its last observation, if any reached the store.
    pub last_observation: Option<LastObservation>,
    /// The time from the last observation's start to the status's moment.
    pub age: Option<SignedDuration>,
    /// Its latest result's baselines.
    pub last_baselines: Option<LastBaselines>,
    /// Sets of the flag window by quality flag, the bad ones first.
    pub flags: Vec<FlagCount>,
    /// Whether it has gone silent (see [`StatusOptions::silent_after`]).
    pub silent: bool,
}

fn baselines_of(r: &PgRow) -> Result<Option<LastBaselines>> {
    let Some(reference_time) = opt_ts(r, "reference_time")? else {
        return Ok(None);
    };
    let baselines = baselines_from_row(r)?;
    Ok(Some(LastBaselines {
        reference_time,
        baselines,
        baseline_f_nt: col(r, "baseline_f_nt")?,
    }))
}

impl Central {
    /// Returns every registered station's status, in the order of their codes. Each
    /// station's rows are reached through its indexes (last observation, last result, the
    /// window's results), so the time grows with the number of stations, not their history.
    pub async fn network_status(&self, options: &StatusOptions) -> Result<Vec<StationStatus>> {
        let rows = sqlx::query(
            "SELECT s.code, s.name, s.simulated, o.started_at, o.status, o.reason, r.reference_time, \
             r.orientation, r.baseline_h_nt, r.baseline_d_rad, r.baseline_x_nt, \
             r.baseline_y_nt, r.baseline_z_nt, r.baseline_f_nt \
             FROM stations s \
             LEFT JOIN LATERAL (SELECT started_at, status, reason FROM observations \
                 WHERE station = s.code ORDER BY started_at DESC LIMIT 1) o ON true \
             LEFT JOIN LATERAL (SELECT * FROM results \
                 WHERE station = s.code AND method = $1 \
                 ORDER BY reference_time DESC, seq DESC LIMIT 1) r ON true \
             ORDER BY s.code",
        )
        .bind(STATUS_METHOD)
        .fetch_all(self.pool())
        .await
        .ctx("reading the stations' last observations")?;
        let since = options.now - options.flag_window;
        let flag_rows = sqlx::query(
            // Per station through LATERAL, so that each reaches its week through the index
            // on (station, reference_time) rather than a scan of every station's results.
            "SELECT s.code AS station, w.code, w.severity, w.sets FROM stations s \
             CROSS JOIN LATERAL (SELECT f.code, f.severity, \
                 count(DISTINCT (r.observation_uuid, r.set_index)) AS sets \
                 FROM results r JOIN quality_flags f \
                     ON f.station = r.station AND f.result_uuid = r.uuid \
                 WHERE r.station = s.code AND r.reference_time >= $1 \
                     AND r.reference_time <= $2 AND r.method = $3 \
                 GROUP BY f.code, f.severity) w \
             ORDER BY s.code, w.severity, w.code",
        )
        .bind(Instant(since))
        .bind(Instant(options.now))
        .bind(STATUS_METHOD)
        .fetch_all(self.pool())
        .await
        .ctx("counting the stations' quality flags")?;
        let mut out = Vec::with_capacity(rows.len());
        for r in &rows {
            let code: String = col(r, "code")?;
            let last_observation = match opt_ts(r, "started_at")? {
                Some(started_at) => Some(LastObservation {
                    started_at,
                    status: text_enum(r, "status", Status::parse)?,
                    reason: col(r, "reason")?,
                }),
                None => None,
            };
            let age = last_observation
                .as_ref()
                .map(|o| options.now.duration_since(o.started_at));
            let mut flags = Vec::new();
            for f in flag_rows.iter() {
                if col::<&str>(f, "station")? == code {
                    flags.push(FlagCount {
                        code: col(f, "code")?,
                        severity: text_enum(f, "severity", Severity::parse)?,
                        sets: col(f, "sets")?,
                    });
                }
            }
            // Bad before warning, then by code.
            flags.sort_by(|a, b| {
                (a.severity != Severity::Bad, &a.code).cmp(&(b.severity != Severity::Bad, &b.code))
            });
            out.push(StationStatus {
                name: col(r, "name")?,
                simulated: col(r, "simulated")?,
                silent: age.is_none_or(|age| age > options.silent_after),
                last_observation,
                age,
                last_baselines: baselines_of(r)?,
                flags,
                code,
            });
        }
        Ok(out)
    }
}
