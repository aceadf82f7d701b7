//! Health that tells the truth: `/healthz` says the process is up, `/readyz` that this
//! node can take and run jobs (its store answers and takes writes), `/metrics` answers
//! with what the node knows even while its store is away; a damaged or emptied store is
//! refused at start; and the finished-jobs counter never falls.
//!
//! The PostgreSQL tests need `GNRAD_TEST_DATABASE_URL` and skip loudly without it (see
//! tests/postgres.rs); the full-disk test mounts a small tmpfs and skips loudly where it
//! cannot (it needs root).

mod common;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use gnrad::service::Config;

fn config(name: &str) -> Config {
    Config { workers: 1, ..fresh_config(name) }
}

/// `GET path`: its status and body.
async fn get(api: &(impl Api + ?Sized), path: &str) -> (u16, String) {
    let r = api.client().get(format!("{}{path}", api.base())).send().await.expect("the server answers");
    let status = r.status();
    (status, r.text().await.expect("a body"))
}

/// Polls `/readyz` until it answers `status` (the probe's answer is kept for a second).
async fn readyz_until(api: &(impl Api + ?Sized), status: u16) -> Response {
    let started = Instant::now();
    loop {
        let r = api.client().get(format!("{}/readyz", api.base())).send().await.expect("the server answers");
        if r.status() == status {
            return r;
        }
        assert!(started.elapsed() < Duration::from_secs(20), "/readyz did not turn {status} (it is {})", r.status());
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Asserts a 503 problem from `/readyz` with `code` and a Retry-After.
async fn assert_not_ready(r: Response, code: &str) -> String {
    assert_eq!(r.status(), 503);
    assert!(r.headers().contains_key("retry-after"), "a Retry-After");
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    let problem = json(r).await;
    assert_eq!(problem["code"], code, "{problem}");
    problem["detail"].as_str().expect("a detail").to_string()
}

async fn assert_alive(api: &(impl Api + ?Sized)) {
    assert_eq!(get(api, "/healthz").await, (200, "ok\n".to_string()), "/healthz stays 200");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_answers_503_while_the_store_refuses_writes_and_200_again_after() {
    let config = config("readyz-locked");
    let database = config.data_dir.join("gnrad.sqlite3");
    let server = Server::start(config).await;
    assert_eq!(get(&server, "/readyz").await, (200, "ready\n".to_string()));

    // Another process takes the database's write lock and keeps it.
    let other = rusqlite::Connection::open(&database).unwrap();
    other.execute_batch("BEGIN IMMEDIATE").unwrap();
    // The probe finds the lock, or waits behind a worker that does.
    let detail = assert_not_ready(readyz_until(&server, 503).await, "store_unavailable").await;
    assert!(detail.contains("locked") || detail.contains("did not answer"), "{detail}");
    assert_alive(&server).await;
    let (status, metrics) = get(&server, "/metrics").await;
    assert_eq!(status, 200, "{metrics}");

    other.execute_batch("ROLLBACK").unwrap();
    readyz_until(&server, 200).await;
    assert_alive(&server).await;
    server.stop().await;
}

/// A small tmpfs, unmounted on drop; `None` where this process may not mount one.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    fn mount(name: &str, megabytes: u32) -> Option<Tmpfs> {
        let dir = temp_dir(name);
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={megabytes}m"), "tmpfs"])
            .arg(&dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !mounted {
            eprintln!("\n*** SKIPPED {name}: cannot mount a tmpfs here (it needs root) ***\n");
            let _ = std::fs::remove_dir(&dir);
            return None;
        }
        Some(Tmpfs { dir })
    }

    /// Writes a file until the filesystem is full.
    fn fill(&self) -> PathBuf {
        let path = self.dir.join("filler");
        let mut file = std::fs::File::create(&path).unwrap();
        let block = vec![0x5a_u8; 1 << 20];
        while file.write_all(&block).is_ok() {}
        let _ = file.sync_all();
        path
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
        let _ = std::fs::remove_dir(&self.dir);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_answers_503_disk_full_on_a_full_disk_and_200_once_space_is_freed() {
    let Some(disk) = Tmpfs::mount("readyz-disk-full", 64) else { return };
    let config = Config { workers: 1, data_dir: disk.dir.join("data"), ..Config::default() };
    let server = Server::start(config).await;
    assert_eq!(get(&server, "/readyz").await, (200, "ready\n".to_string()));

    let filler = disk.fill();
    let detail = assert_not_ready(readyz_until(&server, 503).await, "disk_full").await;
    assert!(detail.contains("free on the filesystem"), "{detail}");
    assert_alive(&server).await;

    std::fs::remove_file(filler).unwrap();
    readyz_until(&server, 200).await;
    assert_alive(&server).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_and_metrics_tell_the_truth_while_postgres_is_away() {
    let made = tokio::task::spawn_blocking(|| fresh_database("readyz_while_postgres_is_away")).await.unwrap();
    let Some(url) = made else { return };
    let (relay, relayed) = Relay::before(&url).await;
    let server = Server::start(Config { workers: 1, database_url: Some(relayed), ..Config::default() }).await;
    let id = submit(&server, &scene("twopatch.gn")).await;
    wait_for(&server, &id, Duration::from_secs(60), status_is("succeeded")).await;
    assert_eq!(get(&server, "/readyz").await, (200, "ready\n".to_string()));
    let (_, metrics) = get(&server, "/metrics").await;
    assert!(metrics.contains("gnrad_store_up 1\n"), "{metrics}");

    relay.set_open(false);
    assert_not_ready(readyz_until(&server, 503).await, "store_unavailable").await;
    assert_alive(&server).await;
    let (status, metrics) = get(&server, "/metrics").await;
    assert_eq!(status, 200, "/metrics answers while the database is away: {metrics}");
    assert!(metrics.contains("gnrad_store_up 0\n"), "{metrics}");
    assert!(metrics.contains("gnrad_workers 1\n"), "{metrics}");
    assert!(metrics.contains("gnrad_solve_seconds_count 1\n"), "{metrics}");
    assert!(metrics.contains("gnrad_jobs_finished_total{status=\"succeeded\"} 1\n"), "{metrics}");
    assert!(
        !metrics.lines().any(|l| l.starts_with("gnrad_queue_depth ")),
        "the store's gauges are left out: {metrics}"
    );

    relay.set_open(true);
    readyz_until(&server, 200).await;
    let (_, metrics) = get(&server, "/metrics").await;
    assert!(metrics.contains("gnrad_store_up 1\n"), "{metrics}");
    assert!(metrics.contains("gnrad_queue_depth 0\n"), "{metrics}");
    server.stop().await;
}

/// Polls `/readyz` until its problem's code is `code`, and returns its detail.
async fn readyz_until_code(api: &(impl Api + ?Sized), code: &str) -> String {
    let started = Instant::now();
    loop {
        let r = readyz_until(api, 503).await;
        let retry_after = r.headers().contains_key("retry-after");
        let problem = json(r).await;
        if problem["code"] == code {
            assert!(retry_after, "a Retry-After: {problem}");
            return problem["detail"].as_str().expect("a detail").to_string();
        }
        assert!(started.elapsed() < Duration::from_secs(20), "/readyz never said {code}: {problem}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Runs each of `sql` on `url`'s database, then closes every other session on it, so the
/// node's next connection sees what they set.
fn alter_and_reconnect(url: &str, sql: &[String]) {
    let db = url.rsplit_once('/').expect("a database URL ends in /DBNAME").1.to_string();
    let mut admin = postgres::Client::connect(url, postgres::NoTls).expect("the test database answers");
    for statement in sql {
        admin.batch_execute(statement).unwrap();
    }
    admin
        .execute(
            "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = $1 AND pid <> pg_backend_pid()",
            &[&db],
        )
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_names_a_read_only_postgres_database_and_recovers() {
    let made = tokio::task::spawn_blocking(|| fresh_database("readyz_read_only_postgres")).await.unwrap();
    let Some(url) = made else { return };
    let server = Server::start(Config { workers: 1, database_url: Some(url.clone()), ..Config::default() }).await;
    assert_eq!(get(&server, "/readyz").await, (200, "ready\n".to_string()));
    let db = url.rsplit_once('/').unwrap().1.to_string();

    let (u, set) = (url.clone(), [format!("ALTER DATABASE {db} SET default_transaction_read_only = on")]);
    tokio::task::spawn_blocking(move || alter_and_reconnect(&u, &set)).await.unwrap();
    let detail = readyz_until_code(&server, "store_read_only").await;
    assert!(detail.contains("read-only"), "{detail}");
    assert_alive(&server).await;

    // The admin session starts read-only too, until it says otherwise.
    let reset = [
        "SET default_transaction_read_only = off".to_string(),
        format!("ALTER DATABASE {db} RESET default_transaction_read_only"),
    ];
    tokio::task::spawn_blocking(move || alter_and_reconnect(&url, &reset)).await.unwrap();
    readyz_until(&server, 200).await;
    server.stop().await;
}

/// A data directory with a store that has held jobs, left as `stop` leaves it.
async fn used_data_dir(name: &str, stop: fn(Node)) -> PathBuf {
    let data = temp_dir(name);
    let node = Node::start(name, &["--data", data.to_str().unwrap(), "--workers", "1"]);
    for _ in 0..3 {
        let id = submit(&node.base, &scene("twopatch.gn")).await;
        wait_for(&node.base, &id, Duration::from_secs(60), status_is("succeeded")).await;
    }
    stop(node);
    data
}

fn refused_with(data: &Path, words: &[&str]) -> String {
    let data = data.to_str().expect("a UTF-8 temporary path");
    // It exits non-zero, having printed why.
    let stderr = node::refused_start("refused", &["--workers", "1", "--data", data]);
    let error = stderr.lines().find(|l| l.starts_with("error: ")).unwrap_or_else(|| panic!("an error line:\n{stderr}"));
    for word in words {
        assert!(error.contains(word), "`{word}` in: {error}");
    }
    error.to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupt_sqlite_file_refuses_to_start_with_the_reason() {
    // The second half of the file overwritten (the jobs' images, which nothing reads at
    // start): SQLite's check finds it.
    let data = used_data_dir("corrupt-pages", Node::stop).await;
    let database = data.join("gnrad.sqlite3");
    let mut bytes = std::fs::read(&database).unwrap();
    let page = 4096;
    assert!(bytes.len() >= 8 * page, "a database of several pages");
    let half = bytes.len() / page / 2 * page;
    for b in &mut bytes[half..] {
        *b = 0xa5;
    }
    std::fs::write(&database, &bytes).unwrap();
    refused_with(&data, &["gnrad.sqlite3 is damaged", "SQLite's check found", "Restore", "empty store"]);

    // Not a database at all: its header is gone.
    for b in &mut bytes[..100] {
        *b = 0xa5;
    }
    std::fs::write(&database, &bytes).unwrap();
    refused_with(&data, &["gnrad.sqlite3 is damaged", "not a database", "gnrad-data.json"]);
    let _ = std::fs::remove_dir_all(data);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_used_data_dir_whose_database_was_removed_or_truncated_refuses_to_start() {
    let data = used_data_dir("database-removed", Node::stop).await;
    let database = data.join("gnrad.sqlite3");
    let saved = std::fs::read(&database).unwrap();

    std::fs::remove_file(&database).unwrap();
    refused_with(&data, &["gnrad.sqlite3 is missing", "gnrad-data.json", "Restore", "remove"]);
    assert!(!database.exists(), "the refusal creates no empty database");

    std::fs::write(&database, b"").unwrap();
    refused_with(&data, &["gnrad.sqlite3 is empty", "gnrad-data.json"]);

    // Another store's database in its place.
    let other = used_data_dir("database-other", Node::stop).await;
    std::fs::copy(other.join("gnrad.sqlite3"), &database).unwrap();
    refused_with(&data, &["belongs to another store", "gnrad-data.json"]);

    // Put back, it starts with its jobs.
    std::fs::write(&database, saved).unwrap();
    let node = Node::start("database-back", &["--data", data.to_str().unwrap()]);
    let page = json(client().get(format!("{}/v1/jobs", node.base)).send().await.unwrap()).await;
    assert_eq!(page["jobs"].as_array().map(Vec::len), Some(3), "{page}");
    node.kill();
    let _ = std::fs::remove_dir_all(data);
    let _ = std::fs::remove_dir_all(other);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_used_data_dir_whose_wal_was_deleted_after_kill_9_refuses_to_start() {
    let data = used_data_dir("wal-deleted", Node::kill).await;
    let wal = data.join("gnrad.sqlite3-wal");
    assert!(wal.exists() && data.join("gnrad.sqlite3-shm").exists(), "kill -9 leaves the WAL and its index");
    std::fs::remove_file(&wal).unwrap();
    refused_with(&data, &["gnrad.sqlite3-shm is there but", "gnrad.sqlite3-wal is not", "delete"]);
    let _ = std::fs::remove_dir_all(data);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn removing_the_marker_accepts_an_empty_store_in_a_used_data_dir() {
    let data = used_data_dir("marker-removed", Node::stop).await;
    for file in ["gnrad.sqlite3", "gnrad.sqlite3-wal", "gnrad.sqlite3-shm"] {
        let _ = std::fs::remove_file(data.join(file));
    }
    refused_with(&data, &["is missing"]);
    std::fs::remove_file(data.join("gnrad-data.json")).unwrap();
    let node = Node::start("marker-removed", &["--data", data.to_str().unwrap()]);
    let page = json(client().get(format!("{}/v1/jobs", node.base)).send().await.unwrap()).await;
    assert_eq!(page["jobs"].as_array().map(Vec::len), Some(0), "an empty store: {page}");
    assert!(data.join("gnrad-data.json").exists(), "the new store has its marker");
    node.kill();
    // The new store is a used one in its turn.
    for file in ["gnrad.sqlite3", "gnrad.sqlite3-wal", "gnrad.sqlite3-shm"] {
        let _ = std::fs::remove_file(data.join(file));
    }
    refused_with(&data, &["is missing"]);
    let _ = std::fs::remove_dir_all(data);
}

/// `gnrad_jobs_finished_total{status=...}` in the exposition.
fn finished_total(metrics: &str, status: &str) -> Option<u64> {
    let prefix = format!("gnrad_jobs_finished_total{{status=\"{status}\"}} ");
    metrics.lines().find_map(|l| l.strip_prefix(&prefix)).and_then(|n| n.parse().ok())
}

/// Polls `/metrics` until `status`'s finished count is `n` (a job is counted just after
/// the store shows it finished).
async fn finished_reaches(server: &Server, status: &str, n: u64) -> String {
    let started = Instant::now();
    loop {
        let (_, metrics) = get(server, "/metrics").await;
        if finished_total(&metrics, status) == Some(n) {
            return metrics;
        }
        assert!(started.elapsed() < Duration::from_secs(20), "{status} never reached {n}:\n{metrics}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_finished_jobs_counter_does_not_decrease_after_a_delete() {
    let server = Server::start(config("finished-counter")).await;
    let done = submit(&server, &scene("twopatch.gn")).await;
    wait_for(&server, &done, Duration::from_secs(60), status_is("succeeded")).await;
    // With the one worker busy, a second job waits: canceling it finishes it here.
    let running = submit(&server, &endless_scene()).await;
    wait_for(&server, &running, Duration::from_secs(60), status_is("running")).await;
    let queued = submit(&server, &scene("twopatch.gn")).await;
    for id in [&queued, &running] {
        assert_eq!(server.post(&format!("/v1/jobs/{id}/cancel")).send().await.unwrap().status(), 200);
        wait_for(&server, id, Duration::from_secs(60), status_is("canceled")).await;
    }
    // Cancelling again (it is idempotent) ends nothing, and counts nothing.
    for id in [&queued, &running, &queued] {
        assert_eq!(server.post(&format!("/v1/jobs/{id}/cancel")).send().await.unwrap().status(), 200);
    }
    finished_reaches(&server, "succeeded", 1).await;
    let metrics = finished_reaches(&server, "canceled", 2).await;
    assert_eq!(finished_total(&metrics, "canceled"), Some(2), "{metrics}");
    assert!(metrics.contains("gnrad_jobs{status=\"succeeded\"} 1\n"), "{metrics}");

    for id in [&done, &queued, &running] {
        assert_eq!(server.delete(&format!("/v1/jobs/{id}")).send().await.unwrap().status(), 204);
    }
    let (_, metrics) = get(&server, "/metrics").await;
    assert_eq!(finished_total(&metrics, "succeeded"), Some(1), "{metrics}");
    assert_eq!(finished_total(&metrics, "canceled"), Some(2), "{metrics}");
    assert_eq!(finished_total(&metrics, "failed"), Some(0), "{metrics}");
    // The store's numbers are gauges, and fall.
    assert!(metrics.contains("gnrad_jobs{status=\"succeeded\"} 0\n"), "{metrics}");
    assert!(metrics.contains("gnrad_jobs{status=\"canceled\"} 0\n"), "{metrics}");
    server.stop().await;
}
