//! One HTTP connection: where it is between its requests (`Conn`), the deadlines its
//! reads and writes keep (`TimedIo`), and the router wrapped so that a request marks the
//! connection busy from its headers until its response has been sent.
//!
//! A read that waits fails at the connection's deadline: `header_timeout` from the
//! connection opening (or from the first byte of a request after an idle spell) until
//! the request's headers have arrived, `idle_timeout` between requests. While a request
//! is in flight reads have no deadline (its body has its own, `TimedBody`). A write that
//! cannot proceed for `idle_timeout` (a client that stopped reading) fails too. A failed
//! read or write ends the connection, and the socket closes.
//!
//! hyper's own `header_read_timeout` is not used: in hyper 1.13 its timer starts as soon
//! as a keep-alive connection goes idle, so idle connections would be closed after the
//! header timeout rather than the idle timeout.

use std::convert::Infallible;
use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::http::{Request, Response};
use axum::Router;
use hyper::body::{Body as HttpBody, Frame, Incoming, SizeHint};
use hyper::server::conn::http1;
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::{watch, Notify};
use tokio::time::{Instant, Sleep};
use tower::ServiceExt as _;

use super::body::TimedBody;
use super::listener::Settings;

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
pub(super) struct Conn {
    pub(super) id: u64,
    state: Mutex<State>,
    /// Notified to close the connection (to make room for a new one).
    pub(super) close: Notify,
}

impl Conn {
    pub(super) fn new(id: u64) -> Conn {
        let state = State { phase: Phase::Head { since: Instant::now() }, reader: None };
        Conn { id, state: Mutex::new(state), close: Notify::new() }
    }

    fn state(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Since when the connection has waited with no request in flight, if it has none.
    pub(super) fn waiting_since(&self) -> Option<Instant> {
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

    /// The connection waits for its next request. Its task is woken so that a read arms
    /// the idle timer: the read left waiting while the request was in flight has none.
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

/// Serves one connection until it ends, is closed to make room, or shutdown closes it.
pub(super) async fn serve(
    stream: TcpStream,
    conn: Arc<Conn>,
    app: Router,
    settings: Settings,
    mut stopping: watch::Receiver<bool>,
) {
    let _ = stream.set_nodelay(true);
    let io = TokioIo::new(TimedIo::new(stream, conn.clone(), settings));
    let service = ConnService { app, conn: conn.clone(), body_timeout: settings.body_timeout };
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
