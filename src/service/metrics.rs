//! Prometheus text exposition for `/metrics`: what this node knows (its finished-jobs
//! counter, its workers, its solve times), always; and the store's current job numbers
//! when the store answers.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::store::{Counts, Status};

/// Upper bounds (seconds) of the solve-time histogram's buckets.
pub const SOLVE_BUCKETS: [f64; 10] = [0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0];

/// A fixed-bucket histogram: constant memory however many jobs run.
#[derive(Clone, Debug, Default)]
pub struct Histogram {
    /// Cumulative counts are computed at exposition; these are per bucket (last: +Inf).
    buckets: [u64; SOLVE_BUCKETS.len() + 1],
    sum: f64,
    count: u64,
}

impl Histogram {
    pub fn observe(&mut self, v: f64) {
        let i = SOLVE_BUCKETS.iter().position(|b| v <= *b).unwrap_or(SOLVE_BUCKETS.len());
        self.buckets[i] += 1;
        self.sum += v;
        self.count += 1;
    }
}

/// The jobs this node has finished since it started, by final status: a true counter
/// (deleting or forgetting a job does not lower it; it starts at zero on a restart).
#[derive(Debug, Default)]
pub struct FinishedCounter {
    succeeded: AtomicU64,
    failed: AtomicU64,
    canceled: AtomicU64,
}

impl FinishedCounter {
    /// Counts one job this node brought to `status` (non-final statuses are ignored).
    pub fn add(&self, status: Status) {
        let counter = match status {
            Status::Succeeded => &self.succeeded,
            Status::Failed => &self.failed,
            Status::Canceled => &self.canceled,
            Status::Queued | Status::Running => return,
        };
        counter.fetch_add(1, Ordering::Relaxed);
    }

    pub fn totals(&self) -> [(Status, u64); 3] {
        [
            (Status::Succeeded, self.succeeded.load(Ordering::Relaxed)),
            (Status::Failed, self.failed.load(Ordering::Relaxed)),
            (Status::Canceled, self.canceled.load(Ordering::Relaxed)),
        ]
    }
}

/// What this node knows without asking the store.
#[derive(Clone, Debug)]
pub struct NodeFigures {
    pub workers: usize,
    /// Jobs this node's workers are running.
    pub running: usize,
    pub finished: [(Status, u64); 3],
    pub solve_seconds: Histogram,
}

/// `store` is the whole queue's numbers (every node sharing the store), or `None` when
/// the store did not answer: `gnrad_store_up` is then 0 and the store's gauges are left
/// out (absent, rather than a stale or zero value).
pub fn render(store: Option<&Counts>, node: &NodeFigures) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# HELP gnrad_store_up Whether the job store answered this scrape (1) or not (0); with 0, \
         gnrad_queue_depth, gnrad_jobs_running and gnrad_jobs are left out.\n# TYPE gnrad_store_up gauge"
    );
    let _ = writeln!(out, "gnrad_store_up {}", u8::from(store.is_some()));
    if let Some(counts) = store {
        store_gauges(&mut out, counts);
    }
    let _ = writeln!(out, "# HELP gnrad_workers Solver worker threads of this node.\n# TYPE gnrad_workers gauge");
    let _ = writeln!(out, "gnrad_workers {}", node.workers);
    let _ = writeln!(
        out,
        "# HELP gnrad_node_jobs_running Jobs this node's workers are running.\n# TYPE gnrad_node_jobs_running gauge"
    );
    let _ = writeln!(out, "gnrad_node_jobs_running {}", node.running);
    let _ = writeln!(
        out,
        "# HELP gnrad_jobs_finished_total Jobs this node finished since it started, by final status (its workers' \
         runs, cancels of queued jobs it took, lost runs its upkeep failed or canceled); never lowered by a delete, \
         reset by a restart.\n# TYPE gnrad_jobs_finished_total counter"
    );
    for (status, n) in &node.finished {
        let _ = writeln!(out, "gnrad_jobs_finished_total{{status=\"{}\"}} {n}", status.as_str());
    }
    solve_histogram(&mut out, &node.solve_seconds);
    out
}

/// The store's current numbers: gauges, which fall when jobs are deleted or forgotten.
fn store_gauges(out: &mut String, counts: &Counts) {
    let _ = writeln!(out, "# HELP gnrad_queue_depth Jobs waiting for a worker.\n# TYPE gnrad_queue_depth gauge");
    let _ = writeln!(out, "gnrad_queue_depth {}", counts.queued);
    let _ = writeln!(out, "# HELP gnrad_jobs_running Jobs being solved, by any node.\n# TYPE gnrad_jobs_running gauge");
    let _ = writeln!(out, "gnrad_jobs_running {}", counts.running);
    let _ = writeln!(
        out,
        "# HELP gnrad_jobs Jobs in the store now, by status (finished ones until deleted or forgotten).\n\
         # TYPE gnrad_jobs gauge"
    );
    let mut by_status = vec![(Status::Queued, counts.queued), (Status::Running, counts.running)];
    by_status.extend(counts.finished.iter().copied());
    for (status, n) in by_status {
        let _ = writeln!(out, "gnrad_jobs{{status=\"{}\"}} {n}", status.as_str());
    }
}

fn solve_histogram(out: &mut String, h: &Histogram) {
    let _ = writeln!(
        out,
        "# HELP gnrad_solve_seconds Wall time of each run on this node, solve and render.\n\
         # TYPE gnrad_solve_seconds histogram"
    );
    let mut cumulative = 0;
    for (bound, n) in SOLVE_BUCKETS.iter().zip(&h.buckets) {
        cumulative += n;
        let _ = writeln!(out, "gnrad_solve_seconds_bucket{{le=\"{bound}\"}} {cumulative}");
    }
    let _ = writeln!(out, "gnrad_solve_seconds_bucket{{le=\"+Inf\"}} {}", h.count);
    let _ = writeln!(out, "gnrad_solve_seconds_sum {}", h.sum);
    let _ = writeln!(out, "gnrad_solve_seconds_count {}", h.count);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(solve_seconds: Histogram) -> NodeFigures {
        let finished = FinishedCounter::default();
        for s in [Status::Succeeded, Status::Succeeded, Status::Canceled, Status::Running] {
            finished.add(s);
        }
        NodeFigures { workers: 2, running: 1, finished: finished.totals(), solve_seconds }
    }

    #[test]
    fn histogram_buckets_are_cumulative_in_the_exposition() {
        let mut h = Histogram::default();
        for v in [0.05, 0.3, 0.3, 1000.0] {
            h.observe(v);
        }
        let counts = Counts { queued: 2, running: 1, finished: vec![(Status::Succeeded, 3)] };
        let text = render(Some(&counts), &node(h));
        assert!(text.contains("gnrad_queue_depth 2\n"));
        assert!(text.contains("gnrad_jobs{status=\"succeeded\"} 3\n"));
        assert!(text.contains("gnrad_jobs_finished_total{status=\"succeeded\"} 2\n"));
        assert!(text.contains("gnrad_jobs_finished_total{status=\"canceled\"} 1\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"0.1\"} 1\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"0.5\"} 3\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"300\"} 3\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"+Inf\"} 4\n"));
        assert!(text.contains("gnrad_solve_seconds_count 4\n"));
    }

    #[test]
    fn without_the_store_the_node_figures_remain_and_the_store_gauges_are_left_out() {
        let text = render(None, &node(Histogram::default()));
        assert!(text.contains("gnrad_store_up 0\n"));
        assert!(text.contains("gnrad_workers 2\n"));
        assert!(text.contains("gnrad_node_jobs_running 1\n"));
        assert!(text.contains("gnrad_jobs_finished_total{status=\"succeeded\"} 2\n"));
        assert!(text.contains("gnrad_solve_seconds_count 0\n"));
        for gone in ["gnrad_queue_depth ", "gnrad_jobs_running ", "gnrad_jobs{"] {
            assert!(!text.lines().any(|l| l.starts_with(gone)), "{gone} is left out:\n{text}");
        }
    }
}
