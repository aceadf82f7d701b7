//! Service benchmark: status-poll latency while every worker is solving, and jobs per
//! second for a small scene. Runs the real server in-process on 127.0.0.1:0.
//!
//!     cargo bench --bench service

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{finished, job, scene, status_is, submit, wait_for, Server};
use gnrad::service::Config;

const POLLERS: usize = 64;
const POLL_FOR: Duration = Duration::from_secs(5);

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    let data_dir = common::temp_dir("bench");
    let config = Config { data_dir: data_dir.clone(), ..Config::default() };
    let workers = config.workers;
    let server = Server::start(config).await;
    let cornell = scene("cornell.gn");

    // 1. Every worker busy with a long solve; 64 pollers hammer one job's status.
    let long = cornell.replace("threshold 0.01", "threshold 0.0000001");
    let mut busy = Vec::new();
    for _ in 0..workers {
        busy.push(submit(&server, &long).await);
    }
    wait_for(&server, &busy[0], Duration::from_secs(60), status_is("running")).await;
    let target = Arc::new(format!("/v1/jobs/{}", busy[0]));
    let start = Instant::now();
    let pollers: Vec<_> = (0..POLLERS)
        .map(|_| {
            let (client, url, target) = (server.client.clone(), server.url(""), target.clone());
            tokio::spawn(async move {
                let mut latencies = Vec::new();
                while start.elapsed() < POLL_FOR {
                    let t = Instant::now();
                    let r = client.get(format!("{url}{target}")).send().await.unwrap();
                    let _ = r.bytes().await.unwrap();
                    latencies.push(t.elapsed());
                }
                latencies
            })
        })
        .collect();
    let mut all = Vec::new();
    for p in pollers {
        all.extend(p.await.unwrap());
    }
    all.sort();
    println!(
        "poll GET /v1/jobs/{{id}} with {workers} workers solving, {POLLERS} pollers: {} requests in {:.1} s ({:.0}/s), p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        all.len(),
        POLL_FOR.as_secs_f64(),
        all.len() as f64 / POLL_FOR.as_secs_f64(),
        percentile(&all, 0.5).as_secs_f64() * 1e3,
        percentile(&all, 0.99).as_secs_f64() * 1e3,
        all.last().unwrap().as_secs_f64() * 1e3
    );
    for id in &busy {
        server.post(&format!("/v1/jobs/{id}/cancel")).send().await.unwrap();
    }

    // 2. Throughput: many small jobs (the two-patch scene, 1 x 1 + 3 x 3 patches, 64 x 64).
    let small = scene("twopatch.gn").replace("subdivide 9 9", "subdivide 3 3").replace("size 101 101", "size 64 64");
    let n = 200;
    let start = Instant::now();
    let mut ids = Vec::new();
    for _ in 0..n {
        ids.push(submit(&server, &small).await);
    }
    for id in &ids {
        while !finished(&job(&server, id).await) {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let s = start.elapsed().as_secs_f64();
    println!("throughput: {n} small jobs submitted and finished in {s:.2} s: {:.0} jobs/s", n as f64 / s);
    server.stop().await;
    let _ = std::fs::remove_dir_all(data_dir);
}
