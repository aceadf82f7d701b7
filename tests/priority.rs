//! The solver threads' scheduling priority (`--solver-nice`): below the HTTP runtime's.
//! Alone in its test binary, since it looks at every thread of the process.

#![cfg(target_os = "linux")]

mod common;

use std::time::Duration;

use common::*;
use gnrad::service::Config;

/// Every thread of this process: (name, nice value), from /proc.
fn threads() -> Vec<(String, i32)> {
    let tasks = std::fs::read_dir("/proc/self/task").expect("/proc/self/task");
    tasks
        .filter_map(|task| {
            let dir = task.ok()?.path();
            let name = std::fs::read_to_string(dir.join("comm")).ok()?.trim().to_string();
            Some((name, nice(&std::fs::read_to_string(dir.join("stat")).ok()?)))
        })
        .collect()
}

/// The nice value in a thread's `stat`: `pid (comm) state ...`, its 19th field.
fn nice(stat: &str) -> i32 {
    let after_comm = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    after_comm.split_whitespace().nth(16).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("stat: {stat}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn solver_threads_run_at_a_lower_priority_than_the_http_runtime() {
    let base = nice(&std::fs::read_to_string("/proc/thread-self/stat").expect("this thread's stat"));
    let server = Server::start(Config { workers: 1, solver_nice: 7, ..fresh_config("priority") }).await;
    // Frames every 50 shots, so the solve has a frame thread.
    let id = submit(&server, &endless_scene().replace("shadows 4", "shadows 4 iteration 50")).await;
    wait_for(&server, &id, Duration::from_secs(30), status_is("running")).await;
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !threads().iter().any(|(name, _)| name == "gnrad-frames") && std::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let all = threads();
    let is_solver = |name: &str| name.starts_with("gnrad-worker") || name == "gnrad-frames";
    let (solver, others): (Vec<_>, Vec<_>) = all.iter().partition(|(name, _)| is_solver(name));
    // The worker, its solve pool (one thread a core) and the frame thread.
    assert!(solver.len() >= 3, "{all:?}");
    assert!(solver.iter().any(|(name, _)| name == "gnrad-frames"), "{all:?}");
    let lowered = (base + 7).min(19);
    assert!(solver.iter().all(|(_, nice)| *nice == lowered), "solver threads not at nice {lowered}: {all:?}");
    // The HTTP runtime (and the rest) keeps its priority.
    assert!(others.iter().all(|(_, nice)| *nice == base), "{all:?}");
    server.post(&format!("/v1/jobs/{id}/cancel")).send().await.expect("cancel answers");
    server.stop().await;
}
