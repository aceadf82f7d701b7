//! The HTTP connections: our own accept loop, serving the router over hyper's HTTP/1.1
//! with every connection bounded in number and in time.
//!
//! - At most `max_connections` are open at once. At the limit, a new connection closes
//!   the open one that has waited longest without a request in flight (idle between
//!   requests, or still sending its headers), so idle and slow sockets cannot lock
//!   clients out; if every open connection has a request in flight, the new one is
//!   answered `503 too_many_connections` with `Connection: close` and closed.
//! - Each connection keeps its time bounds ([`connection`]): `header_timeout` for a
//!   request's headers, `idle_timeout` between requests and for a client that stops
//!   reading; a request's body has `body_timeout` ([`body`](super::body)).
//! - Accept errors (EMFILE: out of file descriptors) pause the loop briefly, are logged
//!   once a burst, and close the longest-waiting connection to free a descriptor.
//! - Shutdown stops accepting at once, lets the requests in flight finish until its
//!   deadline, then closes every connection still open.

use std::collections::HashMap;
use std::future::Future;
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use axum::http::header;
use axum::response::IntoResponse;
use axum::Router;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Semaphore};
use tokio::task::JoinSet;
use tokio::time::Instant;

use super::connection::{self, Conn};
use super::problem::ApiError;

/// The bounds of every connection (from [`Config`](super::Config)).
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub max_connections: usize,
    pub header_timeout: Duration,
    pub body_timeout: Duration,
    pub idle_timeout: Duration,
    pub shutdown_timeout: Duration,
}

/// Refused connections being answered at once; beyond this, they are closed unanswered.
const REFUSING_AT_ONCE: usize = 64;

/// How long a refused connection is held to deliver its 503, and how much of its
/// request is read (so that closing does not reset the connection before it is read).
const REFUSAL_LINGER: Duration = Duration::from_secs(1);
const REFUSAL_DISCARD: usize = 64 * 1024;

/// The pause after an accept error such as EMFILE (out of file descriptors).
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);

/// Accept errors, or refusals, closer together than this are one burst, logged once.
const BURST_GAP: Duration = Duration::from_secs(5);

/// Serves `app` on `listener` until `shutdown` completes, then stops accepting, lets the
/// requests in flight finish until the shutdown deadline (returned) and closes the rest.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    settings: Settings,
    shutdown: impl Future<Output = ()>,
) -> std::time::Instant {
    let mut acceptor = Acceptor {
        app,
        settings,
        open: Arc::new(Registry::default()),
        refusal: refusal_response().await.into(),
        refusing: Arc::new(Semaphore::new(REFUSING_AT_ONCE)),
        stopping: watch::channel(false).0,
        tasks: JoinSet::new(),
        accept_errors: Burst::default(),
        refusals: Burst::default(),
    };
    tokio::pin!(shutdown);
    'accepting: loop {
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            Some(_) = acceptor.tasks.join_next(), if !acceptor.tasks.is_empty() => {}
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => acceptor.accepted(stream),
                Err(e) if is_per_connection(&e) => {}
                Err(e) => {
                    acceptor.failed(&e);
                    tokio::select! {
                        () = tokio::time::sleep(ACCEPT_BACKOFF) => {}
                        () = &mut shutdown => break 'accepting,
                    }
                }
            },
        }
    }
    let deadline = std::time::Instant::now() + settings.shutdown_timeout;
    drop(listener);
    acceptor.stopping.send_replace(true);
    let mut tasks = std::mem::take(&mut acceptor.tasks);
    let drained = tokio::time::timeout_at(deadline.into(), async { while tasks.join_next().await.is_some() {} });
    if drained.await.is_err() {
        tracing::warn!(
            connections = acceptor.open.len(),
            timeout_s = settings.shutdown_timeout.as_secs_f64(),
            "shutdown deadline: closing the connections still open"
        );
        tasks.shutdown().await;
    }
    deadline
}

/// What the accept loop keeps: the open connections and their tasks, the refusals.
struct Acceptor {
    app: Router,
    settings: Settings,
    open: Arc<Registry>,
    /// The 503 a refused connection gets, as bytes on the wire.
    refusal: Arc<[u8]>,
    refusing: Arc<Semaphore>,
    /// Set when shutdown begins: connections finish their request and close.
    stopping: watch::Sender<bool>,
    /// Every connection's task (and every refusal's).
    tasks: JoinSet<()>,
    accept_errors: Burst,
    refusals: Burst,
}

impl Acceptor {
    /// Serves a new connection, or refuses it when the limit is reached and every open
    /// connection has a request in flight.
    fn accepted(&mut self, stream: TcpStream) {
        if let Some(errors) = self.accept_errors.ended() {
            tracing::info!(errors, "accepting connections again");
        }
        if let Some(conn) = self.open.admit(self.settings.max_connections) {
            if let Some(refused) = self.refusals.ended() {
                tracing::info!(refused, "admitting connections again");
            }
            let registered = Registered { conn: conn.clone(), open: self.open.clone() };
            let serving = connection::serve(stream, conn, self.app.clone(), self.settings, self.stopping.subscribe());
            self.tasks.spawn(async move {
                serving.await;
                drop(registered);
            });
            return;
        }
        if self.refusals.begins() {
            let limit = self.settings.max_connections;
            tracing::warn!(limit, "every connection has a request in flight: refusing new ones (503)");
        }
        // A flood of refusals is not answered: past a few at once, they are closed.
        if let Ok(permit) = self.refusing.clone().try_acquire_owned() {
            let refusal = self.refusal.clone();
            self.tasks.spawn(async move {
                refuse(stream, &refusal).await;
                drop(permit);
            });
        }
    }

    /// After an accept error such as EMFILE: logged once a burst, and the connection that
    /// has waited longest without a request is closed to free a descriptor.
    fn failed(&mut self, e: &io::Error) {
        if self.accept_errors.begins() {
            let connections = self.open.len();
            tracing::warn!(connections, "cannot accept connections ({e}); retrying every {ACCEPT_BACKOFF:?}");
        }
        self.open.evict_longest_waiting();
    }
}

/// Errors of one connection that went away before it was accepted: nothing to wait for.
fn is_per_connection(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::Interrupted
    )
}

/// Events closer together than [`BURST_GAP`] are one burst, logged once as it begins
/// and once when a later event finds it over.
#[derive(Default)]
struct Burst {
    count: u64,
    last: Option<Instant>,
}

impl Burst {
    fn is_over(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() > BURST_GAP)
    }

    /// Counts an event; true if it begins a burst.
    fn begins(&mut self) -> bool {
        let begins = self.is_over();
        if begins {
            self.count = 0;
        }
        self.count += 1;
        self.last = Some(Instant::now());
        begins
    }

    /// How many events a burst that is over had, once.
    fn ended(&mut self) -> Option<u64> {
        if self.count == 0 || !self.is_over() {
            return None;
        }
        Some(std::mem::take(&mut self.count))
    }
}

/// The 503 for a connection beyond the limit, as bytes on the wire.
async fn refusal_response() -> Vec<u8> {
    let (parts, body) = ApiError::TooManyConnections.into_response().into_parts();
    let body = axum::body::to_bytes(body, usize::MAX).await.unwrap_or_default();
    let mut bytes = format!("HTTP/1.1 {}\r\n", parts.status).into_bytes();
    for (name, value) in parts.headers.iter().filter(|(name, _)| *name != header::CONTENT_LENGTH) {
        bytes.extend_from_slice(name.as_str().as_bytes());
        bytes.extend_from_slice(b": ");
        bytes.extend_from_slice(value.as_bytes());
        bytes.extend_from_slice(b"\r\n");
    }
    bytes.extend_from_slice(format!("content-length: {}\r\n\r\n", body.len()).as_bytes());
    bytes.extend_from_slice(&body);
    bytes
}

/// Sends the 503 without reading the request, ends the sending side, and reads what
/// the client sent (briefly) so the close does not reset the connection under the 503.
async fn refuse(mut stream: TcpStream, response: &[u8]) {
    let linger = async {
        stream.write_all(response).await?;
        stream.shutdown().await?;
        let mut sink = [0u8; 4096];
        let mut read = 0;
        while read < REFUSAL_DISCARD {
            match stream.read(&mut sink).await? {
                0 => break,
                n => read += n,
            }
        }
        Ok::<(), io::Error>(())
    };
    let _ = tokio::time::timeout(REFUSAL_LINGER, linger).await;
}

/// The open connections, for the limit.
#[derive(Default)]
struct Registry {
    open: Mutex<HashMap<u64, Arc<Conn>>>,
    next_id: AtomicU64,
}

impl Registry {
    fn lock(&self) -> MutexGuard<'_, HashMap<u64, Arc<Conn>>> {
        self.open.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn len(&self) -> usize {
        self.lock().len()
    }

    /// Registers a new connection, closing the longest-waiting one at the limit; `None`
    /// when the limit is reached and every open connection has a request in flight.
    fn admit(&self, max: usize) -> Option<Arc<Conn>> {
        let mut open = self.lock();
        if open.len() >= max && !evict_longest_waiting(&mut open) {
            return None;
        }
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let conn = Arc::new(Conn::new(id));
        open.insert(id, conn.clone());
        Some(conn)
    }

    fn evict_longest_waiting(&self) {
        evict_longest_waiting(&mut self.lock());
    }

    fn remove(&self, id: u64) {
        self.lock().remove(&id);
    }
}

/// Closes the connection that has waited longest with no request in flight; false if
/// every connection has one.
fn evict_longest_waiting(open: &mut HashMap<u64, Arc<Conn>>) -> bool {
    let longest = open.iter().filter_map(|(id, c)| Some((c.waiting_since()?, *id))).min();
    let Some(conn) = longest.and_then(|(_, id)| open.remove(&id)) else { return false };
    tracing::debug!(connection = conn.id, "closing the longest-waiting connection to make room");
    conn.close.notify_one();
    true
}

/// Takes the connection out of the registry however it ends (even aborted).
struct Registered {
    conn: Arc<Conn>,
    open: Arc<Registry>,
}

impl Drop for Registered {
    fn drop(&mut self) {
        self.open.remove(self.conn.id);
    }
}
