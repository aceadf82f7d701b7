//! The embedded store survives `kill -9`: after a restart on the same data every queued
//! job runs, the job that was running is rerun, finished jobs' images still download,
//! and no job id is lost or duplicated. A job that keeps crashing its node fails once it
//! has used its attempts; a clean shutdown costs a job none.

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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_crashes_its_node_fails_after_max_attempts_across_restarts() {
    let data = temp_dir("crashing-job");
    let data_arg = data.to_str().unwrap().to_string();
    let args = ["--data", data_arg.as_str(), "--workers", "1", "--lease-seconds", "2", "--max-attempts", "2"];
    let node = Node::start("solo", &args);
    let id = submit(&node.base, &endless_scene()).await;
    wait_for(&node.base, &id, Duration::from_secs(60), status_is("running")).await;
    node.kill();

    // The first crash of two: the job runs again.
    let node = Node::start("solo", &args);
    wait_for(&node.base, &id, Duration::from_secs(60), |j| j["status"] == "running" && j["attempts"] == 2).await;
    node.kill();

    // The second: it has used its attempts, and fails instead of crashing the node again.
    let node = Node::start("solo", &args);
    let j = wait_for(&node.base, &id, Duration::from_secs(20), finished).await;
    assert_eq!(j["status"], "failed", "{j}");
    assert_eq!(j["error"]["code"], "attempts_exhausted", "{j}");
    assert_eq!(j["attempts"], 2, "{j}");
    node.stop();
    let _ = std::fs::remove_dir_all(data);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_clean_shutdown_gives_the_running_job_back_at_no_cost_to_its_attempts() {
    let data = temp_dir("clean-shutdown");
    let data_arg = data.to_str().unwrap().to_string();
    let args = ["--data", data_arg.as_str(), "--workers", "1", "--lease-seconds", "2", "--max-attempts", "1"];
    let node = Node::start("solo", &args);
    let id = submit(&node.base, &endless_scene()).await;
    wait_for(&node.base, &id, Duration::from_secs(60), status_is("running")).await;
    node.stop();
    for attempt in [2, 3] {
        let node = Node::start("solo", &args);
        wait_for(&node.base, &id, Duration::from_secs(60), |j| j["status"] == "running" && j["attempts"] == attempt)
            .await;
        node.stop();
    }
    // Its one lost run, though, is its last.
    let node = Node::start("solo", &args);
    wait_for(&node.base, &id, Duration::from_secs(60), |j| j["status"] == "running" && j["attempts"] == 4).await;
    node.kill();
    let node = Node::start("solo", &args);
    let j = wait_for(&node.base, &id, Duration::from_secs(20), finished).await;
    assert_eq!(
        (j["status"].as_str(), j["error"]["code"].as_str()),
        (Some("failed"), Some("attempts_exhausted")),
        "{j}"
    );
    node.stop();
    let _ = std::fs::remove_dir_all(data);
}

async fn all_ids(base: &str) -> Vec<String> {
    let page = json(client().get(format!("{base}/v1/jobs?limit=500")).send().await.unwrap()).await;
    page["jobs"].as_array().unwrap().iter().map(|j| j["id"].as_str().unwrap().to_string()).collect()
}
