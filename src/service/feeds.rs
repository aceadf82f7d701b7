//! What event streams follow: one live view of each job that has listeners. Its
//! refresher task reads the job from the store once for each change this node makes to
//! it (changes that come while a read is under way take one more read between them),
//! and once a second for changes made through other nodes sharing the database, and
//! hands the record to every stream on the job; a stream only compares what it gets
//! with what it has sent. A view goes when its last stream does.
//!
//! Also the bound on open streams (`max_event_streams`): a stream holds a place from
//! the moment it is admitted until its client goes away or it ends. A place also spreads
//! its stream's sends: with many streams open, a change reaches them over up to
//! [`SPREAD`] rather than all at once, so a poll is not queued behind a thousand writes.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::Duration;

use tokio::sync::{watch, OwnedSemaphorePermit, Semaphore};

use super::jobs::Jobs;
use super::problem::ApiError;
use super::wire::{JobJson, ProgressEvent};
use crate::store::{JobId, JobRecord};

/// How often a view re-reads its job when nothing on this node changed it.
pub const REREAD: Duration = Duration::from_secs(1);

/// A view's latest state of its job.
#[derive(Clone)]
pub enum Snapshot {
    /// The first read has not answered yet.
    Pending,
    Job(Arc<JobView>),
    /// The job is gone (deleted), or this node is shutting down.
    Gone,
    /// The first read failed: why.
    Unreadable(String),
}

/// One read of a job, with the event data every stream sends of it, made once.
pub struct JobView {
    pub record: JobRecord,
    status: OnceLock<Arc<str>>,
    progress: OnceLock<Arc<str>>,
}

impl JobView {
    pub fn new(record: JobRecord) -> JobView {
        JobView { record, status: OnceLock::new(), progress: OnceLock::new() }
    }

    /// The `status` event's data: the whole job.
    pub fn status_json(&self) -> Arc<str> {
        self.status.get_or_init(|| to_json(&JobJson::new(&self.record))).clone()
    }

    /// The `progress` event's data.
    pub fn progress_json(&self) -> Arc<str> {
        let init = || {
            let job = JobJson::new(&self.record);
            to_json(&ProgressEvent { status: job.status, progress: &job.progress })
        };
        self.progress.get_or_init(init).clone()
    }
}

pub fn to_json(value: &impl serde::Serialize) -> Arc<str> {
    serde_json::to_string(value).unwrap_or_else(|_| "{}".to_string()).into()
}

type Views = Arc<Mutex<HashMap<JobId, Arc<watch::Sender<Snapshot>>>>>;

/// The live views of this node's followed jobs, and the places for event streams.
pub struct Feeds {
    jobs: Arc<Jobs>,
    shutdown: watch::Receiver<bool>,
    views: Views,
    places: Arc<Semaphore>,
    max_streams: usize,
    /// Store reads the views have made.
    reads: Arc<AtomicU64>,
    /// Streams admitted so far: each one's number places it in the spread.
    admitted: AtomicU64,
}

impl Feeds {
    pub fn new(jobs: Arc<Jobs>, shutdown: watch::Receiver<bool>, max_streams: usize) -> Feeds {
        let places = Arc::new(Semaphore::new(max_streams.min(Semaphore::MAX_PERMITS)));
        let admitted = AtomicU64::new(0);
        Feeds { jobs, shutdown, views: Views::default(), places, max_streams, reads: Arc::default(), admitted }
    }

    /// A place for one more event stream, held until it is dropped; `TooManyStreams`
    /// when `max_event_streams` are open.
    pub fn admit(&self) -> Result<Place, ApiError> {
        let permit = self.places.clone().try_acquire_owned().map_err(|_| ApiError::TooManyStreams(self.max_streams))?;
        let number = self.admitted.fetch_add(1, Ordering::Relaxed);
        Ok(Place { _permit: permit, number, places: self.places.clone(), max: self.max_streams })
    }

    /// Event streams open now.
    pub fn open_streams(&self) -> usize {
        self.max_streams.min(Semaphore::MAX_PERMITS) - self.places.available_permits()
    }

    /// Jobs with a live view now.
    pub fn followed_jobs(&self) -> usize {
        lock(&self.views).len()
    }

    /// Store reads made for event streams so far: one for each change, whatever the
    /// number of streams.
    pub fn store_reads(&self) -> u64 {
        self.reads.load(Ordering::Relaxed)
    }

    /// Signals this node's shutdown.
    pub fn shutdown(&self) -> watch::Receiver<bool> {
        self.shutdown.clone()
    }

    /// Follows the job's live view (starting one if it has none), once it holds the job:
    /// `NotFound` when there is no such job, `StoreUnavailable` when it cannot be read.
    pub async fn follow(&self, id: JobId) -> Result<watch::Receiver<Snapshot>, ApiError> {
        let mut view = {
            let mut views = lock(&self.views);
            match views.get(&id) {
                Some(view) => view.subscribe(),
                None => {
                    let (view, receiver) = watch::channel(Snapshot::Pending);
                    let view = Arc::new(view);
                    views.insert(id, view.clone());
                    let refresher = Refresher {
                        jobs: self.jobs.clone(),
                        id,
                        view,
                        views: self.views.clone(),
                        reads: self.reads.clone(),
                    };
                    tokio::spawn(refresher.run(self.shutdown.clone()));
                    receiver
                }
            }
        };
        let first = match view.wait_for(|s| !matches!(s, Snapshot::Pending)).await {
            Ok(first) => first.clone(),
            Err(_) => return Err(ApiError::ShuttingDown),
        };
        match first {
            Snapshot::Job(_) => Ok(view),
            Snapshot::Gone => Err(ApiError::NotFound),
            Snapshot::Unreadable(why) => Err(ApiError::StoreUnavailable(why)),
            Snapshot::Pending => Err(ApiError::Internal("an event feed had no first read".into())),
        }
    }
}

/// The most a stream's events wait so that a change does not wake every stream at once.
pub const SPREAD: Duration = Duration::from_millis(50);

/// An open stream's place: held until the stream ends, and where it sits in the spread.
pub struct Place {
    _permit: OwnedSemaphorePermit,
    number: u64,
    places: Arc<Semaphore>,
    max: usize,
}

impl Place {
    /// How long this stream waits before it sends a change: with many streams open, their
    /// sends are spread over up to [`SPREAD`] (a millisecond apart), rather than all
    /// queued at once ahead of every request the server is answering.
    pub fn delay(&self) -> Duration {
        let open = self.max.min(Semaphore::MAX_PERMITS) - self.places.available_permits();
        let slots = (open as u64).clamp(1, SPREAD.as_millis() as u64);
        Duration::from_millis(self.number % slots)
    }
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(|p| p.into_inner())
}

/// The task behind one job's live view.
struct Refresher {
    jobs: Arc<Jobs>,
    id: JobId,
    view: Arc<watch::Sender<Snapshot>>,
    views: Views,
    reads: Arc<AtomicU64>,
}

impl Refresher {
    async fn run(self, mut shutdown: watch::Receiver<bool>) {
        // Woken by this node's changes to the job; ends with an error when it is deleted.
        let mut changed = self.jobs.subscribe(self.id);
        let mut warned = false;
        loop {
            if *shutdown.borrow() {
                break;
            }
            changed.borrow_and_update();
            let (jobs, id) = (self.jobs.clone(), self.id);
            self.reads.fetch_add(1, Ordering::Relaxed);
            let read = tokio::task::spawn_blocking(move || jobs.get(id)).await;
            match read.map_err(|e| e.to_string()).and_then(|r| r.map_err(|e| e.to_string())) {
                Ok(Some(record)) => {
                    warned = false;
                    self.view.send_replace(Snapshot::Job(Arc::new(JobView::new(record))));
                }
                Ok(None) => {
                    self.view.send_replace(Snapshot::Gone);
                    break;
                }
                Err(why) if matches!(*self.view.borrow(), Snapshot::Pending) => {
                    self.view.send_replace(Snapshot::Unreadable(why));
                    break;
                }
                // The streams keep the last record meanwhile.
                Err(why) if !warned => {
                    warned = true;
                    tracing::warn!(job = %self.id, "event feed cannot read the job: {why}");
                }
                Err(_) => {}
            }
            match self.next_change(&mut changed, &mut shutdown).await {
                Wake::Read => {}
                Wake::Deleted => {
                    self.view.send_replace(Snapshot::Gone);
                    break;
                }
                Wake::Stop => break,
            }
        }
        self.retire_if(|_| true);
    }

    /// Waits for a reason to read the job again, or to stop.
    async fn next_change(&self, changed: &mut watch::Receiver<u64>, shutdown: &mut watch::Receiver<bool>) -> Wake {
        let reread = tokio::time::sleep(REREAD);
        tokio::pin!(reread);
        loop {
            tokio::select! {
                change = changed.changed() => return if change.is_ok() { Wake::Read } else { Wake::Deleted },
                _ = &mut reread => return Wake::Read,
                _ = shutdown.changed() => return Wake::Stop,
                _ = self.view.closed() => {
                    // The last stream went; one may have come since, under the lock.
                    if self.retire_if(|view| view.receiver_count() == 0) {
                        return Wake::Stop;
                    }
                }
            }
        }
    }

    /// Removes this view from the followed jobs if `done` holds (decided under their
    /// lock, which new streams take to join it); whether it did.
    fn retire_if(&self, done: impl FnOnce(&watch::Sender<Snapshot>) -> bool) -> bool {
        let mut views = lock(&self.views);
        let mine = views.get(&self.id).is_some_and(|v| Arc::ptr_eq(v, &self.view));
        if mine && done(&self.view) {
            views.remove(&self.id);
            return true;
        }
        !mine
    }
}

enum Wake {
    Read,
    Deleted,
    Stop,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn places(open: usize, max: usize) -> (Arc<Semaphore>, Vec<OwnedSemaphorePermit>) {
        let places = Arc::new(Semaphore::new(max));
        let held = (0..open).map(|_| places.clone().try_acquire_owned().unwrap()).collect();
        (places, held)
    }

    fn delay(number: u64, places: &Arc<Semaphore>, max: usize) -> Duration {
        let place = Place { _permit: places.clone().try_acquire_owned().unwrap(), number, places: places.clone(), max };
        place.delay()
    }

    #[test]
    fn a_lone_stream_sends_at_once_and_many_are_spread_over_at_most_the_spread() {
        let (alone, _none) = places(0, 512);
        assert!((0..100).all(|n| delay(n, &alone, 512).is_zero()));
        let (crowd, _held) = places(999, 2000);
        let delays: Vec<Duration> = (0..1000).map(|n| delay(n, &crowd, 2000)).collect();
        assert!(delays.iter().all(|d| *d < SPREAD));
        let distinct: std::collections::BTreeSet<_> = delays.iter().collect();
        assert_eq!(distinct.len(), SPREAD.as_millis() as usize, "every millisecond of the spread is used");
    }
}
