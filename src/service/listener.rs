//! The HTTP connections: our own accept loop, serving the router over hyper's HTTP/1.1
//! with every connection bounded in number and in time.
//!
//! - At most `max_connections` are open at once. At the limit, a new connection closes
//!   the open one that has waited longest without a request in flight (idle between
//!   requests, or still sending its headers), so idle and slow sockets cannot lock
//!   clients out; if every open connection has a request in flight, the new one is
//!   answered `503 too_many_connections` with `Connection: close` and closed.
//! - A request's headers must arrive within `header_timeout` of its first byte (of the
//!   connection opening, for the first request); a connection may wait `idle_timeout`
//!   between requests, and a response its client does not read for `idle_timeout` is
//!   abandoned. The body has `body_timeout` ([`TimedBody`]).
//! - Shutdown stops accepting at once, lets the requests in flight finish until its
//!   deadline, then closes every connection still open.
//!
//! hyper's own `header_read_timeout` is not used: in hyper 1.13 its timer starts as soon
//! as a keep-alive connection goes idle, so it would close idle connections after the
//! header timeout rather than the idle timeout.

use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::http::{Request, Response};
use axum::response::IntoResponse;
use axum::Router;
use hyper::body::{Body as HttpBody, Frame, Incoming, SizeHint};
use hyper::server::conn::http1;
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Notify, Semaphore};
use tokio::task::JoinSet;
use tokio::time::{Instant, Sleep};
use tower::ServiceExt as _;

use super::body::TimedBody;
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

/// Accept errors closer together than this are one burst, logged once.
const ACCEPT_BURST_GAP: Duration = Duration::from_secs(5);

/// Serves `app` on `listener` until `shutdown` completes, then stops accepting, lets the
/// requests in flight finish until the shutdown deadline (returned) and closes the rest.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    settings: Settings,
    shutdown: impl Future<Output = ()>,
) -> std::time::Instant {
    let open = Arc::new(Registry::default());
    let refusal: Arc<[u8]> = refusal_response().await.into();
    let refusing = Arc::new(Semaphore::new(REFUSING_AT_ONCE));
    let (stopping, _) = watch::channel(false);
    let mut tasks = JoinSet::new();
    let mut accept_errors = AcceptErrors::default();
    tokio::pin!(shutdown);
    'accepting: loop {
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            Some(_) = tasks.join_next(), if !tasks.is_empty() => {}
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => {
                    accept_errors.recovered();
                    match open.admit(settings.max_connections) {
                        Some(conn) => {
                            let connection = Connection { conn, app: app.clone(), settings, open: open.clone() };
                            tasks.spawn(connection.run(stream, stopping.subscribe()));
                        }
                        None => match refusing.clone().try_acquire_owned() {
                            Ok(permit) => {
                                let refusal = refusal.clone();
                                tasks.spawn(async move { refuse(stream, &refusal).await; drop(permit) });
                            }
                            Err(_) => drop(stream),
                        },
                    }
                }
                Err(e) if is_per_connection(&e) => {}
                Err(e) => {
                    accept_errors.failed(&e, open.len());
                    // Out of descriptors: the longest-waiting idle connection makes room.
                    open.evict_longest_waiting();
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
    stopping.send_replace(true);
    let drained = tokio::time::timeout_at(deadline.into(), async { while tasks.join_next().await.is_some() {} });
    if drained.await.is_err() {
        tracing::warn!(
            connections = open.len(),
            timeout_s = settings.shutdown_timeout.as_secs_f64(),
            "shutdown deadline: closing the connections still open"
        );
        tasks.shutdown().await;
    }
    deadline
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

/// Logs the first accept error of a burst, and how many there were once accepting works.
#[derive(Default)]
struct AcceptErrors {
    count: u64,
    last: Option<Instant>,
}

impl AcceptErrors {
    fn failed(&mut self, e: &io::Error, open: usize) {
        if self.last.is_none_or(|t| t.elapsed() > ACCEPT_BURST_GAP) {
            self.report();
            tracing::warn!(connections = open, "cannot accept connections ({e}); retrying every {ACCEPT_BACKOFF:?}");
        }
        self.count += 1;
        self.last = Some(Instant::now());
    }

    fn recovered(&mut self) {
        if self.last.is_some_and(|t| t.elapsed() > ACCEPT_BURST_GAP) {
            self.report();
        }
    }

    fn report(&mut self) {
        if self.count > 0 {
            tracing::info!(errors = self.count, "accepting connections again");
        }
        self.count = 0;
        self.last = None;
    }
}

/// The 503 for a connection beyond the limit, as bytes on the wire.
async fn refusal_response() -> Vec<u8> {
    let (parts, body) = ApiError::TooManyConnections.into_response().into_parts();
    let body = axum::body::to_bytes(body, usize::MAX).await.unwrap_or_default();
    let mut bytes = format!("HTTP/1.1 {}\r\n", parts.status).into_bytes();
    for (name, value) in &parts.headers {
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

// ---- one connection ---------------------------------------------------------------

/// Where a connection is between its requests.
#[derive(Clone, Copy, Debug)]
enum Phase {
    /// Waiting for a request's headers: since the connection opened, or since the first
    /// byte of a request that follows an idle spell.
    Head { since: Instant },
    /// A request is in flight (its body has a deadline of its own).
    Busy,
    /// Between requests.
    Idle { since: Instant },
}

struct State {
    phase: Phase,
    /// The connection's task, as its last read that had to wait left it.
    reader: Option<Waker>,
}

/// What the accept loop, the connection's I/O and its requests share.
struct Conn {
    id: u64,
    state: Mutex<State>,
    /// Notified to close the connection (to make room for a new one).
    close: Notify,
}

impl Conn {
    fn new(id: u64) -> Conn {
        let state = State { phase: Phase::Head { since: Instant::now() }, reader: None };
        Conn { id, state: Mutex::new(state), close: Notify::new() }
    }

    fn state(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Since when the connection has waited with no request in flight, if it has none.
    fn waiting_since(&self) -> Option<Instant> {
        match self.state().phase {
            Phase::Head { since } | Phase::Idle { since } => Some(since),
            Phase::Busy => None,
        }
    }

    /// When a read that waits must fail, and why; records the task to wake when that
    /// changes.
    fn read_deadline(&self, settings: &Settings, cx: &Context<'_>) -> Option<(Instant, &'static str)> {
        let mut state = self.state();
        state.reader = Some(cx.waker().clone());
        match state.phase {
            Phase::Head { since } => Some((since + settings.header_timeout, "request headers not received in time")),
            Phase::Idle { since } => Some((since + settings.idle_timeout, "idle past the idle timeout")),
            Phase::Busy => None,
        }
    }

    fn bytes_arrived(&self) {
        let mut state = self.state();
        if let Phase::Idle { .. } = state.phase {
            state.phase = Phase::Head { since: Instant::now() };
        }
    }

    fn request_started(&self) {
        self.state().phase = Phase::Busy;
    }

    /// The connection waits for its next request: its task is woken to arm the idle
    /// timer (hyper reads next without polling again).
    fn request_finished(&self) {
        let reader = {
            let mut state = self.state();
            state.phase = Phase::Idle { since: Instant::now() };
            state.reader.take()
        };
        if let Some(waker) = reader {
            waker.wake();
        }
    }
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

struct Connection {
    conn: Arc<Conn>,
    app: Router,
    settings: Settings,
    open: Arc<Registry>,
}

impl Connection {
    /// Serves the connection until it ends, is evicted, or shutdown closes it.
    async fn run(self, stream: TcpStream, mut stopping: watch::Receiver<bool>) {
        let _ = stream.set_nodelay(true);
        let conn = self.conn.clone();
        let _registered = Registered { conn: conn.clone(), open: self.open.clone() };
        let io = TokioIo::new(TimedIo::new(stream, conn.clone(), self.settings));
        let service = ConnService { app: self.app, conn: conn.clone(), body_timeout: self.settings.body_timeout };
        let mut builder = http1::Builder::new();
        builder.header_read_timeout(None);
        let http = builder.serve_connection(io, service);
        tokio::pin!(http);
        let mut draining = false;
        loop {
            tokio::select! {
                result = http.as_mut() => {
                    if let Err(e) = result {
                        tracing::debug!(connection = conn.id, "connection ended: {e}");
                    }
                    return;
                }
                () = conn.close.notified() => return,
                changed = stopping.changed(), if !draining => {
                    draining = true;
                    if changed.is_ok() {
                        // Idle connections close now, busy ones after their response.
                        http.as_mut().graceful_shutdown();
                    }
                }
            }
        }
    }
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

/// The socket, failing a read that waits past the connection's header or idle deadline
/// and a write that waits past the idle timeout (a client that stopped reading).
struct TimedIo {
    stream: TcpStream,
    conn: Arc<Conn>,
    settings: Settings,
    read_timer: Pin<Box<Sleep>>,
    read_timer_at: Option<Instant>,
    write_timer: Pin<Box<Sleep>>,
    write_blocked: bool,
}

impl TimedIo {
    fn new(stream: TcpStream, conn: Arc<Conn>, settings: Settings) -> TimedIo {
        let now = Instant::now();
        TimedIo {
            stream,
            conn,
            settings,
            read_timer: Box::pin(tokio::time::sleep_until(now)),
            read_timer_at: None,
            write_timer: Box::pin(tokio::time::sleep_until(now)),
            write_blocked: false,
        }
    }

    fn poll_read_deadline(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let Some((deadline, late)) = self.conn.read_deadline(&self.settings, cx) else { return Poll::Pending };
        if self.read_timer_at != Some(deadline) {
            self.read_timer.as_mut().reset(deadline);
            self.read_timer_at = Some(deadline);
        }
        match self.read_timer.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Err(io::Error::new(io::ErrorKind::TimedOut, late))),
            Poll::Pending => Poll::Pending,
        }
    }

    /// Tracks a write that cannot proceed: an error once it has waited the idle timeout.
    fn poll_write_deadline<T>(&mut self, cx: &mut Context<'_>, result: Poll<io::Result<T>>) -> Poll<io::Result<T>> {
        if result.is_ready() {
            self.write_blocked = false;
            return result;
        }
        if !self.write_blocked {
            self.write_blocked = true;
            self.write_timer.as_mut().reset(Instant::now() + self.settings.idle_timeout);
        }
        match self.write_timer.as_mut().poll(cx) {
            Poll::Ready(()) => {
                Poll::Ready(Err(io::Error::new(io::ErrorKind::TimedOut, "the client stopped reading the response")))
            }
            Poll::Pending => Poll::Pending,
        }
    }
}

impl AsyncRead for TimedIo {
    fn poll_read(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        match Pin::new(&mut this.stream).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                if buf.filled().len() > before {
                    this.conn.bytes_arrived();
                }
                Poll::Ready(Ok(()))
            }
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => this.poll_read_deadline(cx),
        }
    }
}

impl AsyncWrite for TimedIo {
    fn poll_write(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let result = Pin::new(&mut this.stream).poll_write(cx, buf);
        this.poll_write_deadline(cx, result)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let result = Pin::new(&mut this.stream).poll_write_vectored(cx, bufs);
        this.poll_write_deadline(cx, result)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let result = Pin::new(&mut this.stream).poll_flush(cx);
        this.poll_write_deadline(cx, result)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }
}

/// The router, for one connection: each request's body gets its deadline, and the
/// connection counts as busy from the request's headers to the end of its response.
#[derive(Clone)]
struct ConnService {
    app: Router,
    conn: Arc<Conn>,
    body_timeout: Duration,
}

type ServiceFuture = Pin<Box<dyn Future<Output = Result<Response<ResponseBody>, Infallible>> + Send>>;

impl hyper::service::Service<Request<Incoming>> for ConnService {
    type Response = Response<ResponseBody>;
    type Error = Infallible;
    type Future = ServiceFuture;

    fn call(&self, request: Request<Incoming>) -> ServiceFuture {
        self.conn.request_started();
        let in_flight = InFlight(self.conn.clone());
        let body_timeout = self.body_timeout;
        let request = request.map(|body| Body::new(TimedBody::new(body, body_timeout)));
        let response = self.app.clone().oneshot(request);
        Box::pin(async move {
            let response = response.await?;
            Ok(response.map(|body| ResponseBody { body, _in_flight: in_flight }))
        })
    }
}

/// Held from a request's headers until its response is written (or dropped): the
/// connection is idle again from then on.
struct InFlight(Arc<Conn>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.request_finished();
    }
}

/// A response body that keeps its request in flight until hyper has sent it.
struct ResponseBody {
    body: Body,
    _in_flight: InFlight,
}

impl HttpBody for ResponseBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        Pin::new(&mut self.get_mut().body).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}
