//! The daemon's upkeep of its database through the database's refusals: the refusal of its
//! own state noted once and its end once, the journal stored at every chance, and recovery
//! tried until it could be written.

use crate::observation::StoreResult;
use diflux_store::Store;
use jiff::Timestamp;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// What the daemon remembers of its database between two writes.
#[derive(Debug, Default)]
pub(super) struct Upkeep {
    /// Whether the observations a process that is gone left running are recorded as aborted;
    /// until the database lets that be written, it is tried again before each observation.
    recovered: AtomicBool,
    /// The database's last refusal of the daemon's own state, while it lasts.
    refusal: Mutex<Option<String>>,
    /// How many writes waited in the journal after its last replay, so that a write that
    /// keeps waiting is not logged at every heartbeat.
    waiting: AtomicUsize,
}

impl Upkeep {
    /// Notes how the write of the daemon's state went: the first refusal of a kind is
    /// logged, and the database's return.
    pub(super) fn note_state_write(&self, written: StoreResult<()>) {
        let mut refusal = self.refusal.lock().unwrap_or_else(|p| p.into_inner());
        match written {
            Ok(()) => {
                if let Some(was) = refusal.take() {
                    tracing::info!("the database takes writes again (it refused them: {was})");
                }
            }
            Err(e) => {
                let text = e.to_string();
                if refusal.as_deref() != Some(text.as_str()) {
                    tracing::error!(
                        "the database refused the daemon's state: {text}; the schedule goes on \
                         and what cannot be written waits in the journal"
                    );
                }
                *refusal = Some(text);
            }
        }
    }

    /// Returns the database's refusal of the daemon's state, while it lasts.
    pub(super) fn refusal(&self) -> Option<String> {
        self.refusal
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Stores what waits in the journal of `store`, if anything does.
    pub(super) async fn replay(&self, store: &Store) {
        if !store.journal().has_pending() {
            self.waiting.store(0, Ordering::Relaxed);
            return;
        }
        let dir = store.journal().dir().display();
        match store.replay().await {
            Ok(replayed) => {
                for what in &replayed.stored {
                    tracing::info!("stored from the journal: {what}");
                }
                let before = self.waiting.swap(replayed.waiting.len(), Ordering::Relaxed);
                if let Some(first) = replayed.waiting.first()
                    && replayed.waiting.len() != before
                {
                    tracing::warn!(
                        "{} write(s) still wait in the journal {dir}, the first: {first}",
                        replayed.waiting.len()
                    );
                }
            }
            Err(e) => tracing::error!("the journal {dir} cannot be read: {e}"),
        }
    }

    /// Records the observations a process that is gone left running in `store` as aborted,
    /// once.
    pub(super) async fn recover(&self, store: &Store, now: Timestamp) {
        if self.recovered.load(Ordering::Relaxed) {
            return;
        }
        match store.recover(now).await {
            Ok(ids) => {
                for id in ids {
                    tracing::warn!(
                        "observation {id} was interrupted (daemon killed?): recorded as aborted"
                    );
                }
                self.recovered.store(true, Ordering::Relaxed);
            }
            Err(e) => tracing::error!(
                "interrupted observations cannot be recorded as aborted yet: {e}; tried again \
                 before the next observation"
            ),
        }
    }
}
