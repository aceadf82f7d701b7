//! What `/readyz` and `/metrics` learn from the store, without letting a slow or absent
//! store hold them up: the readiness probe's last answer is kept for [`PROBE_CACHE`]
//! (so probes under load make one store write a second at most) and at most one probe
//! runs at a time; an answer that takes longer than [`STORE_WAIT`] counts as none.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use super::metrics::{self, NodeFigures};
use super::problem::ApiError;
use super::Shared;
use crate::store::{Unready, UnreadyReason};

/// How long a probe's answer is reused.
pub const PROBE_CACHE: Duration = Duration::from_secs(1);
/// How long `/readyz` and `/metrics` wait for the store.
pub const STORE_WAIT: Duration = Duration::from_secs(2);

#[derive(Clone, Debug)]
struct Probed {
    /// When the probe finished.
    at: Instant,
    result: Result<(), Unready>,
}

/// The readiness probe's latest answer, shared by every `/readyz` request.
pub struct Readiness {
    latest: watch::Sender<Option<Probed>>,
    probing: AtomicBool,
    /// A `/metrics` count of the store is under way: scrapes meanwhile do not queue
    /// another behind a stalled store.
    counting: Arc<AtomicBool>,
}

impl Default for Readiness {
    fn default() -> Readiness {
        Readiness { latest: watch::channel(None).0, probing: AtomicBool::new(false), counting: Arc::default() }
    }
}

/// Logs readiness when it changes (a node stays unready for as long as its disk is full:
/// one line when that starts, with the reason, and one when it ends).
fn log_change(before: Option<Result<(), Unready>>, now: &Result<(), Unready>) {
    match change(before.as_ref(), now) {
        Some(Change::NotReady(e)) => tracing::warn!(code = e.reason.code(), "not ready: {e}"),
        Some(Change::Ready { was }) => tracing::info!(was, "ready again"),
        None => {}
    }
}

#[derive(Debug, PartialEq)]
enum Change<'a> {
    NotReady(&'a Unready),
    Ready { was: &'static str },
}

/// What a probe's answer changes: unready for a new reason, or ready after being unready.
fn change<'a>(before: Option<&Result<(), Unready>>, now: &'a Result<(), Unready>) -> Option<Change<'a>> {
    let was = before.and_then(|r| r.as_ref().err()).map(|e| e.reason.code());
    match now {
        Err(e) if was != Some(e.reason.code()) => Some(Change::NotReady(e)),
        Ok(()) => was.map(|was| Change::Ready { was }),
        Err(_) => None,
    }
}

/// Clears a store call's in-flight flag however the call ends.
struct ProbeRunning<'a>(&'a AtomicBool);

impl Drop for ProbeRunning<'_> {
    fn drop(&mut self) {
        self.0.store(false, Ordering::SeqCst);
    }
}

/// `Ok` when this node can take and run jobs: it is not shutting down and the store's
/// probe (a real write) passed within the last [`PROBE_CACHE`].
pub async fn ready(shared: &Arc<Shared>) -> Result<(), ApiError> {
    if shared.jobs.is_shutting_down() {
        return Err(ApiError::ShuttingDown);
    }
    let readiness = &shared.readiness;
    let asked = Instant::now();
    let cached = readiness.latest.borrow().clone().filter(|p| asked.saturating_duration_since(p.at) < PROBE_CACHE);
    if let Some(probed) = cached {
        return probed.result.map_err(ApiError::NotReady);
    }
    if !readiness.probing.swap(true, Ordering::SeqCst) {
        let shared = shared.clone();
        tokio::task::spawn_blocking(move || {
            let _running = ProbeRunning(&shared.readiness.probing);
            let result = shared.jobs.probe();
            let before =
                shared.readiness.latest.send_replace(Some(Probed { at: Instant::now(), result: result.clone() }));
            log_change(before.map(|p| p.result), &result);
        });
    }
    let mut latest = readiness.latest.subscribe();
    let fresh = |p: &Option<Probed>| p.as_ref().is_some_and(|p| p.at >= asked);
    let answered = match tokio::time::timeout(STORE_WAIT, latest.wait_for(fresh)).await {
        Ok(Ok(probed)) => probed.as_ref().map(|p| p.result.clone()),
        Ok(Err(_)) => return Err(ApiError::Internal("the readiness probe is gone".into())),
        Err(_) => None,
    };
    let result = answered.unwrap_or_else(|| {
        let waited = format!("the job store did not answer within {} s", STORE_WAIT.as_secs());
        Err(Unready::new(UnreadyReason::StoreUnavailable, waited))
    });
    result.map_err(ApiError::NotReady)
}

/// The Prometheus text: this node's figures always, the store's when it answers within
/// [`STORE_WAIT`] (and no earlier count is still waiting for it).
pub async fn metrics_text(shared: &Arc<Shared>) -> String {
    let counting = shared.readiness.counting.clone();
    let counts = if counting.swap(true, Ordering::SeqCst) {
        None
    } else {
        let jobs = shared.jobs.clone();
        let count = tokio::task::spawn_blocking(move || {
            let _running = ProbeRunning(&counting);
            jobs.counts()
        });
        match tokio::time::timeout(STORE_WAIT, count).await {
            Ok(Ok(Ok(counts))) => Some(counts),
            Ok(Ok(Err(e))) => {
                tracing::debug!("metrics without the store: {e}");
                None
            }
            Ok(Err(_)) | Err(_) => None,
        }
    };
    let jobs = &shared.jobs;
    let node = NodeFigures {
        workers: shared.config.workers,
        running: jobs.running_here(),
        finished: jobs.finished_here(),
        solve_seconds: jobs.solve_seconds(),
    };
    metrics::render(counts.as_ref(), &node)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_is_logged_once_when_it_starts_and_once_when_it_ends() {
        let full = || Err(Unready::new(UnreadyReason::DiskFull, "1 KiB free"));
        let locked = Err(Unready::new(UnreadyReason::StoreUnavailable, "locked"));
        let (first, again) = (full(), full());
        assert!(matches!(change(None, &first), Some(Change::NotReady(_))));
        assert!(matches!(change(Some(&Ok(())), &first), Some(Change::NotReady(_))));
        assert_eq!(change(Some(&first), &again), None, "the same reason again says nothing");
        assert!(matches!(change(Some(&first), &locked), Some(Change::NotReady(_))), "a new reason is said");
        assert_eq!(change(Some(&first), &Ok(())), Some(Change::Ready { was: "disk_full" }));
        assert_eq!(change(Some(&Ok(())), &Ok(())), None);
        assert_eq!(change(None, &Ok(())), None);
    }
}
