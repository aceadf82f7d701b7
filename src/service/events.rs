//! Server-Sent Events for one job: `status` (the whole job, on connect and on every
//! status change), `progress` and `frame`; the stream ends after the final status, when
//! the job is deleted, and when the server shuts down. Streams follow the job's live
//! view ([`feeds`](super::feeds)), so they cost no store reads of their own.

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream, StreamExt};
use tokio::sync::watch;

use super::feeds::{to_json, Feeds, JobView, Place, Snapshot};
use super::problem::ApiError;
use super::wire::FrameJson;
use super::Shared;
use crate::store::{JobId, Status};

/// One event of a job's stream: its name and its data (JSON).
#[derive(Clone, Debug, PartialEq)]
pub struct JobEvent {
    pub name: &'static str,
    pub data: Arc<str>,
}

pub async fn stream(
    State(shared): State<Arc<Shared>>,
    Path(id): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let id = super::wire::parse_job_id(&id).ok_or(ApiError::NotFound)?;
    let events = follow(&shared.feeds, id).await?;
    let events = events.map(|e| Ok(Event::default().event(e.name).data(&*e.data)));
    Ok(Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

/// The job's events from now on, holding one of the `max_event_streams` places until
/// the stream is dropped or ends: `TooManyStreams` when none is free, `NotFound` when
/// there is no such job.
pub async fn follow(feeds: &Feeds, id: JobId) -> Result<impl Stream<Item = JobEvent>, ApiError> {
    let place = feeds.admit()?;
    let view = feeds.follow(id).await?;
    let cursor = Cursor { view, shutdown: feeds.shutdown(), sent: None, done: false, place };
    Ok(stream::unfold(cursor, |mut c| async move {
        let batch = c.next_batch().await?;
        Some((stream::iter(batch), c))
    })
    .flatten())
}

struct Cursor {
    view: watch::Receiver<Snapshot>,
    shutdown: watch::Receiver<bool>,
    /// What this client has been sent: `None` before the first event.
    sent: Option<Sent>,
    done: bool,
    place: Place,
}

struct Sent {
    status: Status,
    /// The newest frame sent (frames only ever get newer; old ones may be thinned out).
    last_frame: Option<u64>,
    shots: u64,
}

impl Cursor {
    /// The events since the last batch, waiting for a change if there are none; `None`
    /// when the stream is over.
    async fn next_batch(&mut self) -> Option<Vec<JobEvent>> {
        loop {
            if self.done || *self.shutdown.borrow() {
                return None;
            }
            let first = self.sent.is_none() && matches!(*self.view.borrow(), Snapshot::Job(_));
            if !first {
                tokio::select! {
                    changed = self.view.changed() => {
                        if changed.is_err() {
                            return None; // the view ended: shutdown
                        }
                    }
                    _ = self.shutdown.changed() => return None,
                }
                let delay = self.place.delay();
                if !delay.is_zero() {
                    tokio::select! {
                        _ = tokio::time::sleep(delay) => {}
                        _ = self.shutdown.changed() => return None,
                    }
                }
            }
            let job = match &*self.view.borrow_and_update() {
                Snapshot::Job(job) => job.clone(),
                Snapshot::Pending => continue,
                Snapshot::Gone | Snapshot::Unreadable(_) => return None,
            };
            let batch = self.diff(&job);
            if !batch.is_empty() {
                return Some(batch);
            }
        }
    }

    fn diff(&mut self, job: &JobView) -> Vec<JobEvent> {
        let r = &job.record;
        let mut out = Vec::new();
        match &self.sent {
            // On connect, the whole job (its frames and progress included).
            None => out.push(JobEvent { name: "status", data: job.status_json() }),
            Some(sent) => {
                // A rerun (after a lost node) starts its frames over.
                let last = sent.last_frame.filter(|last| r.frames.last().is_some_and(|f| f >= last));
                let mut base = None;
                for &shot in r.frames.iter().filter(|&&shot| last.is_none_or(|last| shot > last)) {
                    let base = base.get_or_insert_with(|| format!("/v1/jobs/{}", r.id));
                    out.push(JobEvent { name: "frame", data: to_json(&FrameJson::new(base, shot)) });
                }
                if r.progress.shots != sent.shots && r.status == Status::Running {
                    out.push(JobEvent { name: "progress", data: job.progress_json() });
                }
                if sent.status != r.status {
                    out.push(JobEvent { name: "status", data: job.status_json() });
                }
            }
        }
        let last_frame = r.frames.last().copied();
        self.sent = Some(Sent { status: r.status, last_frame, shots: r.progress.shots });
        self.done = r.status.is_terminal();
        out
    }
}
