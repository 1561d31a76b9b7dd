//! The journal: what the database could not take is kept, never dropped.
//!
//! A finished observation, the end of a failed one, or an attempt is written with
//! [`Store::save`]: in one immediate transaction, tried again with backoff while the failure
//! may pass (the database locked by another program, a full disk, an I/O error). If it still
//! cannot be written, it is kept as a file of the journal directory beside the database
//! (written whole to a temporary file, synced, renamed into place), or, when not even that
//! can be written, in the process's memory; [`Store::replay`] stores the kept writes at the
//! next chance, oldest first, and removes each once it is in the database.
//!
//! Every write is idempotent, so a write that reached the database before its process died
//! is not stored twice: a finished observation already complete, an end already recorded or
//! an identical attempt is taken as stored. A kept observation that recovery meanwhile marked
//! aborted ("found running at start-up") is completed after all, and recovery's attempt
//! record of it removed.

use std::collections::HashMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use jiff::Timestamp;
use serde::{Deserialize, Serialize};
use sqlx::{Sqlite, Transaction};

use crate::error::{Ctx, Result, sidecar};
use crate::rows::{col, format_ts, parse_enum};
use crate::{
    Attempt, CompletedObservation, NewObservation, ObservationId, Outcome, RECOVERED_REASON,
    Status, Store, StoreError,
};

/// How a write that may yet pass is tried again: `attempts` tries in all, the waits between
/// them doubling from `first_delay` up to `max_delay`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// How many times the write is tried, the first included.
    pub attempts: u32,
    /// The wait after the first failure.
    pub first_delay: Duration,
    /// The longest wait.
    pub max_delay: Duration,
}

impl Default for Backoff {
    /// Six tries over about 16 s of waits (0.5, 1, 2, 4, 8 s), besides each try's own wait
    /// for a lock (the busy timeout).
    fn default() -> Self {
        Self {
            attempts: 6,
            first_delay: Duration::from_millis(500),
            max_delay: Duration::from_secs(8),
        }
    }
}

impl Backoff {
    /// Returns the waits between the tries, in order.
    pub fn delays(&self) -> impl Iterator<Item = Duration> + use<> {
        let (first, max) = (self.first_delay, self.max_delay);
        (0..self.attempts.saturating_sub(1))
            .map(move |k| first.saturating_mul(1 << k.min(20)).min(max))
    }
}

/// The reason recorded with a write kept in the journal before it is tried: it may be in the
/// database already, and storing it again changes nothing.
pub const WRITTEN_AHEAD: &str = "written ahead of the database (not known to be stored)";

/// One write to the database that must not be lost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Entry {
    /// A finished observation: everything it measured, and the row it began as.
    Finished {
        /// The id it began as.
        id: ObservationId,
        /// The row it began as (to recognise it, or to record it anew in a database that
        /// lost it).
        observation: NewObservation,
        /// Its plan, readings and results.
        completed: CompletedObservation,
    },
    /// The end of a begun observation that failed or was stopped.
    Ended {
        /// The id it began as.
        id: ObservationId,
        /// The row it began as.
        observation: NewObservation,
        /// When it ended.
        at: Timestamp,
        /// Failed or aborted.
        outcome: Outcome,
        /// The stage it ended at.
        stage: String,
        /// Why.
        reason: String,
    },
    /// An attempt that started no observation, or that adds to one.
    Attempt {
        /// The attempt.
        attempt: Attempt,
    },
}

impl Entry {
    /// Describes the write in a few words, for logs and `status`.
    pub fn describe(&self) -> String {
        match self {
            Entry::Finished {
                id,
                observation,
                completed,
            } => format!(
                "observation {id} of {} started {}, finished with {} set(s)",
                observation.station,
                observation.started_at,
                completed.sets.len()
            ),
            Entry::Ended {
                id,
                observation,
                outcome,
                stage,
                ..
            } => format!(
                "the end of observation {id} started {} ({outcome} at {stage})",
                observation.started_at
            ),
            Entry::Attempt { attempt } => format!(
                "an attempt at {} ({} at {})",
                attempt.at, attempt.outcome, attempt.stage
            ),
        }
    }

    fn slug(&self) -> String {
        match self {
            Entry::Finished { id, .. } => format!("finished-{id}"),
            Entry::Ended { id, .. } => format!("ended-{id}"),
            Entry::Attempt { .. } => "attempt".into(),
        }
    }
}

/// How a write reached the database.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Applied {
    /// It was stored now; for an observation, under this id (another than it began as if
    /// the database had lost its row).
    Stored(Option<ObservationId>),
    /// It was in the database already.
    AlreadyStored,
}

/// Where [`Store::save`] put a write.
#[derive(Debug)]
pub enum Saved {
    /// In the database.
    Stored(Applied),
    /// In the journal file `file`, because the database refused it with `error`.
    Kept {
        /// The journal file.
        file: PathBuf,
        /// The database's last refusal.
        error: StoreError,
    },
    /// In this process's memory only: the database refused it with `error` and the journal
    /// could not be written either (`journal_error`). [`Store::replay`] tries both again.
    Held {
        /// The database's last refusal.
        error: StoreError,
        /// Why the journal file could not be written.
        journal_error: std::io::Error,
    },
}

/// A write waiting in the journal.
#[derive(Debug)]
pub struct Kept {
    /// Its journal file; `None` when it is only in this process's memory.
    pub file: Option<PathBuf>,
    /// When it was kept.
    pub kept_at: Timestamp,
    /// Why the database did not take it.
    pub error: String,
    /// The write, or why its file cannot be read.
    pub entry: std::result::Result<Entry, String>,
}

impl Kept {
    /// Describes the kept write and why it waits, for logs and `status`.
    pub fn describe(&self) -> String {
        let what = match &self.entry {
            Ok(e) => e.describe(),
            Err(why) => format!("an unreadable journal entry ({why})"),
        };
        let place = match &self.file {
            Some(f) => f.display().to_string(),
            None => "memory only".into(),
        };
        format!("{what}, kept {} in {place}: {}", self.kept_at, self.error)
    }
}

/// What [`Store::replay`] did.
#[derive(Debug, Default)]
pub struct Replayed {
    /// The writes it stored, described.
    pub stored: Vec<String>,
    /// The writes still waiting, described with their last error.
    pub waiting: Vec<String>,
}

/// The text a journal file holds.
#[derive(Serialize, Deserialize)]
struct JournalFile {
    format: String,
    kept_at: Timestamp,
    error: String,
    entry: Entry,
}

const FORMAT: &str = "difluxd journal 1";

/// The journal of a database: a directory beside it, `DATABASE.journal/`, one file per kept
/// write, and what this process could not even write there.
#[derive(Debug)]
pub struct Journal {
    dir: PathBuf,
    held: Mutex<Vec<(Timestamp, String, Entry)>>,
    seq: AtomicU64,
}

impl Journal {
    /// Returns the journal of the database at `database` (nothing is created until a write
    /// is kept).
    pub fn beside(database: &Path) -> Journal {
        Journal {
            dir: sidecar(database, ".journal"),
            held: Mutex::new(Vec::new()),
            seq: AtomicU64::new(0),
        }
    }

    /// Returns the journal's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Keeps `entry`, which the database refused with `error`, in a new journal file and
    /// returns its path; when the file cannot be written the entry is held in memory and the
    /// error returned.
    pub fn keep(&self, entry: &Entry, error: &str) -> std::io::Result<PathBuf> {
        let kept_at = Timestamp::now();
        self.write_file(kept_at, error, entry).inspect_err(|_| {
            self.held_entries()
                .push((kept_at, error.to_string(), entry.clone()));
        })
    }

    fn held_entries(&self) -> std::sync::MutexGuard<'_, Vec<(Timestamp, String, Entry)>> {
        self.held.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn write_file(
        &self,
        kept_at: Timestamp,
        error: &str,
        entry: &Entry,
    ) -> std::io::Result<PathBuf> {
        create_private_dir(&self.dir)?;
        let name = format!(
            "{}-{}-{}-{}.json",
            kept_at.strftime("%Y%m%dT%H%M%S%.6fZ"),
            std::process::id(),
            self.seq.fetch_add(1, Ordering::Relaxed),
            entry.slug()
        );
        let text = serde_json::to_vec_pretty(&JournalFile {
            format: FORMAT.into(),
            kept_at,
            error: error.to_string(),
            entry: entry.clone(),
        })
        .map_err(std::io::Error::other)?;
        let path = self.dir.join(&name);
        let tmp = self.dir.join(format!(".{name}.tmp"));
        let written = (|| {
            let mut f = File::create(&tmp)?;
            f.write_all(&text)?;
            f.sync_all()?;
            std::fs::rename(&tmp, &path)?;
            // The rename is durable once the directory is synced.
            File::open(&self.dir)?.sync_all()
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written.map(|()| path)
    }

    /// Returns every waiting write, oldest first: the journal's files, then what this
    /// process holds in memory.
    pub fn pending(&self) -> std::io::Result<Vec<Kept>> {
        let mut out = Vec::new();
        match std::fs::read_dir(&self.dir) {
            Ok(entries) => {
                let mut files: Vec<PathBuf> = entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| {
                        p.extension().is_some_and(|x| x == "json")
                            && !p
                                .file_name()
                                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
                    })
                    .collect();
                files.sort();
                out.extend(files.into_iter().map(read_kept));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        out.extend(
            self.held_entries()
                .iter()
                .map(|(kept_at, error, entry)| Kept {
                    file: None,
                    kept_at: *kept_at,
                    error: error.clone(),
                    entry: Ok(entry.clone()),
                }),
        );
        Ok(out)
    }

    /// Returns whether any write waits, in a file or in memory.
    pub fn has_pending(&self) -> bool {
        !self.held_entries().is_empty()
            || std::fs::read_dir(&self.dir).is_ok_and(|mut d| {
                d.any(|e| {
                    e.is_ok_and(|e| {
                        let name = e.file_name();
                        let name = name.to_string_lossy();
                        name.ends_with(".json") && !name.starts_with('.')
                    })
                })
            })
    }

    /// Moves what is held in memory into journal files, as far as they can be written now.
    fn flush_held(&self) {
        let held = std::mem::take(&mut *self.held_entries());
        let mut left = Vec::new();
        for (kept_at, error, entry) in held {
            if self.write_file(kept_at, &error, &entry).is_err() {
                left.push((kept_at, error, entry));
            }
        }
        self.held_entries().extend(left);
    }

    /// Forgets a write that is now in the database.
    /// Removes the copy of a write kept before it was stored, now that it is; a copy that
    /// cannot be removed is stored again, harmlessly, at the next replay.
    fn remove_ahead(&self, file: Option<&Path>) {
        if let Some(file) = file {
            let _ = std::fs::remove_file(file);
        }
    }

    fn forget(&self, kept: &Kept) -> std::io::Result<()> {
        match &kept.file {
            Some(file) => {
                // A copy written ahead may have been removed by the write that stored it.
                match std::fs::remove_file(file) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
                    _ => {}
                }
                File::open(&self.dir)?.sync_all()
            }
            None => {
                if let Ok(entry) = &kept.entry {
                    self.held_entries()
                        .retain(|(t, _, e)| !(*t == kept.kept_at && e == entry));
                }
                Ok(())
            }
        }
    }
}

fn read_kept(file: PathBuf) -> Kept {
    let parsed = std::fs::read(&file)
        .map_err(|e| e.to_string())
        .and_then(|bytes| serde_json::from_slice::<JournalFile>(&bytes).map_err(|e| e.to_string()))
        .and_then(|j| {
            if j.format == FORMAT {
                Ok(j)
            } else {
                Err(format!(
                    "format {:?}, this difluxd reads {FORMAT:?}",
                    j.format
                ))
            }
        });
    match parsed {
        Ok(j) => Kept {
            file: Some(file),
            kept_at: j.kept_at,
            error: j.error,
            entry: Ok(j.entry),
        },
        Err(why) => Kept {
            file: Some(file),
            kept_at: Timestamp::UNIX_EPOCH,
            error: String::new(),
            entry: Err(why),
        },
    }
}

fn create_private_dir(dir: &Path) -> std::io::Result<()> {
    let mut builder = std::fs::DirBuilder::new();
    builder.recursive(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        // Readable by the database's group, like the database itself.
        builder.mode(0o750);
    }
    builder.create(dir)
}

/// The row a kept write refers to, as the database has it now.
enum Row {
    /// The same observation (same start and station), in this state.
    Same(Status),
    /// The same observation, marked aborted by recovery, without readings.
    Recovered,
    /// No such row, or another observation under that id.
    Missing,
}

impl Store {
    /// Writes `entry` to the database, trying again as the store's [`Backoff`] says while
    /// the failure may pass; if it still cannot be written, keeps it in `journal`. Never
    /// loses it: the result says where it is.
    pub async fn save(&self, entry: Entry) -> Saved {
        let journal = &self.journal;
        // Written ahead: a process killed while the database keeps it waiting (another
        // program's lock, a full disk, the backoff between tries) finds the write in the
        // journal at its next start, and storing it again is harmless (`apply` recognises
        // what is already stored). Where the journal cannot be written the write is tried
        // all the same.
        let ahead = journal
            .write_file(Timestamp::now(), WRITTEN_AHEAD, &entry)
            .ok();
        let mut delays = self.options.retry.delays();
        let error = loop {
            match self.apply(&entry, &HashMap::new()).await {
                Ok(applied) => {
                    journal.remove_ahead(ahead.as_deref());
                    return Saved::Stored(applied);
                }
                Err(e) if e.is_transient() => match delays.next() {
                    Some(wait) => tokio::time::sleep(wait).await,
                    None => break e,
                },
                Err(e) => break e,
            }
        };
        // Kept anew with the reason it waits, before the copy written ahead goes.
        let kept = journal.keep(&entry, &error.to_string());
        if kept.is_ok() {
            journal.remove_ahead(ahead.as_deref());
        }
        match kept {
            Ok(file) => Saved::Kept { file, error },
            Err(journal_error) => Saved::Held {
                error,
                journal_error,
            },
        }
    }

    /// Stores the journal's waiting writes, oldest first, each tried once, and removes each
    /// that reached the database. Stops at a failure that may pass (the database is still
    /// unavailable); a write the database refuses for good stays in the journal, reported.
    pub async fn replay(&self) -> std::io::Result<Replayed> {
        let journal = &self.journal;
        journal.flush_held();
        let mut done = Replayed::default();
        // Observations that had to be recorded anew, so that later writes name their new id.
        let mut renamed = HashMap::new();
        let mut pending = journal.pending()?.into_iter();
        for kept in pending.by_ref() {
            let entry = match &kept.entry {
                Ok(e) => e,
                Err(_) => {
                    done.waiting.push(kept.describe());
                    continue;
                }
            };
            match self.apply(entry, &renamed).await {
                Ok(applied) => {
                    if let (Applied::Stored(Some(new)), Some(old)) = (applied, entry_id(entry))
                        && new != old
                    {
                        renamed.insert(old, new);
                    }
                    journal.forget(&kept)?;
                    done.stored.push(entry.describe());
                }
                Err(e) => {
                    done.waiting.push(format!("{}: {e}", entry.describe()));
                    if e.is_transient() {
                        break;
                    }
                }
            }
        }
        done.waiting.extend(pending.map(|k| k.describe()));
        Ok(done)
    }

    /// Writes `entry` once, in one immediate transaction, unless it is in the database
    /// already. `renamed` maps observation ids to the ids they were recorded anew under.
    pub async fn apply(
        &self,
        entry: &Entry,
        renamed: &HashMap<ObservationId, ObservationId>,
    ) -> Result<Applied> {
        let mut tx = self.write_tx("starting to store a kept write").await?;
        let applied = match entry {
            Entry::Finished {
                id,
                observation,
                completed,
            } => {
                let id = renamed.get(id).copied().unwrap_or(*id);
                let target = match Self::row(&mut tx, id, observation).await? {
                    Row::Same(Status::Running) => Some(id),
                    Row::Same(Status::Complete) => None,
                    Row::Same(status) => return Err(StoreError::NotRunning { id, status }),
                    Row::Recovered => {
                        Self::undo_recovery(&mut tx, id).await?;
                        Some(id)
                    }
                    Row::Missing => {
                        let new = self
                            .insert_finished(&mut tx, observation, completed)
                            .await?;
                        tx.commit().await.ctx("committing a kept write")?;
                        return Ok(Applied::Stored(Some(new)));
                    }
                };
                match target {
                    Some(target) => {
                        self.write_completed(&mut tx, target, completed).await?;
                        Applied::Stored(Some(target))
                    }
                    None => Applied::AlreadyStored,
                }
            }
            Entry::Ended {
                id,
                observation,
                at,
                outcome,
                stage,
                reason,
            } => {
                let id = renamed.get(id).copied().unwrap_or(*id);
                let target = match Self::row(&mut tx, id, observation).await? {
                    Row::Same(Status::Running) => Some(id),
                    Row::Same(Status::Complete) => {
                        return Err(StoreError::NotRunning {
                            id,
                            status: Status::Complete,
                        });
                    }
                    Row::Same(_) => None,
                    Row::Recovered => {
                        Self::undo_recovery(&mut tx, id).await?;
                        Some(id)
                    }
                    Row::Missing => Some(Self::insert_ended(&mut tx, observation).await?),
                };
                match target {
                    Some(target) => {
                        Self::write_end(&mut tx, target, *at, *outcome, stage, reason).await?;
                        Applied::Stored(Some(target))
                    }
                    None => Applied::AlreadyStored,
                }
            }
            Entry::Attempt { attempt } => {
                let mut attempt = attempt.clone();
                if let Some(new) = attempt.observation_id.and_then(|id| renamed.get(&id)) {
                    attempt.observation_id = Some(*new);
                }
                if Self::has_attempt(&mut tx, &attempt).await? {
                    Applied::AlreadyStored
                } else {
                    Self::insert_attempt(&mut tx, &attempt).await?;
                    Applied::Stored(None)
                }
            }
        };
        tx.commit().await.ctx("committing a kept write")?;
        Ok(applied)
    }

    /// Returns what the database holds as observation `id`, compared with the row `began`.
    async fn row(
        tx: &mut Transaction<'_, Sqlite>,
        id: ObservationId,
        began: &NewObservation,
    ) -> Result<Row> {
        let Some(r) = sqlx::query(
            "SELECT status, reason, started_at, station, \
             (SELECT count(*) FROM sets WHERE observation_id = o.id) AS sets \
             FROM observations o WHERE id = ?",
        )
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .ctx("finding a kept write's observation")?
        else {
            return Ok(Row::Missing);
        };
        let started: &str = col(&r, "started_at")?;
        let station: &str = col(&r, "station")?;
        if started != format_ts(began.started_at) || station != began.station {
            return Ok(Row::Missing);
        }
        let status = parse_enum("status", col::<&str>(&r, "status")?, Status::parse)?;
        let reason: Option<&str> = col(&r, "reason")?;
        let sets: i64 = col(&r, "sets")?;
        Ok(
            if status == Status::Aborted && reason == Some(RECOVERED_REASON) && sets == 0 {
                Row::Recovered
            } else {
                Row::Same(status)
            },
        )
    }

    /// Puts an observation that recovery marked aborted back to `running`, and removes
    /// recovery's attempt record of it: its end was kept in the journal after all.
    async fn undo_recovery(tx: &mut Transaction<'_, Sqlite>, id: ObservationId) -> Result<()> {
        sqlx::query(
            "DELETE FROM attempts WHERE observation_id = ? AND outcome = 'aborted' \
             AND reason = ?",
        )
        .bind(id)
        .bind(RECOVERED_REASON)
        .execute(&mut **tx)
        .await
        .ctx("removing recovery's record of a kept observation")?;
        sqlx::query(
            "UPDATE observations SET status = 'running', reason = NULL, ended_at = NULL \
             WHERE id = ?",
        )
        .bind(id)
        .execute(&mut **tx)
        .await
        .ctx("reopening a kept observation")?;
        Ok(())
    }

    /// Inserts the row of a begun observation whose end is about to be written, for a
    /// database that lost it. It is inserted aborted, not `running`, so that it cannot clash
    /// with an observation that is running; [`Store::write_end`] then gives it its state.
    async fn insert_ended(
        tx: &mut Transaction<'_, Sqlite>,
        began: &NewObservation,
    ) -> Result<ObservationId> {
        let context = "recording a kept observation anew";
        Self::insert_begun(tx, began, Status::Aborted, context).await
    }

    async fn has_attempt(tx: &mut Transaction<'_, Sqlite>, a: &Attempt) -> Result<bool> {
        Ok(sqlx::query(
            "SELECT 1 FROM attempts WHERE scheduled_at IS ? AND at = ? AND outcome = ? \
             AND stage = ? AND reason = ? AND observation_id IS ?",
        )
        .bind(a.scheduled_at.map(format_ts))
        .bind(format_ts(a.at))
        .bind(a.outcome.as_str())
        .bind(&a.stage)
        .bind(&a.reason)
        .bind(a.observation_id)
        .fetch_optional(&mut **tx)
        .await
        .ctx("looking for a kept attempt")?
        .is_some())
    }
}

fn entry_id(entry: &Entry) -> Option<ObservationId> {
    match entry {
        Entry::Finished { id, .. } | Entry::Ended { id, .. } => Some(*id),
        Entry::Attempt { .. } => None,
    }
}
