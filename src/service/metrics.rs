//! Prometheus text exposition for `/metrics`.

use std::fmt::Write as _;

use crate::store::Counts;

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

/// `counts` are the whole queue's (every node sharing the store); `solve_seconds` and
/// `workers` this node's.
pub fn render(counts: &Counts, solve_seconds: &Histogram, workers: usize) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# HELP gnrad_queue_depth Jobs waiting for a worker.\n# TYPE gnrad_queue_depth gauge");
    let _ = writeln!(out, "gnrad_queue_depth {}", counts.queued);
    let _ = writeln!(out, "# HELP gnrad_jobs_running Jobs being solved.\n# TYPE gnrad_jobs_running gauge");
    let _ = writeln!(out, "gnrad_jobs_running {}", counts.running);
    let _ = writeln!(out, "# HELP gnrad_workers Solver worker threads.\n# TYPE gnrad_workers gauge");
    let _ = writeln!(out, "gnrad_workers {workers}");
    let _ = writeln!(
        out,
        "# HELP gnrad_jobs_finished_total Jobs finished, by final status.\n# TYPE gnrad_jobs_finished_total counter"
    );
    for (status, n) in &counts.finished {
        let _ = writeln!(out, "gnrad_jobs_finished_total{{status=\"{}\"}} {n}", status.as_str());
    }
    let h = solve_seconds;
    let _ = writeln!(
        out,
        "# HELP gnrad_solve_seconds Wall time of each run, solve and render.\n# TYPE gnrad_solve_seconds histogram"
    );
    let mut cumulative = 0;
    for (bound, n) in SOLVE_BUCKETS.iter().zip(&h.buckets) {
        cumulative += n;
        let _ = writeln!(out, "gnrad_solve_seconds_bucket{{le=\"{bound}\"}} {cumulative}");
    }
    let _ = writeln!(out, "gnrad_solve_seconds_bucket{{le=\"+Inf\"}} {}", h.count);
    let _ = writeln!(out, "gnrad_solve_seconds_sum {}", h.sum);
    let _ = writeln!(out, "gnrad_solve_seconds_count {}", h.count);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Status;

    #[test]
    fn histogram_buckets_are_cumulative_in_the_exposition() {
        let mut h = Histogram::default();
        for v in [0.05, 0.3, 0.3, 1000.0] {
            h.observe(v);
        }
        let counts = Counts { queued: 2, running: 1, finished: vec![(Status::Succeeded, 3)] };
        let text = render(&counts, &h, 2);
        assert!(text.contains("gnrad_queue_depth 2\n"));
        assert!(text.contains("gnrad_jobs_finished_total{status=\"succeeded\"} 3\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"0.1\"} 1\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"0.5\"} 3\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"300\"} 3\n"));
        assert!(text.contains("gnrad_solve_seconds_bucket{le=\"+Inf\"} 4\n"));
        assert!(text.contains("gnrad_solve_seconds_count 4\n"));
    }
}
