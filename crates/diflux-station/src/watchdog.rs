//! The daemon's signs of life as a watchdog sees them. Every time the daemon's loop goes
//! round or its observation takes a step, it says what it is doing and how long its next
//! step may take at most; the watchdog is fed only while that promise holds, so that a loop
//! or a device call stuck past its bound stops the pings and the supervisor restarts the
//! daemon. A timer alone would prove no more than that the runtime is alive.

use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::time::Instant;

/// When the daemon last made progress, what it was doing and by when it promised the next.
#[derive(Debug, Clone, Default)]
pub struct Liveness(Arc<Mutex<Option<Beat>>>);

#[derive(Debug, Clone)]
struct Beat {
    status: String,
    at: Instant,
    due: Instant,
}

/// A daemon that broke its promise: its last step has taken longer than its bound.
#[derive(Debug, Clone, PartialEq)]
pub struct Stalled {
    /// What it was doing at its last sign of life.
    pub status: String,
    /// How long ago that sign of life was.
    pub since: Duration,
}

impl std::fmt::Display for Stalled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "no progress for {:.0} s while {}",
            self.since.as_secs_f64(),
            self.status
        )
    }
}

impl Liveness {
    /// Records progress now: the daemon is doing `status` and shows its next sign of life
    /// within `next_within`.
    pub fn beat(&self, status: &str, next_within: Duration) {
        let now = Instant::now();
        let mut beat = self.0.lock().unwrap_or_else(|p| p.into_inner());
        match beat.as_mut() {
            // Most beats repeat the status: keep its text.
            Some(b) if b.status == status => {
                b.at = now;
                b.due = now + next_within;
            }
            _ => {
                *beat = Some(Beat {
                    status: status.to_string(),
                    at: now,
                    due: now + next_within,
                })
            }
        }
    }

    /// Returns what the daemon is doing, if it has kept its last promise at `now`; a daemon
    /// that has not shown a sign of life yet is still starting and counts as live.
    pub fn check(&self, now: Instant) -> Result<Option<String>, Stalled> {
        let beat = self.0.lock().unwrap_or_else(|p| p.into_inner());
        match beat.as_ref() {
            None => Ok(None),
            Some(b) if now <= b.due => Ok(Some(b.status.clone())),
            Some(b) => Err(Stalled {
                status: b.status.clone(),
                since: now - b.at,
            }),
        }
    }
}

/// Calls `ping` with the daemon's status every `interval` for as long as `liveness` keeps its
/// promises. When a step outlasts its bound the pings stop, which is logged once; they start
/// again if the daemon moves on before the supervisor has restarted it.
pub async fn feed(liveness: Liveness, interval: Duration, mut ping: impl FnMut(Option<&str>)) {
    let mut stalled = false;
    loop {
        match liveness.check(Instant::now()) {
            Ok(status) => {
                if stalled {
                    tracing::warn!("the daemon moved on again: watchdog pings resumed");
                    stalled = false;
                }
                ping(status.as_deref());
            }
            Err(stall) => {
                if !stalled {
                    tracing::error!("{stall}: watchdog pings stopped, expect a restart");
                    stalled = true;
                }
            }
        }
        tokio::time::sleep(interval).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[tokio::test(start_paused = true)]
    async fn pings_go_on_while_progress_keeps_its_bound_and_stop_when_a_step_outlasts_it() {
        let liveness = Liveness::default();
        let pings = Arc::new(AtomicUsize::new(0));
        let counter = pings.clone();
        let feeder = tokio::spawn(feed(liveness.clone(), Duration::from_secs(1), move |_| {
            counter.fetch_add(1, Ordering::SeqCst);
        }));
        // Ten seconds of steps of 2 s, each promising the next within 5 s.
        for _ in 0..5 {
            liveness.beat("observing", Duration::from_secs(5));
            tokio::time::sleep(Duration::from_secs(2)).await;
        }
        let while_moving = pings.load(Ordering::SeqCst);
        assert!(while_moving >= 9, "{while_moving} pings in 10 s");
        // A step that hangs: the pings stop once its 5 s are up.
        liveness.beat("observing", Duration::from_secs(5));
        tokio::time::sleep(Duration::from_secs(30)).await;
        let stuck = pings.load(Ordering::SeqCst) - while_moving;
        assert!(
            stuck <= 6,
            "{stuck} pings during a 30 s hang with a 5 s bound"
        );
        let stall = liveness.check(Instant::now()).unwrap_err();
        assert_eq!(stall.status, "observing");
        assert!(stall.since >= Duration::from_secs(30), "{stall}");
        // Progress again: the pings resume.
        let before = pings.load(Ordering::SeqCst);
        liveness.beat("idle", Duration::from_secs(20));
        tokio::time::sleep(Duration::from_secs(3)).await;
        assert!(pings.load(Ordering::SeqCst) > before);
        feeder.abort();
    }

    #[test]
    fn a_daemon_that_has_not_begun_counts_as_live() {
        assert_eq!(Liveness::default().check(Instant::now()), Ok(None));
    }
}
