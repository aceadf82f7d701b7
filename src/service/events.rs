//! Server-Sent Events for one job: `status` (the whole job, on connect and on every
//! status change), `progress` and `frame`; the stream ends after the final status, and
//! when the server shuts down.

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream, StreamExt};
use serde::Serialize;
use tokio::sync::watch;

use super::problem::ApiError;
use super::wire::{FrameJson, JobJson, ProgressEvent};
use super::Shared;
use crate::store::{JobId, JobRecord, Status};

/// How often a stream re-reads its job when nothing on this node changed it.
const REREAD: Duration = Duration::from_secs(1);

struct Cursor {
    shared: Arc<Shared>,
    id: JobId,
    changed: watch::Receiver<u64>,
    shutdown: watch::Receiver<bool>,
    /// What this client has been sent: `None` before the first event.
    sent: Option<Sent>,
    done: bool,
}

struct Sent {
    status: Status,
    /// The newest frame sent (frames only ever get newer; old ones may be thinned out).
    last_frame: Option<u64>,
    shots: u64,
}

pub async fn stream(
    State(shared): State<Arc<Shared>>,
    Path(id): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let id = super::wire::parse_job_id(&id).ok_or(ApiError::NotFound)?;
    let jobs = shared.jobs.clone();
    let exists =
        tokio::task::spawn_blocking(move || jobs.get(id)).await.map_err(|e| ApiError::Internal(e.to_string()))??;
    if exists.is_none() {
        return Err(ApiError::NotFound);
    }
    let changed = shared.jobs.subscribe(id);
    let shutdown = shared.shutdown.subscribe();
    let cursor = Cursor { shared, id, changed, shutdown, sent: None, done: false };
    let events = stream::unfold(cursor, |mut c| async move {
        let batch = c.next_batch().await?;
        Some((stream::iter(batch.into_iter().map(Ok)), c))
    })
    .flatten();
    Ok(Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

impl Cursor {
    /// The events since the last batch, waiting for a change if there are none; `None`
    /// when the stream is over.
    async fn next_batch(&mut self) -> Option<Vec<Event>> {
        loop {
            if self.done || *self.shutdown.borrow() {
                return None;
            }
            if self.sent.is_some() {
                // Woken by this node's changes; re-read anyway now and then, for
                // changes made through other nodes sharing the database.
                tokio::select! {
                    changed = self.changed.changed() => {
                        if changed.is_err() {
                            return None; // the job was deleted
                        }
                    }
                    _ = tokio::time::sleep(REREAD) => {}
                    _ = self.shutdown.changed() => return None,
                }
            }
            self.changed.borrow_and_update();
            let (jobs, id) = (self.shared.jobs.clone(), self.id);
            let record = match tokio::task::spawn_blocking(move || jobs.get(id)).await {
                Ok(Ok(Some(record))) => record,
                Ok(Ok(None)) | Err(_) => return None,
                Ok(Err(e)) => {
                    tracing::warn!(job = %id, "event stream cannot read the job: {e}");
                    tokio::select! {
                        _ = tokio::time::sleep(REREAD) => continue,
                        _ = self.shutdown.changed() => return None,
                    }
                }
            };
            let batch = self.diff(&record);
            if !batch.is_empty() {
                return Some(batch);
            }
        }
    }

    fn diff(&mut self, r: &JobRecord) -> Vec<Event> {
        let job = JobJson::new(r);
        let mut out = Vec::new();
        match &self.sent {
            // On connect, the whole job (its frames and progress included).
            None => out.push(json_event("status", &job)),
            Some(sent) => {
                // A rerun (after a lost node) starts its frames over.
                let last = sent.last_frame.filter(|last| r.frames.last().is_some_and(|f| f >= last));
                for &shot in r.frames.iter().filter(|&&shot| last.is_none_or(|last| shot > last)) {
                    out.push(json_event("frame", &FrameJson::new(&job.links.this, shot)));
                }
                if r.progress.shots != sent.shots && r.status == Status::Running {
                    out.push(json_event(
                        "progress",
                        &ProgressEvent { status: r.status.as_str(), progress: &job.progress },
                    ));
                }
                if sent.status != r.status {
                    out.push(json_event("status", &job));
                }
            }
        }
        let last_frame = r.frames.last().copied();
        self.sent = Some(Sent { status: r.status, last_frame, shots: r.progress.shots });
        self.done = r.status.is_terminal();
        out
    }
}

fn json_event(name: &str, value: &impl Serialize) -> Event {
    let data = serde_json::to_string(value).unwrap_or_else(|_| "{}".to_string());
    Event::default().event(name).data(data)
}
