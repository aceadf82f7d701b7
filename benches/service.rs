//! Service benchmark, measured from outside: the real `gnrad serve` runs in a process of
//! its own, and this process is its client.
//!
//! 1. Status-poll latency while two workers solve long jobs: 16 concurrent pollers on
//!    one running job, then the same with 1,000 event streams open on it (read by a
//!    second process, this bench run again as their client); once with the solver
//!    threads at the default `--solver-nice`, once with `--solver-nice 0`. The target is
//!    a p99 under 20 ms.
//! 2. Jobs per second for a small scene.
//!
//!     cargo bench --bench service

#[path = "../tests/common/mod.rs"]
mod common;

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use common::{finished, job, scene, status_is, submit, temp_dir, wait_for, Client, Node};
use gnrad::service::Config;

const WORKERS: usize = 2;
const POLLERS: usize = 16;
const STREAMS: usize = 1000;
const POLL_FOR: Duration = Duration::from_secs(5);
const TARGET_P99_MS: f64 = 20.0;
/// Set to an event-stream URL, the bench is the stream clients' process instead.
const STREAM_CLIENTS: &str = "GNRAD_BENCH_STREAM_CLIENTS";

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    if let Ok(url) = std::env::var(STREAM_CLIENTS) {
        return stream_clients(&url).await;
    }
    for nice in [Config::default().solver_nice, 0] {
        latency_while_solving(nice).await;
    }
    throughput().await;
}

/// Starts `gnrad serve` with a fresh data directory.
async fn start(name: &str, args: &[&str]) -> (Node, std::path::PathBuf) {
    let data = temp_dir(name);
    let mut all = vec!["--data", data.to_str().expect("a UTF-8 temporary path")];
    all.extend_from_slice(args);
    let args: Vec<String> = all.iter().map(|a| a.to_string()).collect();
    let name = name.to_string();
    let node = tokio::task::spawn_blocking(move || {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        Node::start(&name, &args)
    });
    (node.await.expect("gnrad starts"), data)
}

async fn stop(node: Node, data: std::path::PathBuf) {
    tokio::task::spawn_blocking(move || node.stop()).await.expect("gnrad stops");
    let _ = std::fs::remove_dir_all(data);
}

async fn latency_while_solving(nice: u32) {
    let workers = WORKERS.to_string();
    let nice_arg = nice.to_string();
    let streams_arg = (2 * STREAMS).to_string();
    // Room for every stream and poller on top of the default connection limit's idle share.
    let connections_arg = (4 * STREAMS).to_string();
    let args = [
        "--workers",
        &workers,
        "--solver-nice",
        &nice_arg,
        "--max-event-streams",
        &streams_arg,
        "--max-connections",
        &connections_arg,
    ];
    let (node, data) = start("bench-latency", &args).await;
    let base = node.base.clone();
    let long = scene("cornell.gn").replace("threshold 0.01", "threshold 0.0000001");
    let mut busy = Vec::new();
    for _ in 0..WORKERS {
        busy.push(submit(&base, &long).await);
    }
    for id in &busy {
        wait_for(&base, id, Duration::from_secs(60), status_is("running")).await;
    }
    let target = format!("{base}/v1/jobs/{}", busy[0]);
    let setting = format!("--solver-nice {nice}");

    let pid = node.pid();
    let quiet = poll(&target, pid).await;
    report(&format!("{WORKERS} workers solving, {setting}"), &quiet);

    let streams = StreamClients::start(&format!("{target}/events"));
    let before = streams.events();
    let start = Instant::now();
    let mut loaded = poll(&target, pid).await;
    let rate = (streams.events() - before) as f64 / start.elapsed().as_secs_f64();
    loaded.cpu.streams = Some(process_cpu(streams.child.id()) - streams.cpu_at_start);
    report(
        &format!("{WORKERS} workers solving, {STREAMS} event streams open ({rate:.0} events/s), {setting}"),
        &loaded,
    );
    streams.stop();

    for id in &busy {
        let _ = Client::new().post(format!("{base}/v1/jobs/{id}/cancel")).send().await;
    }
    stop(node, data).await;
}

/// The process of the event streams' clients.
struct StreamClients {
    child: Child,
    /// Events its clients have read, as it last said.
    events: Arc<AtomicU64>,
    cpu_at_start: f64,
}

impl StreamClients {
    /// Starts `STREAMS` clients following `url`, in a process of their own; returns once
    /// each has had its first event.
    fn start(url: &str) -> StreamClients {
        let exe = std::env::current_exe().expect("the bench's own path");
        let mut child = Command::new(exe)
            .env(STREAM_CLIENTS, url)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("the stream clients start");
        let stdout = child.stdout.take().expect("stdout is piped");
        let (events, (connected, ready)) = (Arc::new(AtomicU64::new(0)), mpsc::channel());
        let counted = events.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                match line.strip_prefix("events ") {
                    Some(n) => counted.store(n.parse().unwrap_or(0), Ordering::Relaxed),
                    None if line == "connected" => {
                        let _ = connected.send(());
                    }
                    None => println!("{line}"),
                }
            }
        });
        ready.recv_timeout(Duration::from_secs(120)).expect("the event streams open");
        let cpu_at_start = process_cpu(child.id());
        StreamClients { child, events, cpu_at_start }
    }

    fn events(&self) -> u64 {
        self.events.load(Ordering::Relaxed)
    }

    /// Closes its stdin, on which it ends, and waits for it.
    fn stop(mut self) {
        drop(self.child.stdin.take());
        let _ = self.child.wait();
    }
}

/// The stream clients' process: `STREAMS` clients following `url`. Says `connected` once
/// each has had its first event, then every 100 ms `events N`, the events read so far;
/// ends when its stdin closes.
async fn stream_clients(url: &str) {
    let events = Arc::new(AtomicU64::new(0));
    let _streams = open_streams(url, &events).await;
    println!("connected");
    tokio::task::spawn_blocking(|| {
        let mut rest = Vec::new();
        let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut rest);
        std::process::exit(0);
    });
    loop {
        println!("events {}", events.load(Ordering::Relaxed));
        let _ = std::io::stdout().flush();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// `STREAMS` clients following `url`, each counting the events it reads into `events`;
/// returns once every one has had its first event.
async fn open_streams(url: &str, events: &Arc<AtomicU64>) -> Vec<tokio::task::JoinHandle<()>> {
    let connected = Arc::new(AtomicU64::new(0));
    let streams: Vec<_> = (0..STREAMS)
        .map(|_| {
            let (url, events, connected) = (url.to_string(), events.clone(), connected.clone());
            tokio::spawn(async move {
                let r = Client::new().get(url).send().await.expect("the event stream opens");
                assert_eq!(r.status(), 200, "an event stream was refused");
                let mut stream = r.events();
                let mut first = true;
                while let Ok(Some(_)) = stream.next_event(Duration::from_secs(60)).await {
                    if std::mem::take(&mut first) {
                        connected.fetch_add(1, Ordering::Relaxed);
                    }
                    events.fetch_add(1, Ordering::Relaxed);
                }
            })
        })
        .collect();
    let deadline = Instant::now() + Duration::from_secs(60);
    while connected.load(Ordering::Relaxed) < STREAMS as u64 {
        assert!(Instant::now() < deadline, "{} of {STREAMS} streams connected", connected.load(Ordering::Relaxed));
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    streams
}

/// What a run of pollers measured: every request's latency, sorted, and the CPU time
/// the server (process `pid`) and this client used meanwhile.
struct Polls {
    latencies: Vec<Duration>,
    cpu: Cpu,
}

/// `POLLERS` clients, each on a keep-alive connection of its own, GETting `url` in a
/// loop for `POLL_FOR`.
async fn poll(url: &str, pid: u32) -> Polls {
    let before = Cpu::now(pid);
    let start = Instant::now();
    let pollers: Vec<_> = (0..POLLERS)
        .map(|_| {
            let url = url.to_string();
            tokio::spawn(async move {
                let client = Client::new();
                let mut latencies = Vec::new();
                while start.elapsed() < POLL_FOR {
                    let t = Instant::now();
                    let r = client.get(url.clone()).send().await.expect("the status poll answers");
                    assert_eq!(r.status(), 200);
                    r.bytes().await.expect("a status body");
                    latencies.push(t.elapsed());
                }
                latencies
            })
        })
        .collect();
    let mut all = Vec::new();
    for p in pollers {
        all.extend(p.await.expect("a poller"));
    }
    all.sort();
    Polls { latencies: all, cpu: Cpu::now(pid).since(before) }
}

/// CPU seconds used by the server's solver threads (its workers, their solve pools and
/// frame threads), by the rest of the server (the HTTP runtime, store reads, logging), by
/// the pollers (this process), and by the stream clients' process, if any.
#[derive(Clone, Copy, Default)]
struct Cpu {
    solver: f64,
    http: f64,
    client: f64,
    streams: Option<f64>,
}

impl Cpu {
    fn now(pid: u32) -> Cpu {
        let mut cpu = Cpu { client: thread_cpu("/proc/self/stat").unwrap_or(0.0), ..Cpu::default() };
        for task in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
            let name = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
            let used = thread_cpu(&task.path().join("stat").to_string_lossy()).unwrap_or(0.0);
            if name.starts_with("gnrad-worker") || name.trim() == "gnrad-frames" {
                cpu.solver += used;
            } else {
                cpu.http += used;
            }
        }
        cpu
    }

    fn since(self, before: Cpu) -> Cpu {
        Cpu {
            solver: self.solver - before.solver,
            http: self.http - before.http,
            client: self.client - before.client,
            streams: None,
        }
    }
}

/// CPU seconds process `pid` has used.
fn process_cpu(pid: u32) -> f64 {
    thread_cpu(&format!("/proc/{pid}/stat")).unwrap_or(0.0)
}

/// User and system CPU seconds in a `stat` file of /proc (fields 14 and 15).
fn thread_cpu(stat: &str) -> Option<f64> {
    let stat = std::fs::read_to_string(stat).ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / clock_ticks())
}

fn clock_ticks() -> f64 {
    #[cfg(unix)]
    // SAFETY: sysconf reads a constant of the system.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    #[cfg(not(unix))]
    let ticks = 100;
    if ticks > 0 {
        ticks as f64
    } else {
        100.0
    }
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize].as_secs_f64() * 1e3
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map_or_else(|_| "?".into(), |l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

fn report(what: &str, polls: &Polls) {
    let latencies = &polls.latencies;
    let p99 = percentile(latencies, 0.99);
    let share = |seconds: f64| 100.0 * seconds / POLL_FOR.as_secs_f64();
    println!(
        "poll GET /v1/jobs/{{id}}, {POLLERS} pollers, {what}: {} requests in {:.0} s, p50 {:.2} ms, p99 {p99:.2} ms{}, max {:.2} ms; \
         CPU (% of a core): server HTTP {:.0}, solvers {:.0}, pollers {:.0}{}; load {}",
        latencies.len(),
        POLL_FOR.as_secs_f64(),
        percentile(latencies, 0.5),
        if p99 < TARGET_P99_MS { "" } else { " (over the 20 ms target)" },
        percentile(latencies, 1.0),
        share(polls.cpu.http),
        share(polls.cpu.solver),
        share(polls.cpu.client),
        polls.cpu.streams.map_or_else(String::new, |s| format!(", stream clients {:.0}", share(s))),
        load()
    );
}

/// Many small jobs (the two-patch scene, 1 x 1 + 3 x 3 patches, 64 x 64) through every
/// worker.
async fn throughput() {
    let (node, data) = start("bench-throughput", &[]).await;
    let base = node.base.clone();
    let small = scene("twopatch.gn").replace("subdivide 9 9", "subdivide 3 3").replace("size 101 101", "size 64 64");
    let n = 200;
    let start = Instant::now();
    let mut ids = Vec::new();
    for _ in 0..n {
        ids.push(submit(&base, &small).await);
    }
    for id in &ids {
        while !finished(&job(&base, id).await) {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let s = start.elapsed().as_secs_f64();
    println!(
        "throughput: {n} small jobs submitted and finished in {s:.2} s: {:.0} jobs/s (load {})",
        n as f64 / s,
        load()
    );
    stop(node, data).await;
}
