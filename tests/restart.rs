//! The embedded store survives `kill -9`: after a restart on the same data every queued
//! job runs, the job that was running is rerun, finished jobs' images still download,
//! and no job id is lost or duplicated.

mod common;

use std::collections::HashSet;
use std::time::Duration;

use common::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_and_restart_loses_nothing() {
    let data = temp_dir("restart");
    let data_arg = data.to_str().unwrap().to_string();
    let args = ["--data", data_arg.as_str(), "--workers", "1", "--lease-seconds", "2"];
    let node = Node::start("solo", &args);

    // One finished job, one running, three waiting.
    let done = submit(&node.base, &scene("twopatch.gn")).await;
    wait_for(&node.base, &done, Duration::from_secs(60), |j| j["status"] == "succeeded").await;
    let running = submit(&node.base, &long_scene()).await;
    let waiting: Vec<String> = {
        let mut v = Vec::new();
        for _ in 0..3 {
            v.push(submit(&node.base, &scene("twopatch.gn")).await);
        }
        v
    };
    wait_for(&node.base, &running, Duration::from_secs(60), |j| {
        j["status"] == "running" && j["progress"]["shots"].as_u64() > Some(0)
    })
    .await;
    let before: Vec<String> = all_ids(&node.base).await;
    node.kill();

    let node = Node::start("solo", &args);
    let after = all_ids(&node.base).await;
    assert_eq!(after, before, "the same jobs, in the same order");
    for id in waiting.iter().chain([&running]) {
        let j = wait_for(&node.base, id, Duration::from_secs(120), finished).await;
        assert_eq!(j["status"], "succeeded", "{j}");
    }
    let rerun = job(&node.base, &running).await;
    assert_eq!(rerun["attempts"], 2, "the interrupted job ran again: {rerun}");
    for id in &waiting {
        assert_eq!(job(&node.base, id).await["attempts"], 1);
    }
    // The job finished before the crash still has its images.
    let png = client().get(format!("{}/v1/jobs/{done}/image.png", node.base)).send().await.unwrap();
    assert_eq!(png.status(), 200);
    let img = gnrad::render::decode_png(&png.bytes().await.unwrap()).unwrap();
    assert_eq!((img.width, img.height), (101, 101));
    let ids = all_ids(&node.base).await;
    assert_eq!(ids.iter().collect::<HashSet<_>>().len(), ids.len(), "no duplicates");
    assert_eq!(ids.len(), 5);
    node.stop();
    let _ = std::fs::remove_dir_all(data);
}

async fn all_ids(base: &str) -> Vec<String> {
    let page = json(client().get(format!("{base}/v1/jobs?limit=500")).send().await.unwrap()).await;
    page["jobs"].as_array().unwrap().iter().map(|j| j["id"].as_str().unwrap().to_string()).collect()
}
