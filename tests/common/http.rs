//! A small HTTP/1.1 client for the tests and benches: enough of the protocol to talk to
//! our own server (Content-Length and chunked bodies, keep-alive, event streams).
//!
//! It sits on tokio's `TcpStream` with the `net` and `time` features only, reading with
//! `readable`/`try_read`, so the test build compiles no crate or feature the release
//! build does not. Every read and write has a timeout: a server that stops answering
//! fails the test with an error instead of hanging it.

use std::io::{self, ErrorKind};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;
use tokio::net::TcpStream;

/// How long one read or write may wait unless a request says otherwise.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(30);

/// An idle connection older than this is not reused: the server may be closing it.
const IDLE_REUSE: Duration = Duration::from_secs(5);

/// The largest status line plus headers we accept.
const MAX_HEAD: usize = 64 * 1024;

/// A client; clones share its pool of idle keep-alive connections.
#[derive(Clone, Default)]
pub struct Client {
    idle: Arc<Mutex<Vec<Connection>>>,
}

pub fn client() -> Client {
    Client::new()
}

impl Client {
    pub fn new() -> Client {
        Client::default()
    }

    pub fn get(&self, url: impl Into<String>) -> RequestBuilder {
        self.request("GET", url)
    }

    pub fn post(&self, url: impl Into<String>) -> RequestBuilder {
        self.request("POST", url)
    }

    pub fn delete(&self, url: impl Into<String>) -> RequestBuilder {
        self.request("DELETE", url)
    }

    /// A request with any method (`OPTIONS`, or a method read from a route table).
    pub fn request(&self, method: &str, url: impl Into<String>) -> RequestBuilder {
        RequestBuilder {
            client: self.clone(),
            method: method.to_ascii_uppercase(),
            url: url.into(),
            headers: Vec::new(),
            body: None,
            timeout: DEFAULT_TIMEOUT,
        }
    }

    /// An idle connection to `addr` that the server has not closed, if there is one.
    fn take_idle(&self, addr: &str) -> Option<Connection> {
        let mut idle = self.idle.lock().unwrap_or_else(|e| e.into_inner());
        while let Some(i) = idle.iter().position(|c| c.addr == addr) {
            let mut conn = idle.swap_remove(i);
            if conn.idle_since.elapsed() < IDLE_REUSE && conn.still_open() {
                return Some(conn);
            }
        }
        None
    }

    fn put_idle(&self, mut conn: Connection) {
        conn.idle_since = Instant::now();
        self.idle.lock().unwrap_or_else(|e| e.into_inner()).push(conn);
    }
}

pub struct RequestBuilder {
    client: Client,
    method: String,
    url: String,
    headers: Vec<(String, String)>,
    body: Option<Vec<u8>>,
    timeout: Duration,
}

impl RequestBuilder {
    pub fn header(mut self, name: impl AsRef<str>, value: impl AsRef<str>) -> Self {
        self.headers.push((name.as_ref().to_string(), value.as_ref().to_string()));
        self
    }

    pub fn bearer_auth(self, token: &str) -> Self {
        self.header("Authorization", format!("Bearer {token}"))
    }

    pub fn body(mut self, body: impl Into<Vec<u8>>) -> Self {
        self.body = Some(body.into());
        self
    }

    /// How long each read and write of this request and its response may wait.
    pub fn timeout(mut self, timeout: Duration) -> Self {
        self.timeout = timeout;
        self
    }

    /// Sends the request and reads the response's status and headers; the body is read
    /// by the response's methods.
    pub async fn send(self) -> io::Result<Response> {
        let context = format!("{} {}", self.method, self.url);
        self.exchange().await.map_err(|e| io::Error::new(e.kind(), format!("{context}: {e}")))
    }

    async fn exchange(self) -> io::Result<Response> {
        let (addr, path) = split_url(&self.url)?;
        let mut conn = match self.client.take_idle(addr) {
            Some(conn) => conn,
            None => Connection::open(addr, self.timeout).await?,
        };
        conn.timeout = self.timeout;
        conn.write_all(&self.encode(addr, path)).await?;
        let (status, headers) = read_head(&mut conn).await?;
        let framing = if self.method == "HEAD" || status == 204 || status == 304 {
            Framing::Length(0)
        } else if headers.get("transfer-encoding").is_some_and(|v| v.to_ascii_lowercase().contains("chunked")) {
            Framing::Chunked { left_in_chunk: 0 }
        } else if let Some(length) = headers.get("content-length") {
            let length = length.trim().parse().map_err(|_| bad(format!("Content-Length `{length}`")))?;
            Framing::Length(length)
        } else {
            Framing::UntilClose
        };
        let reusable = !matches!(framing, Framing::UntilClose)
            && !headers.get("connection").is_some_and(|v| v.eq_ignore_ascii_case("close"));
        let body = Body { conn: Some(conn), framing, client: reusable.then_some(self.client) };
        let mut response = Response { status, headers, body };
        response.body.release_if_done();
        Ok(response)
    }

    fn encode(&self, addr: &str, path: &str) -> Vec<u8> {
        let mut head = format!("{} {path} HTTP/1.1\r\nHost: {addr}\r\n", self.method);
        for (name, value) in &self.headers {
            head.push_str(&format!("{name}: {value}\r\n"));
        }
        if self.body.is_some() || self.method == "POST" {
            head.push_str(&format!("Content-Length: {}\r\n", self.body.as_ref().map_or(0, Vec::len)));
        }
        head.push_str("\r\n");
        let mut bytes = head.into_bytes();
        bytes.extend_from_slice(self.body.as_deref().unwrap_or_default());
        bytes
    }
}

/// `http://HOST:PORT/PATH?QUERY` as (`HOST:PORT`, `/PATH?QUERY`).
fn split_url(url: &str) -> io::Result<(&str, &str)> {
    let rest = url.strip_prefix("http://").ok_or_else(|| bad(format!("not an http:// URL: {url}")))?;
    Ok(match rest.find('/') {
        Some(i) => (&rest[..i], &rest[i..]),
        None => (rest, "/"),
    })
}

fn bad(what: String) -> io::Error {
    io::Error::new(ErrorKind::InvalidData, what)
}

/// The status line and headers, skipping any interim 1xx responses.
async fn read_head(conn: &mut Connection) -> io::Result<(u16, Headers)> {
    loop {
        let line = conn.read_line().await?;
        let status = line
            .strip_prefix("HTTP/1.")
            .and_then(|rest| rest.get(2..5))
            .and_then(|code| code.parse::<u16>().ok())
            .ok_or_else(|| bad(format!("status line `{line}`")))?;
        let mut headers = Headers::default();
        let mut size = line.len();
        loop {
            let line = conn.read_line().await?;
            if line.is_empty() {
                break;
            }
            size += line.len();
            if size > MAX_HEAD {
                return Err(bad(format!("response head over {MAX_HEAD} bytes")));
            }
            let (name, value) = line.split_once(':').ok_or_else(|| bad(format!("header line `{line}`")))?;
            headers.0.push((name.trim().to_ascii_lowercase(), value.trim().to_string()));
        }
        if !(100..200).contains(&status) {
            return Ok((status, headers));
        }
    }
}

/// Response headers, looked up by name in any case.
#[derive(Clone, Debug, Default)]
pub struct Headers(Vec<(String, String)>);

impl Headers {
    /// The first value of `name`.
    pub fn get(&self, name: &str) -> Option<&str> {
        self.0.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }

    pub fn contains_key(&self, name: &str) -> bool {
        self.get(name).is_some()
    }
}

pub struct Response {
    status: u16,
    headers: Headers,
    body: Body,
}

impl Response {
    pub fn status(&self) -> u16 {
        self.status
    }

    pub fn headers(&self) -> &Headers {
        &self.headers
    }

    /// The first value of the header `name`.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.get(name)
    }

    /// The whole body.
    pub async fn bytes(mut self) -> io::Result<Vec<u8>> {
        let mut all = Vec::new();
        while let Some(chunk) = self.body.chunk().await? {
            all.extend_from_slice(&chunk);
        }
        Ok(all)
    }

    /// The whole body as UTF-8 text.
    pub async fn text(self) -> io::Result<String> {
        String::from_utf8(self.bytes().await?).map_err(|e| bad(format!("body is not UTF-8: {e}")))
    }

    /// The whole body as JSON; panics, showing the body, when it is not.
    pub async fn json(self) -> Value {
        parse_json(&self.bytes().await.expect("a body"))
    }

    /// The body as a `text/event-stream`, read as it arrives.
    pub fn events(self) -> EventStream {
        EventStream { body: self.body, pending: Vec::new() }
    }
}

/// A body as JSON; panics, showing the body, when it is not.
pub fn parse_json(body: &[u8]) -> Value {
    serde_json::from_slice(body).unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(body)))
}

/// One server-sent event: its `event:` name and its `data:` line.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub name: String,
    pub data: String,
}

impl Event {
    /// The data as JSON; panics, showing it, when it is not.
    pub fn json(&self) -> Value {
        parse_json(self.data.as_bytes())
    }
}

/// A `text/event-stream` body, line by line or event by event.
pub struct EventStream {
    body: Body,
    pending: Vec<u8>,
}

impl EventStream {
    /// The next line (without its line ending), `None` at the end of the stream; an error
    /// of kind `TimedOut` when nothing arrives within `timeout`.
    pub async fn next_line(&mut self, timeout: Duration) -> io::Result<Option<String>> {
        if let Some(conn) = self.body.conn.as_mut() {
            conn.timeout = timeout;
        }
        loop {
            if let Some(end) = self.pending.iter().position(|b| *b == b'\n') {
                let mut line: Vec<u8> = self.pending.drain(..=end).collect();
                line.pop();
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                return Ok(Some(String::from_utf8_lossy(&line).into_owned()));
            }
            match self.body.chunk().await? {
                Some(chunk) => self.pending.extend_from_slice(&chunk),
                None if self.pending.is_empty() => return Ok(None),
                None => return Ok(Some(String::from_utf8_lossy(&std::mem::take(&mut self.pending)).into_owned())),
            }
        }
    }

    /// The next event that has both a name and data (comments and keep-alives are
    /// skipped), `None` at the end of the stream; each line must come within `timeout`.
    pub async fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        let (mut name, mut data) = (None, None);
        while let Some(line) = self.next_line(timeout).await? {
            if line.is_empty() {
                if let (Some(name), Some(data)) = (name.take(), data.take()) {
                    return Ok(Some(Event { name, data }));
                }
                (name, data) = (None, None);
            } else if let Some(value) = line.strip_prefix("event: ") {
                name.get_or_insert_with(|| value.to_string());
            } else if let Some(value) = line.strip_prefix("data: ") {
                data.get_or_insert_with(|| value.to_string());
            }
        }
        Ok(name.zip(data).map(|(name, data)| Event { name, data }))
    }
}

/// How the response marks the end of its body.
enum Framing {
    /// This many bytes are left.
    Length(u64),
    /// `Transfer-Encoding: chunked`, with this many bytes left of the current chunk.
    Chunked { left_in_chunk: u64 },
    /// The body ends when the server closes the connection.
    UntilClose,
    /// The body has been read to its end.
    Done,
}

struct Body {
    conn: Option<Connection>,
    framing: Framing,
    /// Where the connection goes back when the body is read to its end and it can be reused.
    client: Option<Client>,
}

impl Body {
    /// The next piece of the body, `None` at its end.
    async fn chunk(&mut self) -> io::Result<Option<Vec<u8>>> {
        let Some(conn) = self.conn.as_mut() else { return Ok(None) };
        let piece = match &mut self.framing {
            Framing::Done => None,
            Framing::Length(left) => {
                let piece = conn.read_some(*left).await?;
                *left -= piece.len() as u64;
                Some(piece)
            }
            Framing::UntilClose => match conn.read_some(u64::MAX).await {
                Ok(piece) => Some(piece),
                Err(e) if e.kind() == ErrorKind::UnexpectedEof => {
                    self.framing = Framing::Done;
                    None
                }
                Err(e) => return Err(e),
            },
            Framing::Chunked { left_in_chunk } => {
                if *left_in_chunk == 0 {
                    let line = conn.read_line().await?;
                    let size = line.split(';').next().unwrap_or("").trim();
                    let size = u64::from_str_radix(size, 16).map_err(|_| bad(format!("chunk size `{line}`")))?;
                    if size == 0 {
                        while !conn.read_line().await?.is_empty() {} // trailers
                        self.framing = Framing::Done;
                        self.release_if_done();
                        return Ok(None);
                    }
                    *left_in_chunk = size;
                }
                let piece = conn.read_some(*left_in_chunk).await?;
                *left_in_chunk -= piece.len() as u64;
                if *left_in_chunk == 0 && !conn.read_line().await?.is_empty() {
                    return Err(bad("no line end after a chunk".into()));
                }
                Some(piece)
            }
        };
        self.release_if_done();
        Ok(piece)
    }

    /// At the end of the body, hands a reusable connection back to its client's pool.
    fn release_if_done(&mut self) {
        if matches!(self.framing, Framing::Length(0)) {
            self.framing = Framing::Done;
        }
        if matches!(self.framing, Framing::Done) {
            if let (Some(conn), Some(client)) = (self.conn.take(), self.client.take()) {
                client.put_idle(conn);
            }
        }
    }
}

/// A TCP connection with the bytes received and not yet consumed.
struct Connection {
    addr: String,
    stream: TcpStream,
    received: Vec<u8>,
    timeout: Duration,
    idle_since: Instant,
}

impl Connection {
    async fn open(addr: &str, timeout: Duration) -> io::Result<Connection> {
        let stream = tokio::time::timeout(timeout, TcpStream::connect(addr))
            .await
            .map_err(|_| io::Error::new(ErrorKind::TimedOut, format!("no connection within {timeout:?}")))??;
        stream.set_nodelay(true)?;
        Ok(Connection { addr: addr.to_string(), stream, received: Vec::new(), timeout, idle_since: Instant::now() })
    }

    /// Whether an idle connection is still usable: the server has neither closed it nor
    /// sent anything unasked.
    fn still_open(&mut self) -> bool {
        let mut probe = [0u8; 1];
        self.received.is_empty()
            && matches!(self.stream.try_read(&mut probe), Err(e) if e.kind() == ErrorKind::WouldBlock)
    }

    fn timed_out(&self, what: &str) -> io::Error {
        io::Error::new(ErrorKind::TimedOut, format!("{what} took longer than {:?}", self.timeout))
    }

    async fn write_all(&mut self, mut data: &[u8]) -> io::Result<()> {
        while !data.is_empty() {
            let ready = tokio::time::timeout(self.timeout, self.stream.writable()).await;
            ready.map_err(|_| self.timed_out("sending"))??;
            match self.stream.try_write(data) {
                Ok(n) => data = &data[n..],
                Err(e) if e.kind() == ErrorKind::WouldBlock => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Receives more bytes; an `UnexpectedEof` error when the server has closed.
    async fn fill(&mut self) -> io::Result<()> {
        let mut chunk = [0u8; 16 * 1024];
        loop {
            let ready = tokio::time::timeout(self.timeout, self.stream.readable()).await;
            ready.map_err(|_| self.timed_out("waiting for the server"))??;
            match self.stream.try_read(&mut chunk) {
                Ok(0) => return Err(io::Error::new(ErrorKind::UnexpectedEof, "the server closed the connection")),
                Ok(n) => {
                    self.received.extend_from_slice(&chunk[..n]);
                    return Ok(());
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => {}
                Err(e) => return Err(e),
            }
        }
    }

    /// One CRLF-terminated line, without the CRLF.
    async fn read_line(&mut self) -> io::Result<String> {
        loop {
            if let Some(end) = self.received.windows(2).position(|w| w == b"\r\n") {
                let line: Vec<u8> = self.received.drain(..end + 2).take(end).collect();
                return String::from_utf8(line).map_err(|_| bad("a header line is not UTF-8".into()));
            }
            if self.received.len() > MAX_HEAD {
                return Err(bad(format!("a line over {MAX_HEAD} bytes")));
            }
            self.fill().await?;
        }
    }

    /// Between 1 and `most` bytes (none when `most` is 0), waiting for them if need be.
    async fn read_some(&mut self, most: u64) -> io::Result<Vec<u8>> {
        if most > 0 && self.received.is_empty() {
            self.fill().await?;
        }
        let n = self.received.len().min(usize::try_from(most).unwrap_or(usize::MAX));
        Ok(self.received.drain(..n).collect())
    }
}
