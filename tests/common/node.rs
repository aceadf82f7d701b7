//! The real `gnrad` binary as a service node, for tests of restarts and of several
//! nodes sharing one database.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub struct Node {
    pub base: String,
    child: Child,
    pub name: String,
}

impl Node {
    /// Starts `gnrad serve` on a free port with `args`, and waits until it serves.
    pub fn start(name: &str, args: &[&str]) -> Node {
        let mut child = spawn_serve(name, args);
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

    /// The process id of the node.
    pub fn pid(&self) -> u32 {
        self.child.id()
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

/// `gnrad serve` as `name` on a free port with `args`, its stderr piped.
fn spawn_serve(name: &str, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_gnrad"))
        .arg("serve")
        .args(["--addr", "127.0.0.1:0", "--node-id", name])
        .args(args)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("gnrad starts")
}

/// Runs `gnrad serve` as `name` with `args` where it must refuse to start, and returns
/// what it printed; panics if it is still running after 30 s (it started serving).
pub fn refused_start(name: &str, args: &[&str]) -> String {
    let mut child = spawn_serve(name, args);
    let mut stderr = child.stderr.take().expect("stderr is piped");
    let printed = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut text);
        text
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Ok(Some(status)) = child.try_wait() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{name} started, where it should have refused: {}", printed.join().unwrap_or_default());
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = printed.join().unwrap_or_default();
    assert!(!status.success(), "{name} exited with {status}: {text}");
    text
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
