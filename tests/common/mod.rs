//! Running the real `gnrad` binary as a service node, for tests of restarts and of
//! several nodes sharing one database.

#![allow(dead_code)]

pub mod conformance;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use reqwest::header::CONTENT_TYPE;
use serde_json::Value;

pub struct Node {
    pub base: String,
    child: Child,
    pub name: String,
}

impl Node {
    /// Starts `gnrad serve` on a free port with `args`, and waits until it serves.
    pub fn start(name: &str, args: &[&str]) -> Node {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gnrad"))
            .arg("serve")
            .args(["--addr", "127.0.0.1:0", "--node-id", name])
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("gnrad starts");
        let stderr = child.stderr.take().expect("stderr is piped");
        let (tx, rx) = mpsc::channel();
        let label = name.to_string();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(rest) = line.split("gnrad serving").nth(1) {
                    if let Some(addr) = rest.split_whitespace().find_map(|w| w.strip_prefix("addr=")) {
                        let _ = tx.send(addr.to_string());
                    }
                }
                if std::env::var_os("GNRAD_TEST_LOGS").is_some() {
                    eprintln!("[{label}] {line}");
                }
            }
        });
        let addr = rx.recv_timeout(Duration::from_secs(60)).expect("the node reports its address");
        Node { base: format!("http://{addr}"), child, name: name.to_string() }
    }

    /// `kill -9`: no shutdown, no cleanup.
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn stop(mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                assert!(status.success(), "{} exited with {status}", self.name);
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        panic!("{} did not stop on SIGTERM", self.name);
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn client() -> reqwest::Client {
    reqwest::Client::new()
}

pub async fn json(r: reqwest::Response) -> Value {
    let bytes = r.bytes().await.expect("a body");
    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&bytes)))
}

pub async fn submit(base: &str, script: &str) -> String {
    let r = client()
        .post(format!("{base}/v1/jobs"))
        .header(CONTENT_TYPE, "text/plain")
        .body(script.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    json(r).await["id"].as_str().unwrap().to_string()
}

pub async fn job(base: &str, id: &str) -> Value {
    json(client().get(format!("{base}/v1/jobs/{id}")).send().await.unwrap()).await
}

/// Polls until `done(job)` holds.
pub async fn wait_for(base: &str, id: &str, timeout: Duration, done: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        let j = job(base, id).await;
        if done(&j) {
            return j;
        }
        assert!(start.elapsed() < timeout, "job {id} did not get there in {timeout:?}: {j}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

pub fn finished(j: &Value) -> bool {
    matches!(j["status"].as_str(), Some("succeeded" | "failed" | "canceled"))
}

pub fn scene(name: &str) -> String {
    std::fs::read_to_string(Path::new("scenes").join(name)).unwrap()
}

/// A solve of a few seconds: long enough to be interrupted mid-way.
pub fn long_scene() -> String {
    scene("cornell.gn").replace("set walls 16", "set walls 24").replace("threshold 0.01", "threshold 0.004")
}

/// A solve that runs until cancelled.
pub fn endless_scene() -> String {
    scene("cornell.gn").replace("set walls 16", "set walls 30").replace("threshold 0.01", "threshold 0.0000001")
}

pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gnrad-{name}-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
pub mod solve;
