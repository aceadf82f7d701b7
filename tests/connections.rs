//! The HTTP connection layer under slow, idle, greedy and careless clients: the
//! connection limit, the header, body and idle timeouts, the lingering close of an
//! over-limit body, the shutdown deadline, the bearer scheme and the job id's spelling.
//! Raw `TcpStream` clients do what a well-behaved client would not; the timeouts are
//! configured short (about 1 s) so the file runs in seconds.

mod common;

use std::io::ErrorKind;
use std::time::{Duration, Instant};

use common::*;
use gnrad::service::Config;
use gnrad::store::{sqlite::SqliteBackend, Backend, Status};
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// One worker, a store of its own, and connection timeouts of a test's length.
fn config(name: &str) -> Config {
    Config {
        workers: 1,
        header_timeout: Duration::from_secs(1),
        body_timeout: Duration::from_secs(1),
        idle_timeout: Duration::from_secs(1),
        shutdown_timeout: Duration::from_secs(1),
        ..fresh_config(name)
    }
}

fn addr(server: &Server) -> &str {
    server.base.strip_prefix("http://").expect("an http:// base")
}

async fn connect(server: &Server) -> TcpStream {
    TcpStream::connect(addr(server)).await.expect("the server accepts a connection")
}

/// How a connection ended, as its client saw it.
#[derive(Debug, PartialEq)]
enum End {
    /// The server closed it (end of stream, or a reset).
    Closed,
    /// Still open when the wait ended.
    Open,
}

/// Reads everything the server sends until it closes the connection or `within` passes.
async fn read_until_closed(stream: &mut TcpStream, within: Duration) -> (Vec<u8>, End) {
    let mut bytes = Vec::new();
    let mut buf = vec![0u8; 64 * 1024];
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
            Err(_) => return (bytes, End::Open),
            Ok(Ok(0)) => return (bytes, End::Closed),
            Ok(Ok(n)) => bytes.extend_from_slice(&buf[..n]),
            Ok(Err(e)) if matches!(e.kind(), ErrorKind::ConnectionReset | ErrorKind::BrokenPipe) => {
                return (bytes, End::Closed)
            }
            Ok(Err(e)) => panic!("reading from the server: {e}"),
        }
    }
}

/// Reads one response with a `Content-Length` body: (status, head, body).
async fn read_response(stream: &mut TcpStream) -> (u16, String, Vec<u8>) {
    let mut bytes = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(end) = bytes.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&bytes[..end]).to_ascii_lowercase();
            let length: usize = header(&head, "content-length").and_then(|v| v.parse().ok()).unwrap_or(0);
            if bytes.len() >= end + 4 + length {
                let status = head.get(9..12).and_then(|s| s.parse().ok()).unwrap_or(0);
                return (status, head, bytes[end + 4..end + 4 + length].to_vec());
            }
        }
        let n = tokio::time::timeout_at(deadline, stream.read(&mut buf))
            .await
            .expect("a response in time")
            .expect("the connection stays up until the response is read");
        assert!(n > 0, "the server closed before a whole response: {}", String::from_utf8_lossy(&bytes));
        bytes.extend_from_slice(&buf[..n]);
    }
}

/// A header's value in a lowercased response head.
fn header<'a>(head: &'a str, name: &str) -> Option<&'a str> {
    head.lines().find_map(|l| l.strip_prefix(name)?.strip_prefix(':').map(str::trim))
}

async fn get(stream: &mut TcpStream, path: &str) -> (u16, String, Vec<u8>) {
    let request = format!("GET {path} HTTP/1.1\r\nHost: gnrad\r\n\r\n");
    stream.write_all(request.as_bytes()).await.expect("the request is sent");
    read_response(stream).await
}

/// A POST of a script whose headers promise `length` bytes, of which `sent` are sent.
async fn half_sent_body(server: &Server, length: usize, sent: usize) -> TcpStream {
    let mut stream = connect(server).await;
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: gnrad\r\nContent-Type: text/plain\r\nContent-Length: {length}\r\n\r\n"
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(&vec![b'#'; sent]).await.unwrap();
    stream
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_header_sender_is_closed_after_the_header_timeout() {
    let server = Server::start(Config { idle_timeout: Duration::from_secs(30), ..config("slow-header") }).await;
    // One header byte every 200 ms: each byte arrives well within any per-read timeout.
    let (mut read, mut write) = connect(&server).await.into_split();
    let started = Instant::now();
    let dripping = tokio::spawn(async move {
        if write.write_all(b"GET /healthz HTTP/1.1\r\nHost: gnrad\r\nX-Slow: ").await.is_err() {
            return;
        }
        while write.write_all(b"a").await.is_ok() {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    });
    let mut bytes = Vec::new();
    let mut buf = [0u8; 1024];
    let end = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            match read.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => bytes.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    let after = started.elapsed();
    dripping.abort();
    assert!(end.is_ok(), "the slow sender was still connected after 5 s");
    assert!(bytes.is_empty(), "no response to unfinished headers: {}", String::from_utf8_lossy(&bytes));
    assert!(after >= Duration::from_millis(900) && after < Duration::from_secs(3), "closed after {after:?}");
    println!("a slow header sender (1 byte / 200 ms, header timeout 1 s) was closed after {after:?}");

    // A connection that sends nothing at all is closed after the header timeout too.
    let mut silent = connect(&server).await;
    let started = Instant::now();
    let (bytes, end) = read_until_closed(&mut silent, Duration::from_secs(5)).await;
    let after = started.elapsed();
    assert_eq!((end, bytes.len()), (End::Closed, 0));
    assert!(after >= Duration::from_millis(900) && after < Duration::from_secs(3), "closed after {after:?}");
    println!("a silent connection was closed after {after:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_keep_alive_connection_is_closed_after_the_idle_timeout() {
    let idle = Duration::from_secs(2);
    let server = Server::start(Config { idle_timeout: idle, ..config("idle") }).await;
    let mut stream = connect(&server).await;
    assert_eq!(get(&mut stream, "/healthz").await.0, 200);
    // Idle longer than the header timeout (1 s) but within the idle timeout: still open.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(get(&mut stream, "/healthz").await.0, 200, "an idle spell is not a slow request");
    let started = Instant::now();
    let (bytes, end) = read_until_closed(&mut stream, Duration::from_secs(6)).await;
    let after = started.elapsed();
    assert_eq!((end, bytes.len()), (End::Closed, 0), "the idle connection is closed, without a response");
    assert!(after >= idle - Duration::from_millis(100) && after < idle + Duration::from_secs(2), "after {after:?}");
    println!("an idle keep-alive connection (idle timeout 2 s) was closed after {after:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_body_is_closed_after_the_body_timeout() {
    let server = Server::start(Config { header_timeout: Duration::from_secs(10), ..config("stalled-body") }).await;
    let started = Instant::now();
    let mut stream = half_sent_body(&server, 1000, 10).await;
    let (bytes, end) = read_until_closed(&mut stream, Duration::from_secs(5)).await;
    let after = started.elapsed();
    assert_eq!(end, End::Closed, "the stalled body's connection is closed");
    let text = String::from_utf8_lossy(&bytes);
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.to_ascii_lowercase().contains("connection: close"), "{text}");
    assert!(text.contains("\"code\":\"body_timeout\""), "{text}");
    assert!(after >= Duration::from_millis(900) && after < Duration::from_secs(3), "closed after {after:?}");
    println!("a stalled body (body timeout 1 s) got its 408 and was closed after {after:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_closed_after_the_idle_timeout() {
    let server = Server::start(config("stops-reading")).await;
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let mut stream = socket.connect(addr(&server).parse().unwrap()).await.unwrap();
    // A thousand pipelined requests for the OpenAPI document (tens of MB of responses),
    // none of them read for 3 s.
    let one = get(&mut connect(&server).await, "/openapi.json").await.2.len();
    let requests = "GET /openapi.json HTTP/1.1\r\nHost: gnrad\r\n\r\n".repeat(1000);
    stream.write_all(requests.as_bytes()).await.unwrap();
    tokio::time::sleep(Duration::from_secs(3)).await;
    let (bytes, end) = read_until_closed(&mut stream, Duration::from_secs(10)).await;
    assert_eq!(end, End::Closed);
    assert!(bytes.len() < 1000 * one, "{} bytes: every response was sent", bytes.len());
    println!("a client that stopped reading was closed: {} bytes read of {} asked for", bytes.len(), 1000 * one);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn n_plus_k_idle_connections_do_not_stop_healthz_answering_on_a_new_connection() {
    // Timeouts long enough that only the limit closes connections here.
    let long = Duration::from_secs(30);
    let limit = 8;
    let server = Server::start(Config {
        max_connections: limit,
        header_timeout: long,
        idle_timeout: long,
        ..config("limit-idle")
    })
    .await;
    let mut idle = Vec::new();
    for k in 0..limit + 4 {
        let mut stream = connect(&server).await;
        if k % 2 == 0 {
            // Half idle after a request, half never sending anything.
            assert_eq!(get(&mut stream, "/healthz").await.0, 200);
        }
        idle.push(stream);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let started = Instant::now();
    let mut fresh = connect(&server).await;
    let (status, _, body) = get(&mut fresh, "/healthz").await;
    assert_eq!((status, body.as_slice()), (200, b"ok\n".as_slice()));
    println!(
        "/healthz answered in {:?} with {} idle connections open at a limit of {limit}",
        started.elapsed(),
        idle.len()
    );
    // The longest-waiting connections made room: the first 4 + 1, in order.
    for (k, stream) in idle.iter_mut().enumerate() {
        let (_, end) = read_until_closed(stream, Duration::from_millis(if k < 5 { 2000 } else { 200 })).await;
        let expected = if k < 5 { End::Closed } else { End::Open };
        assert_eq!(end, expected, "connection {k}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn beyond_max_connections_all_busy_a_new_connection_gets_503_and_is_closed() {
    let long = Duration::from_secs(30);
    let limit = 4;
    let server = Server::start(Config { max_connections: limit, body_timeout: long, ..config("limit-busy") }).await;
    let mut busy = Vec::new();
    for _ in 0..limit {
        busy.push(half_sent_body(&server, 1000, 10).await);
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut refused = connect(&server).await;
    refused.write_all(b"GET /healthz HTTP/1.1\r\nHost: gnrad\r\n\r\n").await.unwrap();
    let (bytes, end) = read_until_closed(&mut refused, Duration::from_secs(5)).await;
    assert_eq!(end, End::Closed);
    let text = String::from_utf8_lossy(&bytes).to_string();
    assert!(text.starts_with("HTTP/1.1 503"), "{text}");
    let head = text.to_ascii_lowercase();
    assert!(head.contains("connection: close") && head.contains("retry-after: 1"), "{text}");
    let body: Value = serde_json::from_str(&text[text.find("\r\n\r\n").unwrap() + 4..]).unwrap();
    assert_eq!(body["code"], "too_many_connections");
    // A busy connection that ends frees its place.
    busy.pop();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(get(&mut connect(&server).await, "/healthz").await.0, 200);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_writes_an_8_mib_body_before_reading_gets_the_413() {
    let server = Server::start(Config { body_timeout: Duration::from_secs(10), ..config("lingering") }).await;
    let body = vec![b'#'; 8 << 20];
    for round in 0..5 {
        let mut stream = connect(&server).await;
        let head = format!(
            "POST /v1/jobs HTTP/1.1\r\nHost: gnrad\r\nContent-Type: text/plain\r\nContent-Length: {}\r\n\r\n",
            body.len()
        );
        stream.write_all(head.as_bytes()).await.unwrap();
        stream.write_all(&body).await.unwrap_or_else(|e| panic!("round {round}: the body is not read: {e}"));
        let (status, head, problem) = read_response(&mut stream).await;
        assert_eq!(status, 413, "round {round}");
        assert_eq!(header(&head, "connection"), Some("close"));
        assert_eq!(serde_json::from_slice::<Value>(&problem).unwrap()["code"], "body_too_large");
        assert_eq!(read_until_closed(&mut stream, Duration::from_secs(5)).await.1, End::Closed);
    }

    // The same with a chunked body: it crosses the limit, and the rest is read too.
    let mut stream = connect(&server).await;
    let head =
        "POST /v1/jobs HTTP/1.1\r\nHost: gnrad\r\nContent-Type: text/plain\r\nTransfer-Encoding: chunked\r\n\r\n";
    stream.write_all(head.as_bytes()).await.unwrap();
    for chunk in body.chunks(64 * 1024) {
        stream.write_all(format!("{:x}\r\n", chunk.len()).as_bytes()).await.unwrap();
        stream.write_all(chunk).await.expect("the chunked body is read");
        stream.write_all(b"\r\n").await.unwrap();
    }
    stream.write_all(b"0\r\n\r\n").await.unwrap();
    let (status, head, _) = read_response(&mut stream).await;
    assert_eq!((status, header(&head, "connection")), (413, Some("close")));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_over_limit_body_that_will_not_be_read_is_answered_at_once() {
    let server = Server::start(config("not-read")).await;
    // A client that waits for `100 Continue` has not sent its body: no need to read it.
    let mut stream = connect(&server).await;
    let head = "POST /v1/jobs HTTP/1.1\r\nHost: gnrad\r\nContent-Type: text/plain\r\nContent-Length: 8388608\r\nExpect: 100-continue\r\n\r\n";
    stream.write_all(head.as_bytes()).await.unwrap();
    let (status, head, _) = read_response(&mut stream).await;
    assert_eq!((status, header(&head, "connection")), (413, Some("close")));
    // Beyond what is discarded (64 MiB): at once too.
    let mut stream = connect(&server).await;
    let head = "POST /v1/jobs HTTP/1.1\r\nHost: gnrad\r\nContent-Type: text/plain\r\nContent-Length: 100000000\r\n\r\n";
    stream.write_all(head.as_bytes()).await.unwrap();
    assert_eq!(read_response(&mut stream).await.0, 413);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_with_a_half_sent_request_held_open_returns_within_the_deadline_and_requeues_the_job() {
    let long = Duration::from_secs(60);
    let config = Config { header_timeout: long, body_timeout: long, idle_timeout: long, ..config("shutdown") };
    let data = config.data_dir.clone();
    let deadline = config.shutdown_timeout;
    let server = Server::start(config).await;
    let id = submit(&server, &endless_scene()).await;
    wait_for(&server, &id, Duration::from_secs(30), status_is("running")).await;
    // One request with half its headers, one with half its body: neither ever finishes.
    let mut half_head = connect(&server).await;
    half_head.write_all(b"POST /v1/jobs HTTP/1.1\r\nHost: gnrad\r\nContent-Le").await.unwrap();
    let mut half_body = half_sent_body(&server, 1000, 10).await;
    tokio::time::sleep(Duration::from_millis(200)).await;

    let asked = Instant::now();
    server.stop().await;
    let took = asked.elapsed();
    assert!(took < deadline + Duration::from_secs(2), "shutdown took {took:?} with a deadline of {deadline:?}");
    println!("shutdown with two half-sent requests took {took:?} (deadline {deadline:?})");
    for stream in [&mut half_head, &mut half_body] {
        assert_eq!(read_until_closed(stream, Duration::from_secs(2)).await.1, End::Closed);
    }
    // The interrupted job is back in the queue, as the store holds it (read directly: a
    // restart would requeue it by itself).
    let store = SqliteBackend::open(&data).unwrap();
    let job = store.get(id.parse().unwrap()).unwrap().unwrap();
    assert_eq!((job.status, job.attempts), (Status::Queued, 1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lowercase_bearer_scheme_is_accepted_and_a_wrong_token_is_not() {
    let server = Server::start(Config { token: Some("s3cret".into()), ..config("bearer") }).await;
    for value in ["Bearer s3cret", "bearer s3cret", "BEARER s3cret", "bEaReR   s3cret"] {
        let r = server.get("/v1/jobs").header("Authorization", value).send().await.unwrap();
        assert_eq!(r.status(), 200, "{value}");
    }
    for value in ["bearer wrong", "bearer s3cre", "Basic s3cret", "bearers3cret", "s3cret", ""] {
        let r = server.get("/v1/jobs").header("Authorization", value).send().await.unwrap();
        assert_eq!(r.status(), 401, "{value:?}");
        assert_eq!(r.json().await["code"], "unauthorized");
    }
    assert_eq!(server.get("/v1/jobs").send().await.unwrap().status(), 401);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn non_canonical_spellings_of_a_job_id_are_404() {
    let server = Server::start(config("uuid-spellings")).await;
    let id = submit(&server, &scene("twopatch.gn")).await;
    wait_for(&server, &id, Duration::from_secs(60), finished).await;
    assert_eq!(server.get(&format!("/v1/jobs/{id}")).send().await.unwrap().status(), 200);
    assert_eq!(server.get(&format!("/v1/jobs/{id}/image.png")).send().await.unwrap().status(), 200);
    let simple = id.replace('-', "");
    let spellings = [
        id.to_ascii_uppercase(),
        simple.clone(),
        format!("%7B{id}%7D"),
        format!("urn:uuid:{id}"),
        simple.to_uppercase(),
    ];
    for other in &spellings {
        for (method, path) in [
            ("GET", format!("/v1/jobs/{other}")),
            ("GET", format!("/v1/jobs/{other}/events")),
            ("GET", format!("/v1/jobs/{other}/image.png")),
            ("GET", format!("/v1/jobs/{other}/frames/latest.png")),
            ("POST", format!("/v1/jobs/{other}/cancel")),
            ("DELETE", format!("/v1/jobs/{other}")),
        ] {
            let r = server.request(method, &path).send().await.unwrap();
            assert_eq!(r.status(), 404, "{method} {path}");
        }
    }
    // The job is still there under its one spelling.
    assert_eq!(server.get(&format!("/v1/jobs/{id}")).send().await.unwrap().status(), 200);
    server.stop().await;
}

/// CPU time (user and system, in clock ticks) the process has used so far.
#[cfg(target_os = "linux")]
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat[stat.rfind(')').unwrap() + 1..].split_whitespace().collect();
    fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap()
}

#[cfg(target_os = "linux")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn accept_errors_back_off_and_are_logged_once_per_burst() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    // A node with few file descriptors: about 18 connections exhaust them.
    let data = temp_dir("emfile");
    let script = "ulimit -n 32 && exec \"$0\" serve --addr 127.0.0.1:0 --node-id emfile --workers 1 --data \"$1\"";
    let mut child = Command::new("sh")
        .args(["-c", script, env!("CARGO_BIN_EXE_gnrad")])
        .arg(&data)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (lines, logged) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let addr = loop {
        let line = logged.recv_timeout(Duration::from_secs(60)).expect("the node starts");
        if let Some(rest) = line.split("gnrad serving").nth(1) {
            break rest.split_whitespace().find_map(|w| w.strip_prefix("addr=")).unwrap().to_string();
        }
    };
    let mut held = Vec::new();
    for _ in 0..40 {
        held.push(TcpStream::connect(&addr).await.unwrap());
    }
    let before = cpu_ticks(child.id());
    tokio::time::sleep(Duration::from_secs(2)).await;
    let used = cpu_ticks(child.id()) - before;
    assert!(used < 40, "{used} ticks of CPU in 2 s while out of file descriptors: the accept loop spins");
    println!("out of file descriptors for 2 s, the node used {used} clock ticks of CPU");
    // The node still answers (closing its longest-waiting connections to make room).
    let started = Instant::now();
    let mut stream = TcpStream::connect(&addr).await.unwrap();
    assert_eq!(get(&mut stream, "/healthz").await.0, 200);
    println!("/healthz answered in {:?} behind {} connections at the descriptor limit", started.elapsed(), held.len());
    let _ = child.kill();
    let _ = child.wait();
    let warnings = logged.try_iter().filter(|l| l.contains("cannot accept connections")).count();
    assert_eq!(warnings, 1, "one warning for the burst of accept errors");
}
